"""Exact sampled dynamics of the coupled closed loop ``Lambda x'' + D x' + K x = u``.

With ``z = (x, x')`` (12,) and ``u = -F_ext`` (6,) held over each step of ``ts`` seconds
(zero-order hold), the state advances exactly as

    z[n+1] = Phi[n] z[n] + Gamma[n] u[n],    [[Phi, Gamma], [0, I]] = expm([[A, B], [0, 0]] ts),

with ``A = [[0, I], [-Lambda^-1 K, -Lambda^-1 D]]`` and ``B = [0; Lambda^-1]``, the 12-state
form of :mod:`impplan_cli.core.dynamics.sampled` (:mod:`.kernels` has the exponential).
:func:`simulate` runs the recursion with the matrices of each step, :func:`reconstruct`
recovers the input between logged states (as
:func:`~impplan_cli.core.replay.model.reconstruct_zoh` does per axis), so that a log's force
can be replayed under other gains. Each distinct run of equal matrices (and step length) is
discretised once; the loops over samples are compiled.

States are (N + 1, 6, 2) as per axis: ``[..., 0]`` is ``x`` (m, rad), ``[..., 1]`` is ``x'``
(m/s, rad/s). ``u`` is in N (N m), ``Lambda`` in kg (kg m, kg m^2), ``K`` in N/m (N, N m/rad),
``D`` in N s/m (N s, N m s/rad), ``ts`` in s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.coupled import kernels
from impplan_cli.core.coupled.matrices import N_AXES, change_rows, check_stack, series_shape
from impplan_cli.errors import ConfigError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class Runs:
    """The distinct systems of a series and which one holds at each step.

    Attributes:
        lam, K, D: (U, 6, 6) the distinct matrices.
        ts: (U,) their step lengths, s.
        index: (N,) the system of each step.
    """

    lam: FloatArray
    K: FloatArray
    D: FloatArray
    ts: FloatArray
    index: IntArray


def runs(lam: ArrayLike, K: ArrayLike, D: ArrayLike, ts: ArrayLike, n: int) -> Runs:
    """Group ``n`` steps into distinct systems, each checked once.

    Args:
        lam, K, D: (6, 6) for every step or (n, 6, 6) per step.
        ts: A step length or (n,) per step, s.
        n: Number of steps.

    Raises:
        ConfigError: A malformed matrix (named with its sample) or step length.
    """
    mats = [series_shape(a, name, n) for a, name in ((lam, "Lambda"), (K, "K"), (D, "D"))]
    ts_a = np.asarray(ts, dtype=np.float64)
    steps = np.broadcast_to(ts_a, (n,)) if ts_a.ndim == 0 else ts_a
    if steps.shape != (n,):
        raise ConfigError(f"ts must be a number or {n} step lengths", value=f"shape {ts_a.shape}")
    starts = change_rows(*mats, steps)
    heads = [m[starts] for m in mats]
    for head, name in zip(heads, ("Lambda", "K", "D"), strict=True):
        check_stack(head, name, rows=starts)
    step_heads = steps[starts]
    if not np.all(np.isfinite(step_heads) & (step_heads > 0.0)):
        bad = step_heads[~(np.isfinite(step_heads) & (step_heads > 0.0))][0]
        raise ConfigError("ts must be > 0 and finite", value=bad)
    keys = np.concatenate([h.reshape(len(starts), -1) for h in heads] + [step_heads[:, None]], 1)
    seen: dict[bytes, int] = {}
    inverse = np.array([seen.setdefault(row.tobytes(), len(seen)) for row in keys], np.intp)
    first = np.flatnonzero(np.r_[True, inverse[1:] > np.maximum.accumulate(inverse)[:-1]])
    lengths = np.diff(np.r_[starts, n])
    return Runs(
        lam=np.ascontiguousarray(heads[0][first]),
        K=np.ascontiguousarray(heads[1][first]),
        D=np.ascontiguousarray(heads[2][first]),
        ts=np.ascontiguousarray(step_heads[first]),
        index=np.repeat(inverse, lengths),
    )


def discretize(
    lam: ArrayLike, K: ArrayLike, D: ArrayLike, ts: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold ``(Phi, Gamma)`` of ``Lambda x'' + D x' + K x = u``.

    Args:
        lam, K, D: (6, 6) or (U, 6, 6) symmetric positive definite.
        ts: Step length(s), s: a number or (U,).

    Returns:
        ``Phi`` (..., 12, 12) and ``Gamma`` (..., 12, 6): ``z[n+1] = Phi z[n] + Gamma u[n]``.
    """
    lam_a = np.asarray(lam, np.float64)
    single = lam_a.ndim == 2
    u = 1 if single else lam_a.shape[0]
    sys = runs(lam, K, D, np.broadcast_to(np.asarray(ts, np.float64), (u,)), u)
    phi, gamma = _discretize(sys)
    phi, gamma = phi[sys.index], gamma[sys.index]
    return (phi[0], gamma[0]) if single else (phi, gamma)


