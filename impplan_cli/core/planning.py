"""The gain-schedule planner: damping and stiffness for every sample of m(t) and b(t).

Per axis and sample (docs/method.md has the derivation):

1. the constraint's damping ``d* = kappa(b) m`` (:mod:`impplan_cli.core.peaks`): the
   paper's linear bound (eq. 20) or the exact worst-case peak (eq. 12, Lambert W);
2. clipped to the intersection of the damping limits ``[l_d, u_d]``, the stiffness limits
   as damping limits ``[2 zeta sqrt(l_k m), 2 zeta sqrt(u_k m)]`` and, with intrinsic
   damping, ``d_total >= d_intrinsic`` (commanded damping >= 0). When the intersection is
   empty, ``b <= x0_max`` or ``d*`` is above the upper limit, the bound cannot be
   guaranteed (the paper's Remark 2): the sample is marked infeasible and its guaranteed
   peak is reported;
3. decreases slowed down to keep the time-varying system stable (eq. 24,
   :mod:`impplan_cli.core.ratelimit`);
4. ``k = d_total^2 / (4 m zeta^2)`` and the commanded ``d = d_total - d_intrinsic``.

:func:`plan_schedule` does this offline on whole arrays; :class:`Planner` does it one
control step at a time, in plain Python, with the same arithmetic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.peaks import Constraint, check_zeta, damping_kappa, worst_case_peak
from impplan_cli.core.ratelimit import DEFAULT_MARGIN, rate_limit_mask
from impplan_cli.core.schedule import LIMIT_CODES, Schedule
from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]

PAPER_L_K = (300.0, 300.0, 300.0, 200.0, 200.0, 200.0)
PAPER_U_K = (1800.0, 1800.0, 1800.0, 400.0, 400.0, 400.0)
PAPER_L_D = (230.0, 230.0, 230.0, 19.0, 36.0, 38.0)
PAPER_U_D = (450.0, 450.0, 450.0, 34.0, 85.0, 69.0)


def _six(values: ArrayLike, name: str) -> tuple[float, ...]:
    arr = np.atleast_1d(np.asarray(values, dtype=np.float64))
    if arr.shape == (1,):
        arr = np.repeat(arr, len(AXES))
    if arr.shape != (len(AXES),):
        raise ConfigError(
            f"{name} needs {len(AXES)} values, got {arr.size}",
            value=",".join(f"{v:g}" for v in arr.ravel()),
            hint=f"give them in axis order {' '.join(AXES)}",
        )
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Limits:
    """Actuation limits per axis: damping ``[l_d, u_d]``, stiffness ``[l_k, u_k]``.

    Defaults are the paper's (Sec. IV). Units N s/m (N m s/rad) and N/m (N m/rad);
    upper limits may be infinite.

    Raises:
        ConfigError: A vector without six values, a negative or NaN limit, ``l > u``.
    """

    l_d: tuple[float, ...] = PAPER_L_D
    u_d: tuple[float, ...] = PAPER_U_D
    l_k: tuple[float, ...] = PAPER_L_K
    u_k: tuple[float, ...] = PAPER_U_K

    def __post_init__(self) -> None:
        for name in ("l_d", "u_d", "l_k", "u_k"):
            values = _six(getattr(self, name), name)
            object.__setattr__(self, name, values)
            bad = [v for v in values if math.isnan(v) or v < 0.0]
            if bad:
                raise ConfigError(f"{name} must be >= 0", value=bad[0])
        for lower, upper in (("l_d", "u_d"), ("l_k", "u_k")):
            for axis, lo, hi in zip(AXES, getattr(self, lower), getattr(self, upper), strict=True):
                if lo > hi or math.isinf(lo):
                    raise ConfigError(
                        f"{lower} > {upper} on axis {axis}",
                        value=f"{lo:g} > {hi:g}",
                        hint=f"make {lower} <= {upper}",
                    )

    def to_json(self) -> dict[str, list[float]]:
        """``{"l_d": [...], "u_d": [...], "l_k": [...], "u_k": [...]}``."""
        return {name: list(getattr(self, name)) for name in ("l_d", "u_d", "l_k", "u_k")}


def check_positive(values: ArrayLike, name: str, *, strict: bool = True) -> FloatArray:
    """``values`` as a float array; ConfigError unless all are finite and > 0 (or >= 0)."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.size == 0:
        return arr
    low, high = arr.min(), arr.max()
    if not ((low > 0.0 if strict else low >= 0.0) and high < math.inf):
        ok = np.isfinite(arr) & ((arr > 0.0) if strict else (arr >= 0.0))
        bad = arr[~ok].ravel()[0]
        raise ConfigError(f"{name} must be {'> 0' if strict else '>= 0'}", value=f"{bad:g}")
    return arr


