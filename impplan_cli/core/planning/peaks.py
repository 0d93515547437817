"""Worst-case peaks of the closed loop and the damping that keeps them within a bound.

Per axis the closed loop is ``m x'' + d x' + k x = 0`` with ``k = d^2 / (4 m zeta^2)``,
started from an initial error in the box ``|x0| <= x0_max``, ``|xdot0| <= xdot0_max``
(the paper's disturbance model). With ``wn = d / (2 m zeta)`` and ``tau = wn t`` the
response is ``x(t) = x0 eta1(tau) + (xdot0 / wn) h(tau)``, where ``h`` is the unit impulse
response of ``y'' + 2 zeta y' + y = 0`` and ``eta1 = h' + 2 zeta h`` (paper eq. 14-15).
Because the response is linear in the initial errors, the worst case over the box is

    peak(d) = max_tau  x0_max |eta1(tau)| + q |h(tau)|,        q = xdot0_max / wn,

which is non-increasing in ``d``. For ``zeta = 1`` it is the paper's eq. 12.

The damping that makes the worst case equal to ``b`` is proportional to ``m``:
``d* = kappa(b) m``. This module computes ``kappa`` for the paper's linear bound
(eq. 13/20), for the exact peak with ``zeta = 1`` (closed form through the Lambert W
function) and for the exact peak with any ``zeta`` (bisection on the exact peak).
Units: SI; ``m`` in kg (kg m^2), ``d`` in N s/m (N m s/rad), ``b`` and ``x0_max`` in m
(rad), ``xdot0_max`` in m/s (rad/s).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
Constraint = Literal["linear", "exact"]

CONSTRAINTS: tuple[Constraint, ...] = ("exact", "linear")
_BISECTION_STEPS = 80
_SERIES_RATIO = 1e-6
"""Below this x0_max / b the Lambert W is replaced by its series (error < 1e-18)."""


# -- responses -------------------------------------------------------------------------------


def _responses(tau: FloatArray, zeta: float) -> tuple[FloatArray, FloatArray]:
    """``(eta1, h)`` of ``y'' + 2 zeta y' + y = 0`` at dimensionless times ``tau >= 0``."""
    if zeta < 1.0:
        wd = math.sqrt(1.0 - zeta * zeta)
        env = np.exp(-zeta * tau)
        c, s = np.cos(wd * tau), np.sin(wd * tau)
        return env * (c + zeta * s / wd), env * s / wd
    if zeta == 1.0:
        env = np.exp(-tau)
        return (1.0 + tau) * env, tau * env
    w = math.sqrt(zeta * zeta - 1.0)
    slow, fast = np.exp(-(zeta - w) * tau), np.exp(-(zeta + w) * tau)
    cosh_env, sinh_env = 0.5 * (slow + fast), 0.5 * (slow - fast)
    return cosh_env + zeta * sinh_env / w, sinh_env / w