def _discretize(sys: Runs) -> tuple[FloatArray, FloatArray]:
    count = len(sys.ts)
    phi = np.empty((count, 2 * N_AXES, 2 * N_AXES))
    gamma = np.empty((count, 2 * N_AXES, N_AXES))
    kernels.discretize_into(sys.lam, sys.K, sys.D, sys.ts, phi, gamma)
    return phi, gamma


def _state0(s0: ArrayLike) -> FloatArray:
    arr = np.asarray(s0, dtype=np.float64)
    if arr.shape == (2 * N_AXES,):
        arr = np.stack([arr[:N_AXES], arr[N_AXES:]], axis=1)
    if arr.shape != (N_AXES, 2) or not np.all(np.isfinite(arr)):
        raise ConfigError(
            "s0 must be (6, 2) finite (x, x') per axis, or (12,) x then x'",
            value=f"shape {np.shape(s0)}",
        )
    return arr


def _forces(u: ArrayLike, name: str) -> FloatArray:
    arr = np.ascontiguousarray(np.asarray(u, dtype=np.float64))
    if arr.ndim != 2 or arr.shape[1] != N_AXES:
        raise ConfigError(f"{name} must be (N, 6)", value=f"shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite")
    return arr


def simulate(
    lam: ArrayLike, K: ArrayLike, D: ArrayLike, u: ArrayLike, s0: ArrayLike, ts: ArrayLike
) -> FloatArray:
    """Simulate ``Lambda x'' + D x' + K x = u`` with the matrices held over each step.

    Args:
        lam, K, D: (6, 6) for every step or (N, 6, 6) per step.
        u: (N, 6) input held over each step, N (N m).
        s0: (6, 2) initial ``(x, x')`` per axis (or (12,): ``x`` then ``x'``).
        ts: Step length, s: a number or (N,).

    Returns:
        (N + 1, 6, 2) states at the step boundaries; row 0 is ``s0``.

    Raises:
        ConfigError: Malformed matrices, inputs or step lengths.
    """
    forces = _forces(u, "u")
    n = forces.shape[0]
    out = np.empty((n + 1, N_AXES, 2))
    out[0] = _state0(s0)
    if n == 0:
        return out
    sys = runs(lam, K, D, ts, n)
    phi, gamma = _discretize(sys)
    kernels.simulate_into(phi, gamma, sys.index, forces, out)
    return out


def reconstruct(
    x: ArrayLike, xdot: ArrayLike, lam: ArrayLike, K: ArrayLike, D: ArrayLike, ts: ArrayLike
) -> FloatArray:
    """The input ``u = -F_ext`` held over each step that explains logged error states.

    Per step ``u = argmin || Wt (z[n+1] - Phi z[n] - Gamma u) ||`` with the position rows
    weighted by ``2 / ts`` (``Wt``), as per axis; exact (to rounding) when the log follows the
    sampled model, and then :func:`simulate` with the same matrices gives the log back.

    Args:
        x, xdot: (N, 6) logged error and error rate, m (rad) and m/s (rad/s).
        lam, K, D: (6, 6), (N, 6, 6) or (N - 1, 6, 6): the matrices in force during the log
            (total damping: the controller's plus any intrinsic damping); the first N - 1
            steps are used.
        ts: Step length(s), s: a number, (N,) or (N - 1,).

    Returns:
        (N - 1, 6) inputs, N (N m).
    """
    x_a, v_a = _forces(x, "x"), _forces(xdot, "xdot")
    if v_a.shape != x_a.shape:
        raise ConfigError(
            "x and xdot must have the same shape", value=f"{x_a.shape} vs {v_a.shape}"
        )
    steps = x_a.shape[0] - 1
    out = np.empty((max(steps, 0), N_AXES))
    if steps <= 0:
        return out
    cut = [_first(a, steps) for a in (lam, K, D, ts)]
    sys = runs(cut[0], cut[1], cut[2], cut[3], steps)
    phi, gamma = _discretize(sys)
    weight = np.concatenate(
        [
            np.broadcast_to(2.0 / sys.ts[:, None], (len(sys.ts), N_AXES)),
            np.ones((len(sys.ts), N_AXES)),
        ],
        axis=1,
    )
    gw = gamma * weight[:, :, None]
    normal = np.swapaxes(gw, 1, 2) @ gw
    g_next = np.linalg.solve(normal, np.swapaxes(gw, 1, 2) * weight[:, None, :])
    g_now = g_next @ phi
    kernels.invert_into(
        np.ascontiguousarray(g_next), np.ascontiguousarray(g_now), sys.index, x_a, v_a, out
    )
    return out


def _first(value: ArrayLike, steps: int) -> FloatArray:
    """A per-sample (N, ...) or per-step (N - 1, ...) series cut to the first ``steps`` rows."""
    arr = np.asarray(value, np.float64)
    if arr.ndim in (1, 3) and arr.shape[0] in (steps, steps + 1):
        return arr[:steps]
    return arr
