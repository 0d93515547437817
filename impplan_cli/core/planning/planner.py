"""The gain-schedule planner: damping and stiffness for every sample of m(t) and b(t).

Per axis and sample (docs/method.md has the derivation):

1. the constraint's damping ``d* = kappa(b) m`` (:mod:`impplan_cli.core.planning.peaks`): the
   paper's linear bound (eq. 20) or the exact worst-case peak (eq. 12, Lambert W);
2. clipped to the intersection of the damping limits ``[l_d, u_d]``, the stiffness limits
   as damping limits ``[2 zeta sqrt(l_k m), 2 zeta sqrt(u_k m)]`` and, with intrinsic
   damping, ``d_total >= d_intrinsic`` (commanded damping >= 0). When the intersection is
   empty, ``b <= x0_max`` or ``d*`` is above the upper limit, the bound cannot be
   guaranteed (the paper's Remark 2): the sample is marked infeasible and its guaranteed
   peak is reported;
3. decreases slowed down to keep the time-varying system stable (eq. 24,
   :mod:`impplan_cli.core.planning.ratelimit`);
4. ``k = d_total^2 / (4 m zeta^2)`` and the commanded ``d = d_total - d_intrinsic``.

:func:`plan_schedule` does this offline on whole arrays; :class:`Planner` does it one
control step at a time, in plain Python, with the same arithmetic.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.planning.limits import (
    PAPER_L_D,
    PAPER_L_K,
    PAPER_U_D,
    PAPER_U_K,
    Limits,
    check_positive,
    clip_axis,
    clip_to_limits,
    six,
)
from impplan_cli.core.planning.online import Planner
from impplan_cli.core.planning.peaks import Constraint, check_zeta, damping_kappa, worst_case_peak
from impplan_cli.core.planning.ratelimit import DEFAULT_MARGIN, rate_limit_mask
from impplan_cli.core.planning.schedule import LIMIT_CODES, Schedule
from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES

__all__ = [
    "PAPER_L_D",
    "PAPER_L_K",
    "PAPER_U_D",
    "PAPER_U_K",
    "Limits",
    "Planner",
    "check_positive",
    "clip_to_limits",
    "d_star_range",
    "estimate_mdot",
    "plan_schedule",
    "row_kappa",
]

FloatArray = NDArray[np.float64]


def estimate_mdot(m: ArrayLike, ts: float, *, window_s: float = 0.1, axis: int = 0) -> FloatArray:
    """Inertia rate from an inertia series: central differences of a moving average.

    The derivative of a centred moving average of ``W = 2h + 1`` samples is a difference
    of its end samples, ``(m[n+h+1] + m[n+h] - m[n-h] - m[n-h-1]) / (2 W ts)``. Where the
    window does not fit (the first and last ``h + 1`` samples, or a series shorter than
    ``W + 2``) the least-squares slope of the end window is used.

    Args:
        m: (N, ...) inertia at ``ts`` spacing, kg.
        ts: Sampling time, s.
        window_s: Width of the moving average, s.
        axis: The time axis of ``m``.

    Returns:
        mdot like ``m``, kg/s; zeros for a single sample.
    """
    arr = np.asarray(m, dtype=np.float64)
    if axis != 0:
        return np.moveaxis(estimate_mdot(np.moveaxis(arr, axis, 0), ts, window_s=window_s), 0, axis)
    n = arr.shape[0]
    if n < 2:
        return np.zeros_like(arr)
    half = max(0, round(window_s / ts / 2.0))
    if half == 0:
        return np.asarray(np.gradient(arr, ts, axis=0), np.float64)
    width = 2 * half + 1
    if n < width + 2:
        return np.array(np.broadcast_to(_slope(arr, ts), arr.shape), dtype=np.float64)
    out = np.empty_like(arr)
    inner = out[half + 1 : n - 1 - half]
    np.add(arr[2 * half + 2 :], arr[2 * half + 1 : n - 1], out=inner)
    inner -= arr[1 : n - 2 * half - 1]
    inner -= arr[: n - 2 * half - 2]
    inner *= 1.0 / (2.0 * width * ts)
    # The ends, where the window does not fit: the least-squares slope of the end window.
    out[: half + 1] = _slope(arr[:width], ts)
    out[n - 1 - half :] = _slope(arr[n - width :], ts)
    return out


def _slope(arr: FloatArray, ts: float) -> FloatArray:
    """Least-squares slope of the rows of ``arr`` against time, per column."""
    n = arr.shape[0]
    centred = (np.arange(n) - (n - 1) / 2.0).reshape((-1,) + (1,) * (arr.ndim - 1))
    return np.asarray(
        (centred * (arr - arr.mean(axis=0))).sum(axis=0) / ((centred**2).sum() * ts), np.float64
    )


_BLOCK = 16384


def _blocks(n: int) -> list[slice]:
    """Slices of a cache-friendly size (the elementwise steps run block by block)."""
    return [slice(i, min(i + _BLOCK, n)) for i in range(0, n, _BLOCK)] or [slice(0, 0)]


def axis_kappa(
    b: FloatArray, x0: float, xd: float, constraint: Constraint, zeta: float
) -> FloatArray:
    """``kappa`` (1/s) for every sample of one axis' bounds, once per run of equal bounds."""
    n = b.shape[0]
    if n <= 1:
        return damping_kappa(b, x0, xd, constraint=constraint, zeta=zeta)
    change = np.empty(n, dtype=bool)
    change[0] = True
    np.not_equal(b[1:], b[:-1], out=change[1:])
    return _kappa_on_rows(b, np.flatnonzero(change), x0, xd, constraint, zeta)