def _first_stationary(x0: FloatArray, r: FloatArray, zeta: float) -> FloatArray:
    """First ``tau >= 0`` where ``x0 eta1 + r h`` is stationary, NaN when there is none.

    The derivative is ``-x0 h + r h'``; its zeros solve ``r h' = x0 h``.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        if zeta < 1.0:
            wd = math.sqrt(1.0 - zeta * zeta)
            theta = np.mod(np.arctan2(r * wd, x0 + r * zeta), math.pi)
            return np.asarray(theta / wd, dtype=np.float64)
        if zeta == 1.0:
            tau = r / (x0 + r)
        else:
            w = math.sqrt(zeta * zeta - 1.0)
            y = r * w / (x0 + r * zeta)
            tau = np.where((y >= 0.0) & (y < 1.0), np.arctanh(np.clip(y, 0.0, 0.999999999)), -1.0)
            tau = np.where(tau >= 0.0, tau / w, np.nan)
        return np.asarray(np.where(np.isfinite(tau) & (tau >= 0.0), tau, np.nan), np.float64)


def box_peak(x0: ArrayLike, q: ArrayLike, zeta: float = 1.0) -> FloatArray:
    """``max_tau x0 |eta1(tau)| + q |h(tau)|``: the worst case over the box, exactly.

    The maximum of this piecewise-smooth function lies at ``tau = 0`` (value ``x0``) or at
    a stationary point of ``x0 eta1 + q h`` or of ``x0 eta1 - q h`` (a zero of either term
    is a convex kink, never a maximum). Between stationary points the amplitude of the
    damped response decays, so the first stationary point of each sign combination is
    the only candidate besides ``tau = 0``.

    Args:
        x0: Worst-case initial position error(s), >= 0.
        q: ``xdot0_max / wn``, >= 0, same unit as ``x0``.
        zeta: Damping ratio, > 0.

    Returns:
        The worst-case peak, unit of ``x0``.
    """
    x0a, qa = np.broadcast_arrays(np.asarray(x0, np.float64), np.asarray(q, np.float64))
    best = np.array(x0a, dtype=np.float64, copy=True)
    for r in (qa, -qa):
        tau = _first_stationary(x0a, r, zeta)
        ok = np.isfinite(tau)
        if not ok.any():
            continue
        eta1, h = _responses(np.where(ok, tau, 0.0), zeta)
        value = np.abs(x0a * eta1) + np.abs(qa * h)
        best = np.where(ok, np.maximum(best, value), best)
    return best


def impulse_peak(zeta: float = 1.0) -> float:
    """``max_tau |h(tau)|``, the peak of the unit impulse response (``1/e`` for ``zeta = 1``).

    ``h`` peaks where ``h' = 0``; there ``h = exp(-zeta tau)`` for every ``zeta``.
    """
    check_zeta(zeta)
    if zeta < 1.0:
        wd = math.sqrt(1.0 - zeta * zeta)
        tau = math.atan2(wd, zeta) / wd
    elif zeta == 1.0:
        tau = 1.0
    else:
        w = math.sqrt(zeta * zeta - 1.0)
        tau = math.atanh(w / zeta) / w
    return math.exp(-zeta * tau)


def check_zeta(zeta: float) -> None:
    """Raise ValueError unless ``zeta`` is a finite positive damping ratio."""
    if not (math.isfinite(zeta) and zeta > 0.0):
        raise ValueError(f"zeta must be positive and finite, got {zeta}")


# -- peaks for given gains --------------------------------------------------------------------


def critical_peak(
    d: ArrayLike, m: ArrayLike, x0_max: ArrayLike, xdot0_max: ArrayLike
) -> FloatArray:
    """The paper's eq. 12: exact worst-case peak of the critically damped response.

    ``peak = (2 m xdot0 + d x0) / d * exp(-2 m xdot0 / (2 m xdot0 + d x0))``;
    infinite for ``d <= 0``.
    """
    d_a, m_a, x0, xd = (np.asarray(v, np.float64) for v in (d, m, x0_max, xdot0_max))
    a = m_a * (2.0 * xd)
    s = d_a * x0 + a
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.divide(a, s, out=np.zeros_like(s), where=s > 0.0)
        np.negative(ratio, out=ratio)
        np.exp(ratio, out=ratio)
        s /= d_a
        s *= ratio
    if d_a.size and not d_a.min() > 0.0:
        s = np.where(d_a > 0.0, s, np.inf)
    return np.asarray(s, np.float64)


def worst_case_peak(
    d: ArrayLike,
    m: ArrayLike,
    x0_max: ArrayLike,
    xdot0_max: ArrayLike,
    *,
    zeta: float = 1.0,
) -> FloatArray:
    """Exact worst-case peak ``max_t max_box |x(t)|`` for damping ``d`` and ``k = d²/(4 m zeta²)``.

    Args:
        d: Total (closed-loop) damping, N s/m or N m s/rad.
        m: Inertia, kg or kg m^2.
        x0_max, xdot0_max: The disturbance box, m (rad) and m/s (rad/s).
        zeta: Damping ratio.

    Returns:
        The peak, m or rad; infinite where ``d <= 0``.
    """
    check_zeta(zeta)
    if zeta == 1.0:
        return critical_peak(d, m, x0_max, xdot0_max)
    d_a, m_a, x0, xd = (np.asarray(v, np.float64) for v in (d, m, x0_max, xdot0_max))
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(d_a > 0.0, xd * 2.0 * m_a * zeta / d_a, 0.0)
    peak = box_peak(np.broadcast_to(x0, q.shape), q, zeta)
    return np.asarray(np.where(d_a > 0.0, peak, np.inf), np.float64)


def linear_peak_bound(
    d: ArrayLike, m: ArrayLike, x0_max: ArrayLike, xdot0_max: ArrayLike, *, zeta: float = 1.0
) -> FloatArray:
    """The paper's eq. 13 (sum of the separate maxima): ``x0 + xdot0 M2 / wn``, >= the peak."""
    d_a, m_a, x0, xd = (np.asarray(v, np.float64) for v in (d, m, x0_max, xdot0_max))
    with np.errstate(divide="ignore"):
        return np.asarray(x0 + xd * 2.0 * m_a * zeta * impulse_peak(zeta) / d_a, np.float64)


