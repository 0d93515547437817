"""The 6x6 matrices of the coupled closed loop: checks, runs, and the modal form.

The closed loop is ``Lambda x'' + D x' + K x = u`` with ``x`` the 6-vector tracking error
(axis order x y z roll pitch yaw, m and rad), ``Lambda`` the task-space inertia (kg, kg m,
kg m^2), ``K`` the stiffness (N/m, N, N m/rad) and ``D`` the damping (N s/m, N s, N m s/rad),
all symmetric positive definite.

The modal form is the double diagonalisation of Albu-Schaeffer et al. (2003): with
``Lambda^(-1/2) K Lambda^(-1/2) = U diag(w^2) U^T`` (an ordinary symmetric eigenproblem),
``Q = U^T Lambda^(1/2)`` gives ``Lambda = Q^T Q`` and ``K = Q^T diag(w^2) Q``, and the
damping ``D = Q^T diag(2 zeta w) Q = 2 zeta Lambda # K`` (the matrix geometric mean
``Lambda^(1/2) (Lambda^(-1/2) K Lambda^(-1/2))^(1/2) Lambda^(1/2)``, which depends on no
choice of eigenvectors) makes every mode ``y = Q x`` an oscillator ``y'' + 2 zeta w y' +
w^2 y = 0`` of damping ratio ``zeta``. For diagonal ``Lambda`` and ``K`` it is the per-axis
``d = 2 zeta sqrt(m k)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.coupled import modal_kernels
from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

N_AXES = len(AXES)
SYMMETRY_RTOL = 1e-10
"""Largest ``|A - A^T|`` accepted, relative to the largest entry of ``A``."""


def _where(index: tuple[int, ...]) -> str:
    """``"Lambda[x, yaw]"``-style position of an entry, with the sample for a series."""
    *sample, row, col = index
    place = f"[{AXES[row]}, {AXES[col]}]"
    return place + (f" at sample {sample[0]}" if sample else "")


def check_stack(value: ArrayLike, name: str, *, rows: IntArray | None = None) -> FloatArray:
    """``value`` as a float array of 6x6 symmetric positive definite matrices, symmetrised.

    Args:
        value: (6, 6) or (R, 6, 6) matrices.
        name: What to call them in messages, e.g. ``"Lambda"``.
        rows: For a stack, the sample each matrix stands for (named in messages).

    Returns:
        The matrices, ``(A + A^T) / 2`` (a new array).

    Raises:
        ConfigError: Wrong shape, an entry that is not finite, a matrix that is not
            symmetric or not positive definite; the message names the matrix and where.
    """
    arr = np.array(value, dtype=np.float64)
    if arr.ndim not in (2, 3) or arr.shape[-2:] != (N_AXES, N_AXES):
        raise ConfigError(
            f"{name} must be {N_AXES}x{N_AXES} (or N x {N_AXES} x {N_AXES} over samples)",
            value=f"shape {arr.shape}",
            hint=f"rows and columns in axis order {' '.join(AXES)}",
        )
    stack = arr.reshape(-1, N_AXES, N_AXES)
    if modal_kernels.stack_code(np.ascontiguousarray(stack), SYMMETRY_RTOL) == 0:
        return np.asarray(0.5 * (arr + np.swapaxes(arr, -1, -2)), np.float64)
    samples = np.arange(len(stack)) if rows is None else np.asarray(rows)
    series = arr.ndim == 3

    def where(flat: int) -> str:
        i, r, c = np.unravel_index(flat, stack.shape)
        return _where((int(samples[i]), int(r), int(c)) if series else (int(r), int(c)))

    finite = np.isfinite(stack)
    if not finite.all():
        flat = int(np.flatnonzero(~finite)[0])
        raise ConfigError(f"{name} must be finite", value=f"{stack.flat[flat]} at {where(flat)}")
    scale = np.abs(stack).max(axis=(1, 2))
    skew = np.abs(stack - stack.transpose(0, 2, 1))
    bad = skew > SYMMETRY_RTOL * scale[:, None, None]
    if bad.any():
        flat = int(np.flatnonzero(bad)[0])
        at, row, col = (int(x) for x in np.unravel_index(flat, stack.shape))
        raise ConfigError(
            f"{name} is not symmetric",
            value=f"{stack[at, row, col]:g} at {where(flat)} vs {stack[at, col, row]:g} transposed",
        )
    sym = 0.5 * (stack + stack.transpose(0, 2, 1))
    low = np.linalg.eigvalsh(sym)[:, 0]
    if not np.all(low > 0.0):
        i = int(np.flatnonzero(~(low > 0.0))[0])
        sample = f" at sample {int(samples[i])}" if series else ""
        raise ConfigError(
            f"{name} is not positive definite",
            value=f"smallest eigenvalue {low[i]:g}{sample}",
            hint="give a symmetric positive definite matrix",
        )
    return np.asarray(sym.reshape(arr.shape), np.float64)


def check_matrix(value: ArrayLike, name: str) -> FloatArray:
    """One 6x6 symmetric positive definite matrix (see :func:`check_stack`)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (N_AXES, N_AXES):
        raise ConfigError(
            f"{name} must be {N_AXES}x{N_AXES}",
            value=f"shape {arr.shape}",
            hint=f"rows and columns in axis order {' '.join(AXES)}",
        )
    return check_stack(arr, name)