def _transpose(arr: FloatArray) -> FloatArray:
    """``arr.T`` as a C-contiguous copy, in blocks (about twice as fast as ``arr.T.copy()``)."""
    out = np.empty(arr.shape[::-1])
    for i in range(0, arr.shape[0], 4096):
        out[:, i : i + 4096] = arr[i : i + 4096].T
    return out


def _change_rows(b: FloatArray) -> NDArray[np.intp]:
    """Rows where any axis' bound differs from the previous row (and row 0)."""
    flat = np.flatnonzero(b[1:] != b[:-1])  # mostly False: cheaper than any(axis=1)
    rows = np.unique(flat // b.shape[1]) + 1
    return np.concatenate([np.zeros(1, dtype=np.intp), rows.astype(np.intp)])


def _kappa_on_rows(
    b: FloatArray,
    starts: NDArray[np.intp],
    x0: float,
    xd: float,
    constraint: Constraint,
    zeta: float,
) -> FloatArray:
    """``kappa`` of one axis' bounds ``b`` (N,), piecewise constant from each of ``starts``."""
    n = b.shape[0]
    kappa = damping_kappa(b[starts], x0, xd, constraint=constraint, zeta=zeta)
    if len(starts) == n:
        return kappa
    return np.repeat(kappa, _run_lengths(starts, n))


def _run_lengths(starts: NDArray[np.intp], n: int) -> NDArray[np.intp]:
    """Lengths of the runs beginning at ``starts`` (increasing, from 0) in ``n`` samples."""
    lengths = np.empty(len(starts), dtype=np.intp)
    np.subtract(starts[1:], starts[:-1], out=lengths[:-1])
    lengths[-1] = n - starts[-1]
    return lengths


def d_star_range(
    b: FloatArray,
    m: FloatArray,
    x0: FloatArray,
    xd: FloatArray,
    constraint: Constraint,
    zeta: float,
) -> tuple[FloatArray, FloatArray]:
    """Per axis ``(min, max)`` over the samples of ``d* = kappa(b) m``, without an (N, 6) array.

    ``kappa`` is constant on each run of equal bounds and >= 0, so the extremes are those of
    ``kappa`` times each run's inertia extremes.
    """
    b = np.broadcast_to(np.asarray(b, np.float64), np.shape(m))
    lo, hi = np.empty(len(AXES)), np.empty(len(AXES))
    starts = _change_rows(b) if b.shape[0] > 1 else np.zeros(1, dtype=np.intp)
    for j in range(len(AXES)):
        kappa = damping_kappa(b[starts, j], x0[j], xd[j], constraint=constraint, zeta=zeta)
        col = np.ascontiguousarray(m[:, j])
        with np.errstate(invalid="ignore"):
            seg_lo = kappa * np.minimum.reduceat(col, starts)
            seg_hi = kappa * np.maximum.reduceat(col, starts)
        lo[j], hi[j] = float(np.nanmin(seg_lo)), float(np.nanmax(seg_hi))
    return lo, hi


def row_kappa(
    b: FloatArray, x0: FloatArray, xd: FloatArray, constraint: Constraint, zeta: float
) -> FloatArray:
    """:func:`axis_kappa` for (N, 6) bounds."""
    b = np.asarray(b, np.float64)
    if b.ndim == 1:
        return damping_kappa(b, x0, xd, constraint=constraint, zeta=zeta)
    return np.column_stack(
        [axis_kappa(b[:, j], float(x0[j]), float(xd[j]), constraint, zeta) for j in range(6)]
    )


def _broadcast_rows(name: str, value: ArrayLike, n: int | None) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != len(AXES):
        raise ConfigError(
            f"{name} needs {len(AXES)} columns in axis order", value=f"shape {arr.shape}"
        )
    if n is not None and arr.shape[0] not in (1, n):
        raise ConfigError(f"{name} has {arr.shape[0]} samples, expected {n}")
    return arr


def plan_schedule(
    m: ArrayLike,
    b: ArrayLike,
    *,
    x0_max: ArrayLike,
    xdot0_max: ArrayLike,
    ts: float,
    t: ArrayLike | None = None,
    limits: Limits | None = None,
    constraint: Constraint = "exact",
    zeta: float = 1.0,
    d_intrinsic: ArrayLike | None = None,
    mdot: ArrayLike | None = None,
    margin: float = DEFAULT_MARGIN,
    mdot_window_s: float = 0.1,
    inputs: dict[str, Any] | None = None,
    keep_d_star: bool = False,
) -> Schedule:
    """Plan damping and stiffness for every sample (offline, vectorised).

    Args:
        m: (N, 6) or (6,) inertia, kg / kg m^2.
        b: (N, 6) or (6,) error bounds, m / rad.
        x0_max, xdot0_max: (6,) worst-case initial errors, m (rad) and m/s (rad/s).
        ts: Sampling time, s.
        t: (N,) sample times, s; default ``ts * arange(N)``. With ``t``, constant ``m`` and
            ``b`` (one row) are held over all of its samples.
        limits: Actuation limits; default the paper's.
        constraint: ``"exact"`` (Lambert W, less conservative) or ``"linear"`` (eq. 20).
        zeta: Damping ratio (1 = critically damped, the paper's choice).
        d_intrinsic: (6,) identified intrinsic damping; the commanded damping is the
            planned total minus this.
        mdot: Inertia rate for eq. 24: (N, 6), (6,) or scalar (a constant worst case),
            or None to estimate it from ``m`` (:func:`estimate_mdot`).
        margin: Relative strict margin of the rate limit.
        mdot_window_s: Smoothing window of the mdot estimate, s.
        inputs: JSON-ready description of the inputs, stored in the schedule.
        keep_d_star: Also return the constraint's damping before the limits (N, 6)
            (:func:`d_star_range` gives its range without the array).

    Returns:
        The schedule, with per-sample limit codes, feasibility and guaranteed peak.

    Raises:
        ConfigError: Non-positive ``ts``, ``m`` or ``b``; bad shapes; bad limits.
    """
    if not (math.isfinite(ts) and ts > 0.0):
        raise ConfigError("ts must be > 0", value=ts)
    try:
        check_zeta(zeta)
    except ValueError:
        raise ConfigError("zeta must be > 0", value=zeta) from None
    if not 0.0 <= margin < 1.0:
        raise ConfigError("the rate-limit margin must be in [0, 1)", value=margin)
    limits = limits or Limits()
    m_rows = _broadcast_rows("m", m, None)
    b_rows = _broadcast_rows("b", b, None)
    n = max(m_rows.shape[0], b_rows.shape[0])
    if t is not None:
        n = max(n, int(np.shape(t)[0]) if np.ndim(t) else 1)
    for name, rows_ in (("m", m_rows), ("b", b_rows)):
        if rows_.shape[0] not in (1, n):
            raise ConfigError(f"{name} has {rows_.shape[0]} samples, the schedule {n}")
    check_positive(b_rows, "b")
    constant_m, constant_b = m_rows.shape[0] == 1, b_rows.shape[0] == 1
    b_arr = np.broadcast_to(b_rows, (n, len(AXES))) if constant_b else b_rows
    x0 = check_positive(np.asarray(six(x0_max, "x0_max")), "x0_max", strict=False)
    xd = check_positive(np.asarray(six(xdot0_max, "xdot0_max")), "xdot0_max", strict=False)
    d_int = (
        np.zeros(len(AXES)) if d_intrinsic is None else np.asarray(six(d_intrinsic, "d_intrinsic"))
    )
    check_positive(d_int, "d_intrinsic", strict=False)
    t_arr = ts * np.arange(n, dtype=np.float64) if t is None else np.asarray(t, np.float64)
    if t_arr.shape != (n,):
        raise ConfigError("t must have one time per sample", value=f"{t_arr.shape} vs {n}")

    # Axis-major layout: every axis contiguous; a constant inertia stays a broadcast view.
    if constant_m:
        m_t = np.broadcast_to(check_positive(m_rows, "m")[0][:, None], (len(AXES), n))
    else:
        m_t = _transpose(m_rows)
    if mdot is not None:
        given = np.asarray(mdot, dtype=np.float64)
        if given.ndim < 2:
            mdot_t = np.broadcast_to(np.asarray(six(given, "mdot"))[:, None], (len(AXES), n))
        else:
            mdot_t = np.ascontiguousarray(np.broadcast_to(given, (n, len(AXES))).T)
    elif constant_m:
        mdot_t = np.broadcast_to(np.zeros((len(AXES), 1)), (len(AXES), n))
    else:
        mdot_t = np.empty(m_t.shape)
        for j in range(len(AXES)):  # one contiguous axis at a time
            mdot_t[j] = estimate_mdot(m_t[j], ts, window_s=mdot_window_s)
    m_lo, m_hi = m_t.min(axis=1), m_t.max(axis=1)
    if not (np.all(m_lo > 0.0) and np.all(m_hi < math.inf)):
        check_positive(m_rows, "m")  # raises with the offending value
    md_lo, md_hi = mdot_t.min(axis=1), mdot_t.max(axis=1)
    if not (np.isfinite(md_lo).all() and np.isfinite(md_hi).all()):
        raise ConfigError("mdot must be finite")

    starts = np.zeros(1, dtype=np.intp) if constant_b else _change_rows(b_arr)
    shape = (len(AXES), n)
    d_total, k, peak = (np.empty(shape) for _ in range(3))
    d_star = np.empty(shape) if keep_d_star else None
    scratch = np.empty(min(n, _BLOCK))
    code = np.empty(shape, dtype=np.int8)
    feasible = np.empty(shape, dtype=bool)
    d_cmd = np.empty(shape) if d_intrinsic is not None else d_total
    four_z2 = 4.0 * zeta * zeta
    for j in range(len(AXES)):
        mj = m_t[j]
        kappa = _kappa_on_rows(b_arr[:, j], starts, float(x0[j]), float(xd[j]), constraint, zeta)
        lim = limits.axis(j, zeta=zeta, d_intrinsic=float(d_int[j]))
        m_range = (float(m_lo[j]), float(m_hi[j]))
        for rows in _blocks(n):
            target = scratch[: rows.stop - rows.start] if d_star is None else d_star[j, rows]
            np.multiply(kappa[rows], mj[rows], out=target)
            clip_axis(
                target,
                mj[rows],
                lim,
                m_range=m_range,
                out=(d_total[j, rows], code[j, rows], feasible[j, rows]),
            )
        try:
            _, raised = rate_limit_mask(
                d_total[j],
                mj,
                mdot_t[j],
                ts,
                margin=margin,
                out=d_total[j],
                ranges=(m_lo[j : j + 1], m_hi[j : j + 1], md_lo[j : j + 1], md_hi[j : j + 1]),
            )
        except ValueError as err:
            raise ConfigError(str(err), hint="smooth the inertia or pass --mdot") from None
        code[j, raised] = LIMIT_CODES["rate"]
        positive = lim.l_d > 0.0 or lim.d_intrinsic > 0.0
        for rows in _blocks(n):
            _gains_block(
                d_total[j, rows],
                mj[rows],
                float(x0[j]),
                float(xd[j]),
                zeta,
                four_z2,
                k[j, rows],
                peak[j, rows],
                positive=positive,
            )
            if d_intrinsic is not None:
                np.subtract(d_total[j, rows], d_int[j], out=d_cmd[j, rows])
    return Schedule(
        ts=float(ts),
        t=t_arr,
        m=m_t.T,
        b=b_arr,
        d=d_cmd.T,
        k=k.T,
        d_total=d_total.T if d_intrinsic is not None else None,
        mdot=mdot_t.T,
        limit=code.T,
        feasible=feasible.T,
        peak=peak.T,
        d_star=None if d_star is None else d_star.T,
        constraint=constraint,
        zeta=float(zeta),
        d_intrinsic=d_int if d_intrinsic is not None else None,
        inputs=dict(inputs or {}),
    )


def _gains_block(
    d: FloatArray,
    m: FloatArray,
    x0: float,
    xd: float,
    zeta: float,
    four_z2: float,
    k_out: FloatArray,
    peak_out: FloatArray,
    *,
    positive: bool = False,
) -> None:
    """``k = d (d/m) / (4 zeta^2)`` and the guaranteed peak, into ``k_out`` and ``peak_out``."""
    r = d / m
    np.multiply(d, r, out=k_out)
    k_out /= four_z2
    if xd <= 0.0:
        peak_out[...] = np.where(d > 0.0, x0, np.inf)
        return
    if zeta != 1.0 or not (positive or (d.size and d.min() > 0.0)):
        peak_out[...] = worst_case_peak(d, m, x0, xd, zeta=zeta)
        return
    # Eq. 12 with q = 2 m xdot0 / d: peak = (q + x0) exp(-q / (q + x0)).
    neg_q = np.divide(-2.0 * xd, r, out=r)
    s = np.subtract(x0, neg_q)
    np.divide(neg_q, s, out=neg_q)
    np.exp(neg_q, out=neg_q)
    np.multiply(s, neg_q, out=peak_out)
