"""Exact sampled dynamics of the per-axis closed loop ``m x'' + c x' + k x = u``.

Each axis of the torso error is a mass-spring-damper. With ``m``, ``c``, ``k`` and
the input force ``u`` held constant over a sampling step of ``ts`` seconds (zero-order
hold), the state ``s = (x, xdot)`` advances exactly as

    s[n+1] = Phi[n] @ s[n] + Gamma[n] * u[n],

with ``Phi = expm(A ts)`` and ``Gamma = (integral of expm(A t) dt over the step) @ B`` for
``A = [[0, 1], [-k/m, -c/m]]`` and ``B = [0, 1/m]``. :func:`discretize` computes both in
closed form for every damping regime (under-, critically and over-damped, and ``k = 0``)
without cancellation near critical damping; :func:`simulate` runs the recursion with the
per-step parameters, :func:`invert_steps` recovers the input between logged states, and
:func:`scan_affine` runs any per-step affine recursion. The loops over samples are compiled
(:mod:`impplan_cli.core.dynamics.kernels`): a time-varying recursion is sequential by nature, and a
compiled loop beats a parallel prefix scan in numpy several times over.

Units: ``m`` in kg (kg m^2), ``c`` in N s/m (N m s/rad), ``k`` in N/m (N m/rad),
``u`` in N (N m), ``ts`` in s, ``x`` in m (rad), ``xdot`` in m/s (rad/s).

Example:
    >>> import numpy as np
    >>> phi, gamma = discretize(30.0, 140.0, 500.0, 0.0025)
    >>> states = simulate_affine(phi[None], gamma[None], np.zeros(1), np.array([0.01, 0.0]))
    >>> states.shape
    (2, 2)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.dynamics import kernels

FloatArray = NDArray[np.float64]

DEFAULT_BLOCK = 8192
"""Samples per block of callers that build per-step maps in pieces (working memory)."""


def discretize(
    m: ArrayLike, c: ArrayLike, k: ArrayLike, ts: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation of ``m x'' + c x' + k x = u``.

    All arguments broadcast together to a shape ``S`` (e.g. samples by axes).

    Args:
        m: Mass or inertia, kg (kg m^2); positive.
        c: Total damping, N s/m (N m s/rad); non-negative.
        k: Stiffness, N/m (N m/rad); non-negative.
        ts: Step length, s; positive.

    Returns:
        ``(Phi, Gamma)``: ``Phi`` of shape ``S + (2, 2)``, the state transition over one step,
        and ``Gamma`` of shape ``S + (2,)``, the response of ``(x, xdot)`` to a unit force held
        over the step, so that ``s[n+1] = Phi @ s[n] + Gamma * u[n]``.

    Raises:
        ValueError: A parameter is not finite or out of its range.
    """
    m_, c_, k_, ts_ = _params(m, c, k, ts)
    shape = m_.shape
    phi = np.empty((m_.size, 2, 2))
    gamma = np.empty((m_.size, 2))
    flat = [np.ravel(v) for v in (m_, c_, k_, ts_)]
    kernels.discretize_into(flat[0], flat[1], flat[2], flat[3], phi, gamma)
    return phi.reshape((*shape, 2, 2)), gamma.reshape((*shape, 2))


def _params(
    *values: ArrayLike, shape: tuple[int, ...] | None = None, c_offset: FloatArray | None = None
) -> list[FloatArray]:
    """``m, c, k, ts`` as float64 arrays broadcast together (to ``shape`` when given), checked;
    ``c`` is checked with ``c_offset`` added (``c + c_offset >= 0``).

    Raises:
        ValueError: naming the first parameter that is not finite or out of its range.
    """
    arrays = [np.asarray(v, dtype=np.float64) for v in values]
    out = (
        np.broadcast_arrays(*arrays)
        if shape is None
        else [np.broadcast_to(a, shape) for a in arrays]
    )
    floors = (0.0, 0.0 if c_offset is None else -c_offset, 0.0, 0.0)
    rules = (np.greater, np.greater_equal, np.greater_equal, np.greater)
    for name, value, rule, floor in zip(("m", "c", "k", "ts"), out, rules, floors, strict=True):
        # A broadcast (zero-stride) axis repeats its values: check them once. The damping's
        # floor differs per axis, so only its leading axis is cut.
        cut = [st == 0 and (i == 0 or np.ndim(floor) == 0) for i, st in enumerate(value.strides)]
        rows = value[tuple(slice(0, 1) if c else slice(None) for c in cut)]
        bad = ~(np.isfinite(rows) & rule(rows, floor))
        if np.any(bad):
            first = rows[bad].flat[0]
            raise ValueError(f"{name} out of range ({first}); need m > 0, c >= 0, k >= 0, ts > 0")
    return list(out)


