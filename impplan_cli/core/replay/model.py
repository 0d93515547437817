"""Replay logged errors under other gains: disturbance reconstruction, simulation, checks.

Per axis the closed loop is ``m x'' + c x' + k x = u`` with ``u = -F_ext`` and ``c`` the
total damping (controller gain plus intrinsic damping). From a log's error state
``s = (x, xdot)`` and the gains that were active, the input is recovered by inverting the
exact zero-order-hold step of :mod:`impplan_cli.core.dynamics.sampled`:

    u[n] = argmin_u || s[n+1] - Phi[n] s[n] - Gamma[n] u ||,

which needs no numerical derivative of the noisy position (``xdot`` comes from the log's
velocity signals). A Savitzky–Golay alternative estimates ``x'`` and ``x''`` from ``x``
alone (:func:`reconstruct_savgol`). The recovered ``u`` then drives the same model under a
new schedule (:func:`replay`). A force that depends on the motion itself (a contact) is
not captured by a replay of ``u``; see docs/replay.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.dynamics import kernels
from impplan_cli.core.dynamics.sampled import check_params, invert_steps, simulate, simulate_contact

FloatArray = NDArray[np.float64]

_BLOCK = 1 << 14
"""Rows per block of the sums in :func:`fit_percent`."""


def reconstruct_zoh(
    x: ArrayLike, xdot: ArrayLike, m: ArrayLike, c: ArrayLike, k: ArrayLike, ts: ArrayLike
) -> FloatArray:
    """Input ``u = -F_ext`` (N, N m) held over each step that explains the logged error states.

    Args:
        x, xdot: (N, ...) logged error and error rate, m (rad) and m/s (rad/s).
        m, c, k: Per-step inertia, total damping and stiffness in force during the log,
            broadcastable to (N, ...); only the first N-1 steps are used.
        ts: Step lengths, s: a number or per step, broadcastable to (N-1, ...).

    Returns:
        (N-1, ...) inputs; exact (to rounding) when the log follows the sampled model.
    """
    x_ = np.asarray(x, np.float64)
    m_, c_, k_ = (np.broadcast_to(np.asarray(a, np.float64), x_.shape)[:-1] for a in (m, c, k))
    return invert_steps(x_, xdot, m_, c_, k_, ts)


def reconstruct_savgol(
    x: ArrayLike,
    m: ArrayLike,
    c: ArrayLike,
    k: ArrayLike,
    ts: float,
    *,
    window: int = 11,
    polyorder: int = 3,
    held: bool = False,
) -> FloatArray:
    """Input ``u = m x'' + c x' + k x`` from ``x`` alone, derivatives by Savitzky–Golay.

    ``window`` samples (odd) and ``polyorder`` set the filter (at 400 Hz the default
    window spans 27.5 ms); within half a window of the ends the fit over the first or
    last ``window`` samples is evaluated off-centre, as scipy's ``savgol_filter`` does
    with ``mode="interp"``.

    Args:
        x: (N, ...) error, m (rad).
        m, c, k: Inertia, total damping and stiffness, broadcastable to ``x``.
        ts: Sample period, s.
        window, polyorder: The filter.
        held: Return the mean over each step's two ends, (N-1, ...), the input to hold
            over the step; else the input at the samples, (N, ...).
    """
    x_ = np.asarray(x, np.float64)
    if x_.ndim == 0 or not (polyorder < window <= x_.shape[0]) or window % 2 == 0:
        raise ValueError(
            f"need an odd window ({window}) above polyorder ({polyorder}) and within the samples"
        )
    coef1, coef2 = (savgol_weights(window, polyorder, d, ts) for d in (1, 2))
    n = x_.shape[0]
    flat = x_.reshape(n, -1)
    m_, c_, k_ = (
        np.broadcast_to(np.asarray(a, np.float64), x_.shape).reshape(n, -1) for a in (m, c, k)
    )
    out = np.empty((n - 1 if held else n, *x_.shape[1:]))
    kernels.savgol_input_into(flat, m_, c_, k_, coef1, coef2, held, out.reshape(out.shape[0], -1))
    return out


def savgol_state(x: ArrayLike, ts: float, *, window: int, polyorder: int = 3) -> FloatArray:
    """``(x, x')`` at the first sample of the Savitzky–Golay fit over the first ``window``
    samples of ``x`` (N >= window, ...): (..., 2), m and m/s (rad, rad/s).

    The state :func:`reconstruct_savgol`'s input continues from, without the sensor noise of
    the first sample.
    """
    x_ = np.asarray(x, np.float64)[:window]
    pos = savgol_weights(window, polyorder, 0, ts)[0]
    vel = savgol_weights(window, polyorder, 1, ts)[0]
    return np.stack([np.tensordot(pos, x_, axes=1), np.tensordot(vel, x_, axes=1)], axis=-1)


def savgol_weights(window: int, polyorder: int, deriv: int, ts: float) -> FloatArray:
    """Savitzky–Golay weights: row p gives the ``deriv``-th derivative at sample p of a window.

    The least-squares polynomial of degree ``polyorder`` through the ``window`` samples,
    differentiated at sample p (in units of 1/s^deriv for samples ``ts`` seconds apart):
    ``deriv! / ts^deriv`` times row ``deriv`` of the pseudo-inverse of the Vandermonde matrix
    in ``(i - p)``. Row ``window // 2`` is scipy's ``savgol_coeffs(..., use="dot")``.
    """
    out = np.empty((window, window))
    powers = np.arange(polyorder + 1)
    scale = math.factorial(deriv) / ts**deriv
    for p in range(window):
        vander = (np.arange(window, dtype=np.float64) - p)[:, None] ** powers
        out[p] = scale * np.linalg.pinv(vander)[deriv]
    return out


def replay(
    u: ArrayLike,
    m: ArrayLike,
    c: ArrayLike,
    k: ArrayLike,
    s0: ArrayLike,
    ts: ArrayLike,
    *,
    c_offset: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Error ``(x, xdot)`` (N, ...) of the model under gains ``c``, ``k`` driven by ``u``.

    Args:
        u: (N-1, ...) inputs held over each step, e.g. from :func:`reconstruct_zoh`.
        m, c, k: Per-step inertia, total damping and stiffness, broadcastable to (N-1, ...).
        s0: (..., 2) initial ``(x, xdot)``.
        ts: Step lengths, s: a number or per step, broadcastable to (N-1, ...).
        c_offset: Damping added to ``c`` at every step (e.g. the intrinsic damping).
    """
    states = simulate(m, c, k, u, s0, ts, c_offset=c_offset)
    return states[..., 0], states[..., 1]


IC_SAMPLES = 16384
"""Samples the initial state is fitted over at most (41 s at 400 Hz: the free response of any
gains worth replaying has died out long before)."""


def estimate_initial_state(
    reference: ArrayLike,
    u: ArrayLike,
    m: ArrayLike,
    c: ArrayLike,
    k: ArrayLike,
    s0: ArrayLike,
    ts: ArrayLike,
    valid: ArrayLike,
    *,
    c_offset: ArrayLike | None = None,
    samples: int = IC_SAMPLES,
) -> FloatArray:
    """The initial state from which :func:`replay` fits ``reference`` best, per column.

    The model is linear in its initial state: the replay from ``s0 + delta`` is the replay
    from ``s0`` plus the free responses to ``delta``. ``delta`` is the least-squares fit of
    those two free responses (from unit position and unit velocity) to the residual over the
    valid samples among the first ``samples``, as system identification tools estimate the
    initial condition before comparing a model with data (MATLAB's ``compare``). A state taken
    from the first samples alone carries their noise; with soft gains its error rings for
    seconds and reads as a model that does not fit.

    Args:
        reference: (N, T) the logged error, m (rad).
        u, m, c, k, ts, c_offset: As :func:`replay` (per step, N - 1 rows).
        s0: (T, 2) the first guess, ``(x, xdot)``.
        valid: (N,) samples to fit.
        samples: Fit over the first this many samples at most.

    Returns:
        (T, 2) the fitted ``(x, xdot)``; ``s0`` where fewer than 3 valid samples are there to
        fit, or where the two free responses cannot be told apart.
    """
    ref = np.asarray(reference, np.float64)
    n = min(len(ref), max(int(samples), 2))
    use = np.asarray(valid, bool)[:n]
    start = np.array(s0, np.float64)
    if use.sum() < 3:
        return start

    def head(a: ArrayLike) -> FloatArray:
        a_ = np.asarray(a, np.float64)
        return a_[: n - 1] if a_.ndim and a_.shape[0] > 1 else a_

    u_, m_, c_, k_, ts_ = (head(a) for a in (u, m, c, k, ts))
    width = ref.shape[1]
    x_a, _ = replay(u_, m_, c_, k_, start, ts_, c_offset=c_offset)
    zero = np.zeros((n - 1, width))
    free = [
        replay(zero, m_, c_, k_, np.tile(unit, (width, 1)), ts_, c_offset=c_offset)[0][use]
        for unit in ((1.0, 0.0), (0.0, 1.0))
    ]
    residual = (ref[:n] - x_a)[use]
    for j in range(width):
        basis = np.stack([free[0][:, j], free[1][:, j]], axis=1)
        delta, _, rank, _ = np.linalg.lstsq(basis, residual[:, j], rcond=None)
        if rank == 2 and np.all(np.isfinite(delta)):
            start[j] += delta
    return start


def replay_contact(
    u_free: ArrayLike,
    m: ArrayLike,
    c: ArrayLike,
    k: ArrayLike,
    s0: ArrayLike,
    ts: ArrayLike,
    *,
    position: float,
    stiffness: float,
) -> tuple[FloatArray, FloatArray]:
    """One axis with a one-sided contact spring at error ``position`` (state-dependent).

    While the error is beyond ``position`` (on its side of zero) the contact adds
    ``-stiffness (x - position)`` to the input. Each step is exact for the regime in force
    at its start.

    Args:
        u_free: (N-1,) input without the contact, N.
        m, c, k, ts: (N-1,) or scalars.
        s0: (2,) initial state.
        position: Contact surface in error coordinates, m (rad); its sign gives the side.
        stiffness: Contact stiffness, N/m (N m/rad).
    """
    states = simulate_contact(
        u_free, m, c, k, s0, ts, position=float(position), stiffness=float(stiffness)
    )
    return states[:, 0], states[:, 1]


def contact_input(x: ArrayLike, *, position: float, stiffness: float) -> FloatArray:
    """The contact spring's share of the input at error ``x``: ``-stiffness (x - position)``
    beyond the surface, 0 elsewhere."""
    x_ = np.asarray(x, np.float64)
    side = 1.0 if position >= 0 else -1.0
    inside = side * (x_ - position) > 0
    return np.asarray(np.where(inside, -stiffness * (x_ - position), 0.0), np.float64)


def fit_percent(reference: ArrayLike, estimate: ArrayLike) -> FloatArray:
    """Per column ``100 (1 - ||y - ŷ|| / ||y - mean(y)||)``, %; 100 is a perfect fit.

    NaN where the reference does not move (``||y - mean(y)||`` below 1e-12): no fit is defined.
    """
    y = np.asarray(reference, np.float64)
    e = np.asarray(estimate, np.float64)
    num2 = np.zeros(y.shape[1:])
    for lo in range(0, y.shape[0], _BLOCK):  # small working arrays however long the run
        num2 += np.square(y[lo : lo + _BLOCK] - e[lo : lo + _BLOCK]).sum(axis=0)
    return fit_from_residual(y, num2)


def fit_from_residual(reference: ArrayLike, residual2: ArrayLike) -> FloatArray:
    """:func:`fit_percent` from ``Σ (y - ŷ)²`` per column (e.g. from :func:`simulate_run`)."""
    y = np.asarray(reference, np.float64)
    mean = y.mean(axis=0)
    den2 = np.zeros(y.shape[1:])
    for lo in range(0, y.shape[0], _BLOCK):
        den2 += np.square(y[lo : lo + _BLOCK] - mean).sum(axis=0)
    num, den = np.sqrt(np.asarray(residual2, np.float64)), np.sqrt(den2)
    with np.errstate(divide="ignore", invalid="ignore"):
        fit = 100.0 * (1.0 - num / den)
    return np.asarray(np.where(den > 1e-12, fit, np.nan), np.float64)


@dataclass(frozen=True)
class BoundCheck:
    """|x| <= b per axis: worst margin ``min(b - |x|)``, where, and the number of violations."""

    max_abs_error: FloatArray
    bound_min: FloatArray
    worst_margin: FloatArray
    t_worst: FloatArray
    violations: NDArray[np.int64]


@dataclass(frozen=True)
class RunFigures:
    """A run's bound check and impedance-force figures: ``peak_force``, ``rms_force`` (6,) N."""

    bounds: BoundCheck
    peak_force: FloatArray
    rms_force: FloatArray


def run_figures(
    t: ArrayLike,
    x: ArrayLike,
    xdot: ArrayLike,
    d: ArrayLike,
    k: ArrayLike,
    b: ArrayLike,
    valid: ArrayLike | None = None,
) -> RunFigures:
    """Bounds and forces of a run over its valid samples, in one pass without copies.

    Args:
        t: (N,) s.
        x, xdot: (N, T) error and rate, m (rad) and m/s (rad/s).
        d, k: Controller damping and stiffness, broadcastable to (N, T).
        b: Bounds, m (rad), broadcastable to (N, T).
        valid: (N,) samples to use; all when None.

    Returns:
        The check of ``|x| <= b`` (as :func:`check_bounds`) and the peak and RMS of the
        impedance force ``k x + d xdot`` (0 where no sample is valid).
    """
    t_ = np.asarray(t, np.float64)
    x_ = np.asarray(x, np.float64)
    shape = x_.shape
    xdot_, d_, k_, b_ = (np.broadcast_to(np.asarray(a, np.float64), shape) for a in (xdot, d, k, b))
    use = np.ones(shape[0], bool) if valid is None else np.asarray(valid, bool)
    floats = np.empty((5, shape[1]))
    ints = np.empty((3, shape[1]), np.int64)
    kernels.run_figures_into(x_, xdot_, d_, k_, b_, use, floats, ints)
    return _figures(t_, floats, ints, shape[1])


def _figures(t: FloatArray, floats: FloatArray, ints: NDArray[np.int64], width: int) -> RunFigures:
    """The figures from the sums of :func:`kernels.run_figures_into`."""
    count = ints[2]
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.where(count > 0, np.sqrt(floats[4] / np.maximum(count, 1)), 0.0)
    bounds = BoundCheck(
        max_abs_error=floats[0].copy(),
        bound_min=floats[1].copy(),
        worst_margin=floats[2].copy(),
        t_worst=t[ints[0]] if len(t) else np.full(width, np.nan),
        violations=ints[1].copy(),
    )
    return RunFigures(bounds, floats[3].copy(), np.asarray(rms, np.float64))


@dataclass(frozen=True)
class RunSummary:
    """What :func:`simulate_run` keeps of a run: its figures, not its states.

    Attributes:
        figures: As :func:`run_figures` computes them from the states.
        max_abs_all: (T,) max |x| over every sample, valid or not, m (rad).
        residual2: (T,) ``Σ (reference - x)²`` over the valid samples (0 without a reference).
    """

    figures: RunFigures
    max_abs_all: FloatArray
    residual2: FloatArray


def simulate_run(
    u: ArrayLike,
    m: ArrayLike,
    c: ArrayLike,
    k: ArrayLike,
    s0: ArrayLike,
    ts: ArrayLike,
    *,
    t: ArrayLike,
    d_force: ArrayLike,
    k_force: ArrayLike,
    b: ArrayLike,
    valid: ArrayLike,
    c_offset: ArrayLike | None = None,
    reference: ArrayLike | None = None,
) -> RunSummary:
    """:func:`replay` and :func:`run_figures` in one pass that keeps no states.

    The same recursion as :func:`replay` (so the same states, bit for bit), each sample's
    figures taken as it is reached: for a long log this saves the (N, T, 2) states.

    Args:
        u, m, c, k, s0, ts, c_offset: As for :func:`replay`, u (N-1, T).
        t: (N,) s.
        d_force, k_force: Controller gains of the impedance force, broadcastable to (N, T).
        b: Bounds, broadcastable to (N, T).
        valid: (N,) samples that count in the figures.
        reference: (N, T) error to compare the states with (for :func:`fit_from_residual`).
    """
    u_ = np.asarray(u, np.float64)
    if u_.ndim != 2:
        raise ValueError("u must be (N-1, T)")
    n, width = u_.shape[0] + 1, u_.shape[1]
    add = np.zeros(width) if c_offset is None else np.asarray(c_offset, np.float64)
    add = np.ascontiguousarray(np.broadcast_to(add, (width,)))
    m_, c_, k_, ts_ = check_params(m, c, k, ts, shape=u_.shape, c_offset=add)
    shape = (n, width)
    d_, kf_, b_ = (np.broadcast_to(np.asarray(a, np.float64), shape) for a in (d_force, k_force, b))
    ref = np.zeros((0, width)) if reference is None else np.asarray(reference, np.float64)
    if ref.shape[0] and ref.shape != shape:
        raise ValueError(f"reference must be {shape}")
    floats = np.empty((7, width))
    ints = np.empty((3, width), np.int64)
    x0 = np.ascontiguousarray(np.broadcast_to(np.asarray(s0, np.float64), (width, 2)))
    kernels.simulate_figures_into(
        m_, c_, add, k_, u_, ts_, x0, d_, kf_, b_, np.asarray(valid, bool), ref, floats, ints
    )
    t_ = np.asarray(t, np.float64)
    figures = _figures(t_, floats[:5], ints, width)
    return RunSummary(figures, floats[5].copy(), floats[6].copy())


def check_bounds(t: ArrayLike, x: ArrayLike, b: ArrayLike) -> BoundCheck:
    """Compare the error ``x`` (N, 6) with the bounds ``b`` (N, 6 or 6,) sample by sample."""
    return run_figures(t, x, 0.0, 0.0, 0.0, b).bounds


def impedance_force(x: ArrayLike, xdot: ArrayLike, d: ArrayLike, k: ArrayLike) -> FloatArray:
    """The controller's force ``k x + d x'`` (N or N m) that the robot exerts against the error."""
    force = np.multiply(np.asarray(k, np.float64), np.asarray(x, np.float64))
    force += np.asarray(d, np.float64) * np.asarray(xdot, np.float64)
    return np.asarray(force, np.float64)
