"""Stability while the gains change: the rate limit on damping decreases (paper eq. 23-24).

With ``k = d^2 / (4 m zeta^2)`` the stability condition of the time-varying oscillator
(paper eq. 22, after Ignatyev) becomes ``d' > -d^2/m + d m'/m`` (eq. 23): increases are
free, decreases are limited. Discretised with the sampling time ``ts`` (eq. 24):

    d[n+1] > g_n(d[n]) = d[n] - d[n]^2 ts / m[n] + d[n] mdot[n] ts / m[n].

The limiter here enforces the slightly stricter, reciprocal-affine bound

    1 / d[n+1] <= A_n / d[n] + B_n,   alpha_n = 1 + mdot[n] ts / m[n],
    A_n = 1 / alpha_n,   B_n = (1 - margin) ts / (m[n] alpha_n^2),

i.e. ``d[n+1] >= h_n(d[n]) = alpha d / (1 + c d / alpha)`` with ``c = (1 - margin) ts / m``.
Since ``h - g = margin ts d^2 / m + alpha d (c d / alpha)^2 / (1 + c d / alpha) > 0``,
every limited step satisfies eq. 24 strictly (the "small strict margin"). In ``u = 1/d``
the limited recursion ``u[n+1] = min(u*[n+1], A_n u[n] + B_n)`` has increasing affine
maps, and min commutes with them, so it unrolls to a cumulative minimum:

    u[n] = P_n (C_n + min_{s <= n} (u*[s] / P_s - C_s)),
    P_n = prod_{j<n} A_j,   C_n = sum_{j<n} B_j / P_{j+1}.

That is evaluated with numpy per block of samples (a loop over blocks only, for
precision), and blocks in which no target drops faster than allowed are skipped.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

DEFAULT_MARGIN = 1e-3
"""Default relative margin on the ``d^2 ts / m`` term of eq. 24."""

_BLOCK = 2048
_SNAP = 1e-12


def step_coefficients(
    m: FloatArray, mdot: FloatArray, ts: float, *, margin: float = DEFAULT_MARGIN
) -> tuple[FloatArray, FloatArray]:
    """``(A, B)`` of the reciprocal bound ``1/d[n+1] <= A_n / d[n] + B_n`` for each sample.

    Raises:
        ValueError: ``1 + mdot ts / m <= 0`` somewhere (inertia falling faster than ``m/ts``).
    """
    alpha = 1.0 + mdot * ts / m
    if not np.all(alpha > 0.0):
        raise ValueError("the inertia falls faster than m/ts; mdot is not plausible")
    a_coef = 1.0 / alpha
    b_coef = (1.0 - margin) * ts / m * a_coef * a_coef
    return np.asarray(a_coef, np.float64), np.asarray(b_coef, np.float64)


def rate_limit(
    target: FloatArray,
    m: FloatArray,
    mdot: FloatArray,
    ts: float,
    *,
    margin: float = DEFAULT_MARGIN,
    d_prev: FloatArray | None = None,
) -> FloatArray:
    """Damping that follows ``target`` but never decreases faster than eq. 24 allows.

    ``d[n+1] = max(target[n+1], h_n(d[n]))`` with ``h_n`` from :func:`step_coefficients`;
    ``d[0] = target[0]``, or ``max(target[0], h(d_prev))`` to continue a previous schedule
    (with the first sample's coefficients standing in for its predecessor's).

    Args:
        target: (N, K) or (N,) damping wanted at each sample (>= 0), N s/m.
        m: Inertia, kg, broadcastable to ``target``.
        mdot: Inertia rate, kg/s, broadcastable to ``target``.
        ts: Sampling time, s.
        margin: Relative margin on eq. 24's ``d^2 ts / m`` term, in [0, 1).
        d_prev: (K,) damping just before the first sample, or None.

    Returns:
        Limited damping, same shape as ``target``, >= ``target``.

    Raises:
        ValueError: ``1 + mdot ts / m <= 0`` somewhere.
    """
    return rate_limit_mask(target, m, mdot, ts, margin=margin, d_prev=d_prev)[0]


def rate_limit_mask(
    target: FloatArray,
    m: FloatArray,
    mdot: FloatArray,
    ts: float,
    *,
    margin: float = DEFAULT_MARGIN,
    d_prev: FloatArray | None = None,
    out: FloatArray | None = None,
    ranges: tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None = None,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """:func:`rate_limit` and a mask of the samples it raised above ``target``.

    Only the neighbourhoods of samples where the target drops faster than allowed are
    computed: a cheap scalar pre-filter on the reciprocal target's steps finds candidate
    steps, the exact test confirms them, and the cumulative minimum runs from one sample
    before each confirmed drop, block after block, while the limit still binds.

    Args:
        target, m, mdot, ts, margin, d_prev: As for :func:`rate_limit`; shape (N, ...).
        out: Where to write the result (may be ``target`` itself), or None.
        ranges: ``(min m, max m, min mdot, max mdot)`` over axis 0 when already known.
    """
    target = np.asarray(target, np.float64)
    shape = target.shape
    n = shape[0]
    m = np.broadcast_to(np.asarray(m, np.float64), shape)
    mdot = np.broadcast_to(np.asarray(mdot, np.float64), shape)
    if out is None:
        out = np.array(target, dtype=np.float64, copy=True)
    elif out is not target:
        np.copyto(out, target)
    mask = np.zeros(shape, dtype=bool)
    if n == 0:
        return out, mask
    # Per-column bounds of mdot/m, B and A over all samples, from the extremes.
    if ranges is None:
        m_min, m_max = m.min(axis=0), m.max(axis=0)
        r_min, r_max = mdot.min(axis=0), mdot.max(axis=0)
    else:
        m_min, m_max, r_min, r_max = ranges
    ratio_lo = np.minimum(r_min / m_min, r_min / m_max)
    ratio_hi = np.maximum(r_max / m_min, r_max / m_max)
    if not np.all(1.0 + ratio_lo * ts > 0.0):
        step_coefficients(m, mdot, ts, margin=margin)  # raises if some alpha <= 0
    a_min = 1.0 / (1.0 + ratio_hi * ts)
    b_min = (1.0 - margin) * ts / m_max * a_min * a_min
    with np.errstate(divide="ignore"):
        u = 1.0 / target
    # A step n -> n+1 is limited iff u[n+1] > A_n u[n] + B_n, which needs
    # u[n+1] - u[n] > B_n + (A_n - 1) u[n] >= b_min + min(0, a_min - 1) max(u).
    t_min = target.min(axis=0)
    with np.errstate(divide="ignore"):
        u_max = 1.0 / t_min  # 1/x is monotone in floating point: max(1/t) = 1/min(t)
    if not np.all(t_min > 0.0):
        u_max = np.where(np.isfinite(u), u, 0.0).max(axis=0)
    threshold = b_min + np.minimum(0.0, a_min - 1.0) * u_max
    threshold = threshold - 1e-9 * np.abs(threshold)  # rounding: never miss a limited step
    with np.errstate(invalid="ignore"):
        candidate = u[1:] - u[:-1] > threshold
    columns = int(np.prod(shape[1:], dtype=np.intp))
    if columns == 1:
        rows = np.flatnonzero(candidate)
    else:
        rows = np.flatnonzero(candidate.reshape(n - 1, columns).any(axis=1))
    drops = rows
    if len(rows):
        a_c, b_c = step_coefficients(m[rows], mdot[rows], ts, margin=margin)
        with np.errstate(invalid="ignore"):
            real = a_c * u[rows] + b_c < u[rows + 1]
        drops = rows[real.reshape(len(rows), columns).any(axis=1)] + 1
    inbound: FloatArray | None = None
    if d_prev is not None:
        a0, b0 = step_coefficients(m[:1], mdot[:1], ts, margin=margin)
        with np.errstate(divide="ignore"):
            inbound = a0[0] / np.asarray(d_prev, np.float64) + b0[0]
    begin = 0
    while begin < n:
        if inbound is None or not bool(np.any(inbound < u[begin])):
            # Nothing binds here: jump to one sample before the next drop after ``begin``.
            k = int(np.searchsorted(drops, begin + 1))
            if k == len(drops):
                break
            begin = int(drops[k]) - 1
            inbound = None
        end = min(begin + _BLOCK, n)
        rows_b = slice(begin, end)
        a_coef, b_coef = step_coefficients(m[rows_b], mdot[rows_b], ts, margin=margin)
        ut = u[rows_b]
        first = ut[0] if inbound is None else np.minimum(ut[0], inbound)
        u_block = _cummin_affine(ut, first, a_coef, b_coef)
        raised = u_block < ut * (1.0 - _SNAP)
        raised[0] = np.asarray(first < ut[0])
        with np.errstate(divide="ignore"):
            out[rows_b] = np.where(raised, 1.0 / u_block, target[rows_b])
        mask[rows_b] = raised
        inbound = a_coef[-1] * u_block[-1] + b_coef[-1]
        begin = end
    return out, mask


def _cummin_affine(
    u_target: FloatArray, first: FloatArray, a_coef: FloatArray, b_coef: FloatArray
) -> FloatArray:
    """``u[0] = first``, ``u[n+1] = min(u_target[n+1], A_n u[n] + B_n)`` without a sample loop."""
    length = u_target.shape[0]
    p = np.ones_like(u_target)
    if length > 1:
        p[1:] = np.cumprod(a_coef[:-1], axis=0)
    c = np.zeros_like(u_target)
    if length > 1:
        c[1:] = np.cumsum(b_coef[:-1] / p[1:], axis=0)
    start = u_target.copy()
    start[0] = first
    with np.errstate(invalid="ignore"):
        v = np.minimum.accumulate(start / p - c, axis=0)
        u = p * (c + v)
    u = np.where(np.isnan(u), np.inf, u)
    return np.asarray(np.minimum(u, start), np.float64)


def eq24_slack(d: FloatArray, m: FloatArray, mdot: FloatArray, ts: float) -> FloatArray:
    """``d[n+1] - (d[n] - d[n]^2 ts/m[n] + d[n] mdot[n] ts/m[n])`` per step: eq. 24 holds if > 0.

    Args:
        d: (N, ...) total damping of the schedule.
        m, mdot: (N, ...) the schedule's inertia and inertia rate.
        ts: Sampling time, s.

    Returns:
        (N-1, ...) slack, N s/m.
    """
    d = np.asarray(d, np.float64)
    m = np.broadcast_to(np.asarray(m, np.float64), d.shape)
    mdot = np.broadcast_to(np.asarray(mdot, np.float64), d.shape)
    with np.errstate(over="ignore"):  # d^2 of a huge d is inf: the bound is -inf, eq. 24 holds
        bound = d[:-1] - d[:-1] ** 2 * ts / m[:-1] + d[:-1] * mdot[:-1] * ts / m[:-1]
    return np.asarray(d[1:] - bound, np.float64)


def eq24_min_slack(
    d: FloatArray, m: FloatArray, mdot: FloatArray, ts: float, *, block: int = 1 << 14
) -> FloatArray:
    """The smallest :func:`eq24_slack` over all steps, per column (inf for a single sample).

    Computed ``block`` steps at a time, so that the working arrays stay small however long
    the schedule is.
    """
    d = np.asarray(d, np.float64)
    m = np.broadcast_to(np.asarray(m, np.float64), d.shape)
    mdot = np.broadcast_to(np.asarray(mdot, np.float64), d.shape)
    out = np.full(d.shape[1:], np.inf)
    for lo in range(0, max(d.shape[0] - 1, 0), block):
        hi = min(lo + block + 1, d.shape[0])
        part = eq24_slack(d[lo:hi], m[lo:hi], mdot[lo:hi], ts)
        np.minimum(out, part.min(axis=0), out=out)
    return out