def check_params(
    m: ArrayLike,
    c: ArrayLike,
    k: ArrayLike,
    ts: ArrayLike,
    *,
    shape: tuple[int, ...],
    c_offset: FloatArray | None = None,
) -> list[FloatArray]:
    """``m, c, k, ts`` broadcast to ``shape`` and checked as :func:`simulate` checks them.

    Raises:
        ValueError: naming the first parameter that is not finite or out of its range.
    """
    return _params(m, c, k, ts, shape=shape, c_offset=c_offset)


def _as_2d(a: FloatArray) -> FloatArray:
    """(N, ...) as (N, T) for the kernels (a view when the layout allows)."""
    return a if a.ndim == 2 else a.reshape(a.shape[0], int(np.prod(a.shape[1:], dtype=np.int64)))


def scan_affine(A: ArrayLike, b: ArrayLike, x0: ArrayLike) -> FloatArray:
    """States of ``s[n+1] = A[n] @ s[n] + b[n]`` from ``s[0] = x0``.

    Args:
        A: Transition matrices, shape ``(N, ..., 2, 2)``.
        b: Offsets, shape ``(N, ..., 2)``.
        x0: Initial state, shape ``(..., 2)`` (broadcast to the trailing shape of ``b``).

    Returns:
        States of shape ``(N + 1, ..., 2)``; row 0 is ``x0``.
    """
    A_ = np.asarray(A, dtype=np.float64)
    b_ = np.asarray(b, dtype=np.float64)
    if A_.shape[-2:] != (2, 2) or b_.shape[-1] != 2 or A_.shape[:-1] != b_.shape:
        raise ValueError(f"need A (N,...,2,2) and b (N,...,2); got {A_.shape} and {b_.shape}")
    n = A_.shape[0]
    tail = b_.shape[1:-1]
    out = np.empty((n + 1, *tail, 2))
    out[0] = np.broadcast_to(np.asarray(x0, dtype=np.float64), (*tail, 2))
    width = int(np.prod(tail, dtype=np.int64))
    kernels.affine_into(
        A_.reshape(n, width, 2, 2), b_.reshape(n, width, 2), out.reshape(n + 1, width, 2)
    )
    return out


def simulate_affine(Phi: ArrayLike, Gamma: ArrayLike, u: ArrayLike, x0: ArrayLike) -> FloatArray:
    """States of the sampled system ``s[n+1] = Phi[n] @ s[n] + Gamma[n] * u[n]``.

    Args:
        Phi: Per-step transitions from :func:`discretize`, shape ``(N, ..., 2, 2)``, or
            ``(..., 2, 2)`` for the same system at every step (told apart by the number of
            dimensions: one fewer before ``(2, 2)`` than ``u`` has).
        Gamma: Per-step input vectors from :func:`discretize`, shape ``(N, ..., 2)``, or
            ``(..., 2)`` for every step.
        u: Force held over each step, N (N m), shape ``(N, ...)``.
        x0: Initial ``(x, xdot)``, shape ``(..., 2)``.

    Returns:
        States ``(x, xdot)`` at the step boundaries, shape ``(N + 1, ..., 2)``; row 0 is ``x0``.

    Raises:
        ValueError: Shapes that do not broadcast to ``u``'s.
    """
    forces = np.asarray(u, dtype=np.float64)
    phi = np.asarray(Phi, dtype=np.float64)
    gamma = np.asarray(Gamma, dtype=np.float64)
    try:
        if phi.ndim - 2 == forces.ndim - 1:  # no leading N: the same system at every step
            phi = np.broadcast_to(phi, (*forces.shape, 2, 2))
            gamma = np.broadcast_to(gamma, (*forces.shape, 2))
        elif phi.shape[:-2] != forces.shape or gamma.shape[:-1] != forces.shape:
            raise ValueError
    except ValueError:
        raise ValueError(
            f"Phi {phi.shape} and Gamma {gamma.shape} do not fit u {forces.shape}: "
            "expected (N, ..., 2, 2) and (N, ..., 2) for u (N, ...), or no leading N"
        ) from None
    return scan_affine(np.ascontiguousarray(phi), gamma * forces[..., None], x0)