# -- the damping for a bound: d* = kappa(b) m ---------------------------------------------------


def lambertw0(z: ArrayLike) -> FloatArray:
    """Principal branch ``W0`` of the Lambert W function on ``[-1/e, inf)``, real part."""
    from scipy.special import lambertw

    return np.asarray(np.real(lambertw(np.asarray(z, np.float64), 0)), np.float64)


def linear_kappa(
    b: ArrayLike, x0_max: ArrayLike, xdot0_max: ArrayLike, *, zeta: float = 1.0
) -> FloatArray:
    """``kappa`` of the paper's linear bound (eq. 20 before clipping): ``d* = kappa m``.

    ``kappa = 2 zeta xdot0 M2 / (b - x0)`` with ``M2 = max|h|`` (``1/e`` for ``zeta = 1``,
    giving ``d* = 2 m xdot0 / ((b - x0) e)``). Infinite where ``b <= x0``. Unit 1/s.
    """
    check_zeta(zeta)
    b_a, x0, xd = (np.asarray(v, np.float64) for v in (b, x0_max, xdot0_max))
    gap = b_a - x0
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = 2.0 * zeta * impulse_peak(zeta) * xd / gap
    return np.asarray(np.where(gap > 0.0, np.where(xd > 0.0, kappa, 0.0), np.inf), np.float64)


def exact_kappa(
    b: ArrayLike, x0_max: ArrayLike, xdot0_max: ArrayLike, *, zeta: float = 1.0
) -> FloatArray:
    """``kappa`` of the exact worst-case peak: the least ``d`` with ``peak(d) <= b`` is ``kappa m``.

    For ``zeta = 1`` the closed form: with ``w = -W0(-x0 / (e b))``,
    ``kappa = 2 xdot0 w / ((1 - w) x0)`` (limit ``2 xdot0 / (e b)`` for ``x0 -> 0``).
    For other ``zeta`` the exact peak (:func:`box_peak`) is solved for ``b`` by bisection.
    Infinite where ``b <= x0``; zero where ``xdot0 = 0`` (and ``b > x0``). Unit 1/s.
    """
    check_zeta(zeta)
    b_a, x0, xd = np.broadcast_arrays(*(np.asarray(v, np.float64) for v in (b, x0_max, xdot0_max)))
    if zeta != 1.0:
        q = solve_box_peak(x0, b_a, zeta)
        with np.errstate(divide="ignore", invalid="ignore"):
            kappa = 2.0 * zeta * xd / q
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(b_a > 0.0, x0 / b_a, np.inf)
            w = lambertw0(-np.clip(ratio, 0.0, 1.0) / math.e) * -1.0
            # For tiny x0/b (down to subnormals) -W0(-y) = y + y^2 + 1.5 y^3 + ...
            y = ratio / math.e
            small = ratio < _SERIES_RATIO
            w = np.where(small, y * (1.0 + y * (1.0 + 1.5 * y)), w)
            w_over_ratio = np.where(small, (1.0 + y * (1.0 + 1.5 * y)) / math.e, w / ratio)
            kappa = 2.0 * xd * w_over_ratio / ((1.0 - w) * b_a)
    feasible = b_a > x0
    return np.asarray(np.where(feasible, np.where(xd > 0.0, kappa, 0.0), np.inf), np.float64)