def series_shape(value: ArrayLike, name: str, n: int) -> FloatArray:
    """``value`` as (N, 6, 6) (a broadcast view for one matrix), unchecked.

    Raises:
        ConfigError: Neither (6, 6) nor (N, 6, 6).
    """
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == (N_AXES, N_AXES):
        return np.broadcast_to(arr, (n, N_AXES, N_AXES))
    if arr.shape != (n, N_AXES, N_AXES):
        raise ConfigError(
            f"{name} must be {N_AXES}x{N_AXES} or {n} x {N_AXES} x {N_AXES}",
            value=f"shape {arr.shape}",
        )
    return arr


def change_rows(*series: FloatArray) -> IntArray:
    """Row 0 and every row where any of the (N, ...) arrays differs from the previous row.

    A broadcast (zero-stride) array never changes. NaN differs from everything, so a
    sample holding NaN starts a run of its own (and its check names it).
    """
    n = series[0].shape[0]
    changed = np.zeros(max(n - 1, 0), dtype=bool)
    for arr in series:
        if n < 2 or arr.strides[0] == 0:
            continue
        flat = arr.reshape(n, -1)
        changed[np.flatnonzero(flat[1:] != flat[:-1]) // flat.shape[1]] = True
    return np.concatenate([np.zeros(1, dtype=np.intp), np.flatnonzero(changed) + 1])


def sqrt_pair(lam: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(Lambda^(1/2), Lambda^(-1/2))`` of a symmetric positive definite (..., 6, 6)."""
    vals, vecs = np.linalg.eigh(lam)
    root = np.sqrt(vals)
    half = (vecs * root[..., None, :]) @ np.swapaxes(vecs, -1, -2)
    inv_half = (vecs / root[..., None, :]) @ np.swapaxes(vecs, -1, -2)
    return _sym(half), _sym(inv_half)


def _sym(a: FloatArray) -> FloatArray:
    return np.asarray(0.5 * (a + np.swapaxes(a, -1, -2)), np.float64)


@dataclass(frozen=True)
class ModalForm:
    """The double-diagonalised closed loop: ``x = P y``, ``y = Q x``, modes ``y_j``.

    Attributes:
        lam: (6, 6) inertia.
        K: (6, 6) stiffness.
        D: (6, 6) damping ``Q^T diag(2 zeta w) Q``.
        w: (6,) modal natural frequencies, rad/s, ascending.
        P: (6, 6) ``Lambda^(-1/2) U`` (so ``P = Q^-1``).
        Q: (6, 6) ``U^T Lambda^(1/2)``.
        C: (6, 6, 6) ``C[i, j, k] = P[i, j] Q[j, k]``: mode j's share of axis i's response
            to an initial error on axis k.
        zeta: Damping ratio of every mode.
    """

    lam: FloatArray
    K: FloatArray
    D: FloatArray
    w: FloatArray
    P: FloatArray
    Q: FloatArray
    C: FloatArray
    zeta: float


def modal_form(lam: FloatArray, K: FloatArray, zeta: float) -> ModalForm:
    """The modal form of ``(Lambda, K)`` with the damping that gives every mode ``zeta``.

    Args:
        lam: (6, 6) symmetric positive definite inertia (checked by the caller).
        K: (6, 6) symmetric positive definite stiffness.
        zeta: Damping ratio, > 0.
    """
    n = N_AXES
    w, P, Q, D = np.empty(n), np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
    C = np.empty((n, n, n))
    modal_kernels.modal_into(
        np.ascontiguousarray(lam), np.ascontiguousarray(K), float(zeta), w, P, Q, C, D
    )
    return ModalForm(lam=lam, K=K, D=D, w=w, P=P, Q=Q, C=C, zeta=float(zeta))


def modal_damping(lam: ArrayLike, K: ArrayLike, zeta: float = 1.0) -> FloatArray:
    """``D = 2 zeta Lambda # K``: every mode of ``(Lambda, K)`` gets damping ratio ``zeta``.

    Args:
        lam, K: (..., 6, 6) symmetric positive definite, kg (kg m, kg m^2) and N/m (N, N m/rad).
        zeta: Damping ratio.

    Returns:
        (..., 6, 6) damping, N s/m (N s, N m s/rad).
    """
    lam_a, K_a = np.asarray(lam, np.float64), np.asarray(K, np.float64)
    half, inv_half = sqrt_pair(lam_a)
    w2, U = np.linalg.eigh(_sym(inv_half @ K_a @ inv_half))
    root = (U * np.sqrt(np.maximum(w2, 0.0))[..., None, :]) @ np.swapaxes(U, -1, -2)
    return _sym(2.0 * zeta * (half @ root @ half))


def closed_loop(lam: FloatArray, K: FloatArray, D: FloatArray) -> FloatArray:
    """The 12x12 ``A = [[0, I], [-Lambda^-1 K, -Lambda^-1 D]]`` of ``z = (x, x')``."""
    A = np.zeros((2 * N_AXES, 2 * N_AXES))
    A[:N_AXES, N_AXES:] = np.eye(N_AXES)
    A[N_AXES:, :N_AXES] = -np.linalg.solve(lam, K)
    A[N_AXES:, N_AXES:] = -np.linalg.solve(lam, D)
    return A