def simulate(
    m: ArrayLike,
    c: ArrayLike,
    k: ArrayLike,
    u: ArrayLike,
    x0: ArrayLike,
    ts: ArrayLike,
    *,
    c_offset: ArrayLike | None = None,
) -> FloatArray:
    """Simulate ``m x'' + c x' + k x = u`` with per-step parameters held over each step.

    Args:
        m, c, k: Per-step mass, damping and stiffness, broadcastable to the shape
            ``(N, ...)`` of ``u``.
        u: Force held over each step, N (N m), shape ``(N, ...)``.
        x0: Initial ``(x, xdot)``, shape ``(..., 2)``.
        ts: Step length, s: a number or per step, broadcastable to ``(N, ...)``.
        c_offset: Damping added to ``c`` at every step, shape ``u.shape[1:]`` (e.g. the
            intrinsic damping beside a controller's); saves forming ``c + c_offset``.

    Returns:
        States ``(x, xdot)`` at the step boundaries, shape ``(N + 1, ..., 2)``; row 0 is ``x0``.

    Raises:
        ValueError: A parameter is not finite or out of its range.
    """
    u_ = np.asarray(u, dtype=np.float64)
    if u_.ndim == 0:
        raise ValueError("u needs a leading axis of steps")
    add = np.zeros(u_.shape[1:]) if c_offset is None else np.asarray(c_offset, np.float64)
    add = np.ascontiguousarray(np.broadcast_to(add, u_.shape[1:]))
    m_, c_, k_, ts_ = _params(m, c, k, ts, shape=u_.shape, c_offset=add)
    n = u_.shape[0]
    out = np.empty((n + 1, *u_.shape[1:], 2))
    out[0] = np.broadcast_to(np.asarray(x0, dtype=np.float64), (*u_.shape[1:], 2))
    width = int(np.prod(u_.shape[1:], dtype=np.int64))
    kernels.simulate_into(
        _as_2d(m_),
        _as_2d(c_),
        add.reshape(width),
        _as_2d(k_),
        _as_2d(u_),
        _as_2d(ts_),
        out.reshape(n + 1, width, 2),
    )
    return out


def invert_steps(
    x: ArrayLike, xdot: ArrayLike, m: ArrayLike, c: ArrayLike, k: ArrayLike, ts: ArrayLike
) -> FloatArray:
    """The input held over each step that best explains consecutive states ``(x, xdot)``.

    Per step, ``u = argmin || s[n+1] - Phi s[n] - Gamma u ||`` with the position row
    weighted by ``2 / ts`` so that both rows count alike (``Gamma[0] ~ ts/2 Gamma[1]``).

    Args:
        x, xdot: (N, ...) states, m (rad) and m/s (rad/s).
        m, c, k: Per-step parameters, broadcastable to (N-1, ...).
        ts: Step lengths, s, broadcastable likewise.

    Returns:
        (N-1, ...) inputs, N (N m); exact (to rounding) when the states follow the model.
    """
    x_ = np.asarray(x, dtype=np.float64)
    v_ = np.broadcast_to(np.asarray(xdot, dtype=np.float64), x_.shape)
    if x_.ndim == 0 or x_.shape[0] < 1:
        raise ValueError("x needs a leading axis of samples")
    out = np.empty((x_.shape[0] - 1, *x_.shape[1:]))
    m_, c_, k_, ts_ = (_as_2d(a) for a in _params(m, c, k, ts, shape=out.shape))
    kernels.invert_into(_as_2d(x_), _as_2d(v_), m_, c_, k_, ts_, _as_2d(out))
    return out


def simulate_contact(
    u: ArrayLike,
    m: ArrayLike,
    c: ArrayLike,
    k: ArrayLike,
    x0: ArrayLike,
    ts: ArrayLike,
    *,
    position: float,
    stiffness: float,
) -> FloatArray:
    """One axis with a one-sided spring of ``stiffness`` N/m beyond the error ``position`` m.

    While the error is beyond ``position`` (on its side of zero) the spring adds
    ``-stiffness (x - position)`` to the input; each step is exact for the regime in force
    at its start. ``u`` is (N,), the parameters broadcast to it; returns (N + 1, 2) states.
    """
    u_ = np.asarray(u, dtype=np.float64)
    if u_.ndim != 1:
        raise ValueError(f"u must be one axis (N,); got shape {u_.shape}")
    if not (np.isfinite(stiffness) and stiffness >= 0 and np.isfinite(position)):
        raise ValueError(f"contact out of range (position {position}, stiffness {stiffness})")
    m_, c_, k_, ts_ = _params(m, c, k, ts, shape=u_.shape)
    out = np.empty((u_.shape[0] + 1, 2))
    out[0] = np.asarray(x0, dtype=np.float64)
    kernels.contact_into(u_, m_, c_, k_, ts_, float(position), float(stiffness), out)
    return out