def solve_box_peak(x0: ArrayLike, b: ArrayLike, zeta: float) -> FloatArray:
    """The ``q >= 0`` with ``box_peak(x0, q, zeta) = b``, by bisection (vectorised).

    ``box_peak`` is increasing in ``q`` and lies between ``q M2`` and ``x0 + q M2``, which
    brackets the root in ``[(b - x0) / M2, b / M2]``. NaN where ``b <= x0``.
    """
    x0a, ba = np.broadcast_arrays(np.asarray(x0, np.float64), np.asarray(b, np.float64))
    m2 = impulse_peak(zeta)
    lo = np.maximum(ba - x0a, 0.0) / m2
    hi = np.maximum(ba, 0.0) / m2
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        above = box_peak(x0a, mid, zeta) > ba
        hi = np.where(above, mid, hi)
        lo = np.where(above, lo, mid)
    return np.asarray(np.where(ba > x0a, lo, np.nan), np.float64)


def damping_kappa(
    b: ArrayLike,
    x0_max: ArrayLike,
    xdot0_max: ArrayLike,
    *,
    constraint: Constraint = "exact",
    zeta: float = 1.0,
) -> FloatArray:
    """``kappa`` of ``constraint`` (``"exact"`` or ``"linear"``); the target is ``kappa m``."""
    if constraint == "linear":
        return linear_kappa(b, x0_max, xdot0_max, zeta=zeta)
    if constraint == "exact":
        return exact_kappa(b, x0_max, xdot0_max, zeta=zeta)
    raise ValueError(f"unknown constraint {constraint!r}; use one of {CONSTRAINTS}")


# -- scalar forms for the online planner (plain Python, no numpy per call) ---------------------


def lambertw0_scalar(z: float) -> float:
    """``W0(z)`` for ``-1/e <= z <= 0`` in plain Python (Halley's iteration).

    Agrees with :func:`scipy.special.lambertw` to a few ulp away from the branch point.
    """
    if z >= 0.0:
        if z == 0.0:
            return 0.0
        raise ValueError("lambertw0_scalar is for -1/e <= z <= 0")
    branch = 2.0 * (math.e * z + 1.0)
    if branch <= 0.0:
        return -1.0
    # Halley's iteration converges cubically: away from the branch point a step below
    # 1e-6 |w| leaves an error far below one ulp; near it the convergence is slower.
    if z < -0.3:
        p = math.sqrt(branch)
        w = -1.0 + p * (1.0 + p * (-1.0 / 3.0 + p * 11.0 / 72.0))
        tol = 1e-16
    else:
        w = z * (1.0 - z * (1.0 - 1.5 * z))
        tol = 1e-6
    for _ in range(30):
        ew = math.exp(w)
        f = w * ew - z
        wp1 = w + 1.0
        if wp1 == 0.0:
            break
        step = f / (ew * wp1 - (w + 2.0) * f / (2.0 * wp1))
        w -= step
        if abs(step) <= tol * abs(w):
            break
    return w


def exact_kappa_scalar(b: float, x0_max: float, xdot0_max: float) -> float:
    """:func:`exact_kappa` for ``zeta = 1`` and one axis, in plain Python."""
    if not b > x0_max:
        return math.inf
    if xdot0_max <= 0.0:
        return 0.0
    ratio = x0_max / b
    if ratio < _SERIES_RATIO:
        y = ratio / math.e
        series = 1.0 + y * (1.0 + 1.5 * y)
        w, w_over_ratio = y * series, series / math.e
    else:
        w = -lambertw0_scalar(-ratio / math.e)
        w_over_ratio = w / ratio
    return 2.0 * xdot0_max * w_over_ratio / ((1.0 - w) * b)


def linear_kappa_scalar(b: float, x0_max: float, xdot0_max: float, m2: float, zeta: float) -> float:
    """:func:`linear_kappa` for one axis, with ``m2 = impulse_peak(zeta)``, in plain Python."""
    gap = b - x0_max
    if not gap > 0.0:
        return math.inf
    if xdot0_max <= 0.0:
        return 0.0
    return 2.0 * zeta * m2 * xdot0_max / gap