def estimate_mdot(m: ArrayLike, ts: float, *, window_s: float = 0.1) -> FloatArray:
    """Inertia rate from an inertia series: central differences of a moving average.

    The derivative of a centred moving average of ``W = 2h + 1`` samples is a difference
    of its end samples, ``(m[n+h+1] + m[n+h] - m[n-h] - m[n-h-1]) / (2 W ts)``. Where the
    window does not fit (the first and last ``h + 1`` samples, or a series shorter than
    ``W + 2``) the least-squares slope of the end window is used.

    Args:
        m: (N, ...) inertia at ``ts`` spacing, kg.
        ts: Sampling time, s.
        window_s: Width of the moving average, s.

    Returns:
        (N, ...) mdot, kg/s; zeros for a single sample.
    """
    arr = np.asarray(m, dtype=np.float64)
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


_BLOCK_ROWS = 16384


def _blocks(n: int) -> list[slice]:
    """Row slices of a cache-friendly size (the elementwise steps run block by block)."""
    return [slice(i, min(i + _BLOCK_ROWS, n)) for i in range(0, n, _BLOCK_ROWS)] or [slice(0, 0)]


def row_kappa(
    b: FloatArray, x0: FloatArray, xd: FloatArray, constraint: Constraint, zeta: float
) -> FloatArray:
    """``kappa`` for every sample, computed once per run of equal bounds."""
    n = b.shape[0]
    if n <= 1:
        return damping_kappa(b, x0, xd, constraint=constraint, zeta=zeta)
    change = np.empty(n, dtype=bool)
    change[0] = True
    np.any(b[1:] != b[:-1], axis=1, out=change[1:])
    starts = np.flatnonzero(change)
    kappa = damping_kappa(b[starts], x0, xd, constraint=constraint, zeta=zeta)
    if len(starts) == n:
        return kappa
    lengths = np.diff(np.append(starts, n))
    return np.repeat(kappa, lengths, axis=0)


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
) -> Schedule:
    """Plan damping and stiffness for every sample (offline, vectorised).

    Args:
        m: (N, 6) or (6,) inertia, kg / kg m^2.
        b: (N, 6) or (6,) error bounds, m / rad.
        x0_max, xdot0_max: (6,) worst-case initial errors, m (rad) and m/s (rad/s).
        ts: Sampling time, s.
        t: (N,) sample times, s; default ``ts * arange(N)``.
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
    m_arr = np.ascontiguousarray(np.broadcast_to(check_positive(m_rows, "m"), (n, len(AXES))))
    b_arr = np.ascontiguousarray(np.broadcast_to(check_positive(b_rows, "b"), (n, len(AXES))))
    x0 = check_positive(np.asarray(_six(x0_max, "x0_max")), "x0_max", strict=False)
    xd = check_positive(np.asarray(_six(xdot0_max, "xdot0_max")), "xdot0_max", strict=False)
    d_int = (
        np.zeros(len(AXES)) if d_intrinsic is None else np.asarray(_six(d_intrinsic, "d_intrinsic"))
    )
    check_positive(d_int, "d_intrinsic", strict=False)
    t_arr = ts * np.arange(n, dtype=np.float64) if t is None else np.asarray(t, np.float64)
    if t_arr.shape != (n,):
        raise ConfigError("t must have one time per sample", value=f"{t_arr.shape} vs {n}")

    if mdot is None:
        mdot_arr = estimate_mdot(m_arr, ts, window_s=mdot_window_s)
    else:
        mdot_arr = np.asarray(mdot, dtype=np.float64)
        if mdot_arr.ndim < 2:
            mdot_arr = np.asarray(_six(mdot_arr, "mdot"))
        mdot_arr = np.ascontiguousarray(np.broadcast_to(mdot_arr, (n, len(AXES))))
    if not np.isfinite(mdot_arr).all():
        raise ConfigError("mdot must be finite")

    kappa = row_kappa(b_arr, x0, xd, constraint, zeta)
    d_star = np.empty_like(m_arr)
    d_clip = np.empty_like(m_arr)
    code = np.empty(m_arr.shape, dtype=np.int8)
    feasible = np.empty(m_arr.shape, dtype=bool)
    for rows in _blocks(n):
        np.multiply(kappa[rows], m_arr[rows], out=d_star[rows])
        d_clip[rows], code[rows], feasible[rows] = clip_to_limits(
            d_star[rows], m_arr[rows], limits, zeta, d_int
        )
    try:
        d_total, raised = rate_limit_mask(d_clip, m_arr, mdot_arr, ts, margin=margin)
    except ValueError as err:
        raise ConfigError(str(err), hint="smooth the inertia or pass --mdot") from None
    k = np.empty_like(m_arr)
    peak = np.empty_like(m_arr)
    d_cmd = np.empty_like(m_arr) if d_intrinsic is not None else d_total
    four_z2 = 4.0 * zeta * zeta
    for rows in _blocks(n):
        dt = d_total[rows]
        np.copyto(code[rows], np.int8(LIMIT_CODES["rate"]), where=raised[rows])
        k_rows = np.multiply(dt, dt, out=k[rows])
        k_rows /= m_arr[rows]
        k_rows /= four_z2
        peak[rows] = worst_case_peak(dt, m_arr[rows], x0, xd, zeta=zeta)
        if d_intrinsic is not None:
            np.subtract(dt, d_int, out=d_cmd[rows])
    return Schedule(
        ts=float(ts),
        t=t_arr,
        m=m_arr,
        b=b_arr,
        d=d_cmd,
        k=k,
        d_total=d_total if d_intrinsic is not None else None,
        mdot=mdot_arr,
        limit=code,
        feasible=feasible,
        peak=peak,
        d_star=d_star,
        constraint=constraint,
        zeta=float(zeta),
        d_intrinsic=d_int if d_intrinsic is not None else None,
        inputs=dict(inputs or {}),
    )


def clip_to_limits(
    d_star: FloatArray,
    m: FloatArray,
    limits: Limits,
    zeta: float,
    d_intrinsic: FloatArray,
) -> tuple[FloatArray, NDArray[np.int8], NDArray[np.bool_]]:
    """Clip ``d_star`` to the limits' intersection; mark what limited it and feasibility.

    Returns:
        ``(d, code, feasible)``: the clipped total damping, limit codes (into
        :data:`~impplan_cli.core.schedule.LIMIT_NAMES`), and whether the sample's bound
        is guaranteed within the limits (Remark 2: not when the intersection is empty or
        ``d_star`` is above the upper limit, including ``b <= x0_max`` where it is infinite).
    """
    c_lk, c_uk = _stiffness_factors(limits, zeta)
    l_d = np.asarray(limits.l_d)
    u_d = np.asarray(limits.u_d)
    sqrt_m = np.sqrt(m)
    lo = c_lk * sqrt_m
    lo_is_k = lo > l_d
    np.maximum(lo, l_d, out=lo)
    # Codes as int8 arithmetic on boolean views: l_d = 1 or l_k = 3, u_d = 2 or u_k = 4.
    lo_code = lo_is_k.view(np.int8) * np.int8(2) + np.int8(LIMIT_CODES["l_d"])
    hi = np.multiply(c_uk, sqrt_m, out=sqrt_m)
    hi_is_k = hi < u_d
    np.minimum(hi, u_d, out=hi)
    hi_code = hi_is_k.view(np.int8) * np.int8(2) + np.int8(LIMIT_CODES["u_d"])
    below = d_star < lo
    over = d_star > hi
    over |= lo > hi
    d = np.maximum(d_star, lo, out=lo)
    np.minimum(d, hi, out=d)
    code = below.view(np.int8) * lo_code
    code = np.where(over, hi_code, code)
    if np.any(d_intrinsic > 0.0):
        # The commanded damping d_total - d_intrinsic never goes negative, even above the
        # upper limits (then the limits cannot all hold: not feasible).
        floor = d < d_intrinsic
        np.maximum(d, d_intrinsic, out=d)
        code = np.where(floor, np.int8(LIMIT_CODES["d_intrinsic"]), code)
        over |= hi < d_intrinsic
    return d, code, ~over


def _stiffness_factors(limits: Limits, zeta: float) -> tuple[FloatArray, FloatArray]:
    """``(2 zeta sqrt(l_k), 2 zeta sqrt(u_k))``: stiffness limits as damping limits per sqrt(m)."""
    two_zeta = 2.0 * zeta
    return (
        two_zeta * np.sqrt(np.asarray(limits.l_k)),
        two_zeta * np.sqrt(np.asarray(limits.u_k)),
    )


class Planner:
    """The planner one control step at a time, for a 400 Hz loop.

    ``step(m, b)`` returns the six commanded damping and stiffness gains; the rate limit's
    state (the previous total damping) is kept between calls. Fed the same samples, it
    gives what :func:`plan_schedule` gives offline (to rounding, ~1e-13 relative, on
    rate-limited samples; identically elsewhere). Plain Python floats; the constraint's
    ``kappa(b)`` is recomputed only when an axis' bound changes.

    Args:
        x0_max, xdot0_max: (6,) disturbance box.
        ts: Sampling time, s.
        limits: Actuation limits (default the paper's).
        constraint: ``"exact"`` or ``"linear"``.
        zeta: Damping ratio.
        d_intrinsic: (6,) intrinsic damping, or None.
        mdot: Constant inertia rate(s) for eq. 24 (scalar or six), kg/s; a step may pass
            its own.
        margin: Relative strict margin of the rate limit.

    Example:
        >>> planner = Planner(x0_max=x0, xdot0_max=xd, ts=0.0025)   # doctest: +SKIP
        >>> d, k = planner.step(m, b)                                # doctest: +SKIP
    """

    def __init__(
        self,
        *,
        x0_max: ArrayLike,
        xdot0_max: ArrayLike,
        ts: float,
        limits: Limits | None = None,
        constraint: Constraint = "exact",
        zeta: float = 1.0,
        d_intrinsic: ArrayLike | None = None,
        mdot: ArrayLike = 0.0,
        margin: float = DEFAULT_MARGIN,
    ) -> None:
        if not (math.isfinite(ts) and ts > 0.0):
            raise ConfigError("ts must be > 0", value=ts)
        check_zeta(zeta)
        limits = limits or Limits()
        self.ts = float(ts)
        self.constraint: Constraint = constraint
        self.zeta = float(zeta)
        self.margin = float(margin)
        self._x0 = _six(x0_max, "x0_max")
        self._xd = _six(xdot0_max, "xdot0_max")
        self._l_d = limits.l_d
        self._u_d = limits.u_d
        c_lk, c_uk = _stiffness_factors(limits, zeta)
        self._c_lk = tuple(float(v) for v in c_lk)
        self._c_uk = tuple(float(v) for v in c_uk)
        self._d_int = (
            (0.0,) * len(AXES) if d_intrinsic is None else _six(d_intrinsic, "d_intrinsic")
        )
        self._mdot = _six(mdot, "mdot")
        self._four_z2 = 4.0 * zeta * zeta
        self._b: list[float] = [math.nan] * len(AXES)
        self._kappa: list[float] = [math.nan] * len(AXES)
        self.reset()

    def reset(self) -> None:
        """Forget the previous gains (the next step is not rate-limited)."""
        self._u: list[float] | None = None
        self._a_next: list[float] = [1.0] * len(AXES)
        self._b_next: list[float] = [0.0] * len(AXES)
        self.d_total: tuple[float, ...] = ()

    def _update_kappa(self, axis: int, b: float) -> float:
        if not (b > 0.0 and math.isfinite(b)):
            raise ConfigError("b must be > 0", value=b)
        kappa = float(
            damping_kappa(
                b, self._x0[axis], self._xd[axis], constraint=self.constraint, zeta=self.zeta
            )
        )
        self._b[axis] = b
        self._kappa[axis] = kappa
        return kappa

    def step(
        self, m: Sequence[float], b: Sequence[float], mdot: Sequence[float] | None = None
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Gains for one control step.

        Args:
            m: Six inertias of this step, kg / kg m^2.
            b: Six error bounds, m / rad.
            mdot: Six inertia rates of this step for the rate limit (default the constant
                given to the constructor), kg/s.

        Returns:
            ``(d, k)``: six commanded damping gains and six stiffness gains.
        """
        ts = self.ts
        one_minus_margin = 1.0 - self.margin
        kappas = self._kappa
        bounds = self._b
        u_prev = self._u
        a_prev = self._a_next
        b_prev = self._b_next
        mdots = self._mdot if mdot is None else mdot
        d_out = []
        k_out = []
        totals = []
        u_new = []
        a_new = []
        b_new = []
        sqrt = math.sqrt
        four_z2 = self._four_z2
        for j in range(6):
            mj = float(m[j])
            bj = b[j]
            if not mj > 0.0:
                raise ConfigError("m must be > 0", value=mj)
            kappa = kappas[j] if bj == bounds[j] else self._update_kappa(j, float(bj))
            d = kappa * mj
            sm = sqrt(mj)
            lo = self._l_d[j]
            lo_k = self._c_lk[j] * sm
            if lo_k > lo:
                lo = lo_k
            hi = self._u_d[j]
            hi_k = self._c_uk[j] * sm
            if hi_k < hi:
                hi = hi_k
            if d < lo:
                d = lo
            if d > hi or lo > hi:
                d = hi
            if d < self._d_int[j]:
                d = self._d_int[j]
            if u_prev is not None:
                u_lim = a_prev[j] * u_prev[j] + b_prev[j]
                if u_lim * d < 1.0:
                    d = 1.0 / u_lim
            alpha = 1.0 + mdots[j] * ts / mj
            if not alpha > 0.0:
                raise ConfigError("the inertia falls faster than m/ts; mdot is not plausible")
            a_coef = 1.0 / alpha
            a_new.append(a_coef)
            b_new.append(one_minus_margin * ts / mj * a_coef * a_coef)
            u_new.append(1.0 / d if d > 0.0 else math.inf)
            totals.append(d)
            d_out.append(d - self._d_int[j])
            k_out.append(d * d / mj / four_z2)
        self._u = u_new
        self._a_next = a_new
        self._b_next = b_new
        self.d_total = tuple(totals)
        return tuple(d_out), tuple(k_out)
