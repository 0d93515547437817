"""Compiled per-sample loops (numba): the exact sampled mass-spring-damper, and the other
loops over samples that numpy would run as many passes with temporaries (Savitzky–Golay
input, row interpolation, cubic cumulative integration, a run's bound and force figures).

The closed forms are those of :mod:`impplan_cli.core.dynamics.sampled`: with ``p = c ts / (2 m)``,
``r = k ts^2 / m`` and ``q = p^2 - r``, the eigenvalues of ``A ts`` are ``-p ± sqrt(q)`` and

    Phi   = [[F + p E, ts E], [-(r / ts) E, F - p E]],
    Gamma = [ts^2 G / m, ts E / m],

with ``F = exp(-p) cosh(sqrt(q))``, ``E = exp(-p) sinh(sqrt(q)) / sqrt(q)`` and ``G`` the second
divided difference of ``exp`` at ``0`` and the two eigenvalues. Each is evaluated by a formula
free of cancellation in its region: ``F`` and ``E`` by the series of ``cosh(sqrt(q))`` and
``sinh(sqrt(q))/sqrt(q)`` in ``q`` where |q| <= 1, else their trigonometric or exponential
forms; ``G`` by ``(1 - Phi11) / r`` where ``r >= 0.1``, else by the series in the eigenvalues'
symmetric polynomials (or, for two real eigenvalues far apart, their divided difference of
``(exp(z) - 1) / z``). So any damping ratio, ``k = 0`` included, is exact to rounding.

The loops run sample by sample with the state in registers, which is what a time-varying
recursion needs; numba compiles them once and caches the machine code beside this module.
Arrays are float64 (indices intp); the callers (:mod:`impplan_cli.core.dynamics.sampled`,
:mod:`impplan_cli.core.replay.model`, :mod:`impplan_cli.core.dynamics.free_response`,
:mod:`impplan_cli.signals.align`) check shapes and ranges.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numpy.typing import NDArray

from impplan_cli.jitcache import use_source_stamps

use_source_stamps()  # before the first compiled loop is defined

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
_F = TypeVar("_F", bound=Callable[..., Any])

_TINY = 1e-17
"""Truncation error of the power series, relative to their leading term 1."""

_INV_FACT = np.array([1.0 / math.factorial(j) for j in range(40)])
"""``1 / j!``: the series below multiply rather than divide."""


def _series_terms(rho: float) -> int:
    """Terms ``j = 0 .. N-1`` after which ``rho^j / j!`` is below the truncation error."""
    n = 0
    while rho**n / math.factorial(n) >= _TINY:
        n += 1
    return n


_G_TERMS = np.array([_series_terms(rho) for rho in (0.02, 0.25, 1.0)])
"""Terms of the series of G for |eigenvalues ts| up to 0.02, 0.25 and 1."""


def compiled(fn: _F) -> _F:
    """Compile ``fn`` in nopython mode, with the machine code cached on disk."""
    return cast(_F, numba.njit(cache=True, nogil=True)(fn))


def reassociated(fn: _F) -> _F:
    """:func:`compiled`, with sums free to be reassociated (and products fused), so that they
    run on vector registers: for loops whose results may differ in the last bits (about
    1e-15 relative) with the order of the additions."""
    flags = {"reassoc", "contract"}
    return cast(_F, numba.njit(cache=True, nogil=True, fastmath=flags)(fn))


def inlined(fn: _F) -> _F:
    """:func:`compiled`, and inlined into the compiled loops that call it."""
    return cast(_F, numba.njit(cache=True, nogil=True, inline="always")(fn))


@compiled
def _cosh_sinhc(q: float) -> tuple[float, float]:
    """``cosh(sqrt(q))`` and ``sinh(sqrt(q)) / sqrt(q)`` for |q| <= 1, any sign (entire in q).

    Horner sums of ``q^n / (2n)!`` and ``q^n / (2n+1)!`` with as many terms as |q| needs for
    a truncation error below 1e-17 (few at log rates, where |q| is tiny).
    """
    aq = abs(q)
    terms = 4 if aq <= 1e-4 else 6 if aq <= 1e-2 else 11
    cosh_ = _INV_FACT[2 * terms]
    sinhc = _INV_FACT[2 * terms + 1]
    for n in range(terms - 1, -1, -1):
        cosh_ = _INV_FACT[2 * n] + q * cosh_
        sinhc = _INV_FACT[2 * n + 1] + q * sinhc
    return cosh_, sinhc


@compiled
def _phi1(z: float) -> float:
    """``(exp(z) - 1) / z``, equal to 1 at ``z = 0``."""
    if z == 0.0:
        return 1.0
    return math.expm1(z) / z


@compiled
def step(m: float, c: float, k: float, h: float) -> tuple[float, float, float, float, float, float]:
    """``(Phi11, Phi12, Phi21, Phi22, Gamma1, Gamma2)`` of one step of length ``h`` s.

    ``m`` kg (kg m^2) > 0, ``c`` N s/m (N m s/rad) >= 0, ``k`` N/m (N m/rad) >= 0.
    """
    inv_m = 1.0 / m
    p = 0.5 * c * inv_m * h
    w2 = k * inv_m * h  # r / h
    r = w2 * h
    q = p * p - r
    if abs(q) <= 1.0:
        cosh_, sinhc = _cosh_sinhc(q)
        decay = math.exp(-p)
        f = decay * cosh_
        e = decay * sinhc
    elif q < -1.0:
        w = math.sqrt(-q)
        decay = math.exp(-p)
        f = decay * math.cos(w)
        e = decay * math.sin(w) / w
    else:
        mu = math.sqrt(q)
        e_small = math.exp(-r / (p + mu))  # exp(-p + mu) without cancellation
        e_large = math.exp(-p - mu)
        f = 0.5 * (e_small + e_large)
        e = (e_small - e_large) / (2.0 * mu)
    if r >= 0.1:
        # 1 - Phi11 is at least of the order of r here: at most one digit lost.
        g = (1.0 - (f + p * e)) / r
    else:
        rho = abs(p) + math.sqrt(abs(q))  # bounds both |eigenvalue ts|
        if rho <= 1.0:
            # G = sum h_j / (j + 2)! over the complete homogeneous symmetric polynomials
            # h_j of the eigenvalues: h_j = s h_{j-1} - r h_{j-2}, s = -2p; the term j is at
            # most (j + 1) rho^j / (j + 2)! <= rho^j / j!.
            s = -2.0 * p
            hj_prev = 0.0
            hj = 1.0
            g = 0.0
            terms = _G_TERMS[0] if rho <= 0.02 else _G_TERMS[1] if rho <= 0.25 else _G_TERMS[2]
            for j in range(terms):
                g += hj * _INV_FACT[j + 2]
                hj, hj_prev = s * hj - r * hj_prev, hj
        else:
            # r < 0.1 with rho > 1: two real eigenvalues at least 0.9 apart.
            mu = math.sqrt(q)
            z_small = -r / (p + mu)
            z_large = -p - mu
            g = (_phi1(z_small) - _phi1(z_large)) / (z_small - z_large)
    return f + p * e, h * e, -w2 * e, f - p * e, h * h * g * inv_m, h * e * inv_m


@compiled
def discretize_into(
    m: FloatArray,
    c: FloatArray,
    k: FloatArray,
    h: FloatArray,
    phi: FloatArray,
    gamma: FloatArray,
) -> None:
    """Fill ``phi`` (n, 2, 2) and ``gamma`` (n, 2) from 1-D parameters of length n."""
    for i in range(m.shape[0]):
        p11, p12, p21, p22, g1, g2 = step(m[i], c[i], k[i], h[i])
        phi[i, 0, 0] = p11
        phi[i, 0, 1] = p12
        phi[i, 1, 0] = p21
        phi[i, 1, 1] = p22
        gamma[i, 0] = g1
        gamma[i, 1] = g2


@compiled
def affine_into(a: FloatArray, b: FloatArray, out: FloatArray) -> None:
    """``out[n+1] = a[n] @ out[n] + b[n]`` for a (N, T, 2, 2), b (N, T, 2); ``out[0]`` is set."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            x = out[i, j, 0]
            v = out[i, j, 1]
            out[i + 1, j, 0] = a[i, j, 0, 0] * x + a[i, j, 0, 1] * v + b[i, j, 0]
            out[i + 1, j, 1] = a[i, j, 1, 0] * x + a[i, j, 1, 1] * v + b[i, j, 1]


@compiled
def simulate_into(
    m: FloatArray,
    c: FloatArray,
    c_add: FloatArray,
    k: FloatArray,
    u: FloatArray,
    h: FloatArray,
    out: FloatArray,
) -> None:
    """Advance ``m x'' + (c + c_add) x' + k x = u`` over N steps of T axes (inputs (N, T),
    ``c_add`` (T,)).

    ``out`` is (N + 1, T, 2) with ``out[0]`` the initial ``(x, xdot)``; a step whose
    parameters equal the previous step's reuses its coefficients.
    """
    n_ax = m.shape[1]
    last = np.full((n_ax, 4), np.nan)
    coef = np.zeros((n_ax, 6))
    for i in range(m.shape[0]):
        for j in range(n_ax):
            out[i + 1, j, 0], out[i + 1, j, 1] = _advance(
                m, c, c_add, k, u, h, i, j, out[i, j, 0], out[i, j, 1], last, coef
            )


@inlined
def _advance(
    m: FloatArray,
    c: FloatArray,
    c_add: FloatArray,
    k: FloatArray,
    u: FloatArray,
    h: FloatArray,
    i: int,
    j: int,
    x: float,
    v: float,
    last: FloatArray,
    coef: FloatArray,
) -> tuple[float, float]:
    """The state after step i of axis j from ``(x, v)``; the step's coefficients are those of
    the previous step when its parameters are equal (``last``, ``coef`` (T, 4), (T, 6))."""
    mi, ci, ki, hi = m[i, j], c[i, j] + c_add[j], k[i, j], h[i, j]
    if mi != last[j, 0] or ci != last[j, 1] or ki != last[j, 2] or hi != last[j, 3]:
        p11, p12, p21, p22, g1, g2 = step(mi, ci, ki, hi)
        coef[j, 0], coef[j, 1], coef[j, 2] = p11, p12, p21
        coef[j, 3], coef[j, 4], coef[j, 5] = p22, g1, g2
        last[j, 0], last[j, 1], last[j, 2], last[j, 3] = mi, ci, ki, hi
    f = u[i, j]
    return (
        coef[j, 0] * x + coef[j, 1] * v + coef[j, 4] * f,
        coef[j, 2] * x + coef[j, 3] * v + coef[j, 5] * f,
    )


@compiled
def invert_into(
    x: FloatArray,
    v: FloatArray,
    m: FloatArray,
    c: FloatArray,
    k: FloatArray,
    h: FloatArray,
    out: FloatArray,
) -> None:
    """Least-squares input of each step between logged states (x, v) (N, T) into out (N-1, T).

    The position row is weighted by ``2 / h`` so that both rows count alike.
    """
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            hi = h[i, j]
            p11, p12, p21, p22, g1, g2 = step(m[i, j], c[i, j], k[i, j], hi)
            r0 = x[i + 1, j] - (p11 * x[i, j] + p12 * v[i, j])
            r1 = v[i + 1, j] - (p21 * x[i, j] + p22 * v[i, j])
            w = 2.0 / hi
            g0 = g1 * w
            out[i, j] = (g0 * r0 * w + g2 * r1) / (g0 * g0 + g2 * g2)


@compiled
def contact_into(
    u: FloatArray,
    m: FloatArray,
    c: FloatArray,
    k: FloatArray,
    h: FloatArray,
    position: float,
    stiffness: float,
    out: FloatArray,
) -> None:
    """One axis (inputs (N,)) with a one-sided spring beyond ``position``; out (N + 1, 2)."""
    side = 1.0 if position >= 0.0 else -1.0
    for i in range(u.shape[0]):
        x = out[i, 0]
        v = out[i, 1]
        if side * (x - position) > 0.0:
            p11, p12, p21, p22, g1, g2 = step(m[i], c[i], k[i] + stiffness, h[i])
            f = u[i] + stiffness * position
        else:
            p11, p12, p21, p22, g1, g2 = step(m[i], c[i], k[i], h[i])
            f = u[i]
        out[i + 1, 0] = p11 * x + p12 * v + g1 * f
        out[i + 1, 1] = p21 * x + p22 * v + g2 * f


@compiled
def savgol_input_into(
    x: FloatArray,
    m: FloatArray,
    c: FloatArray,
    k: FloatArray,
    coef1: FloatArray,
    coef2: FloatArray,
    held: bool,
    out: FloatArray,
) -> None:
    """``u = m x'' + c x' + k x`` with the derivatives from Savitzky–Golay weights.

    ``coef1``/``coef2`` (W, W) hold, per position p in a window of W samples, the weights
    that give the first/second derivative at p from the window's samples (in order). Inside
    the log the window is centred; within W//2 samples of an end it is the first or last
    W samples, the polynomial fit evaluated off-centre (scipy's ``mode="interp"``).
    With ``held`` the output (N - 1, T) is the mean of each step's two ends, else (N, T).
    """
    n, n_ax = x.shape
    w = coef1.shape[0]
    half = w // 2
    prev = np.zeros(n_ax)
    for i in range(n):
        if i < half:
            w0, p = 0, i
        elif i >= n - half:
            w0, p = n - w, i - (n - w)
        else:
            w0, p = i - half, half
        for j in range(n_ax):
            d1 = 0.0
            d2 = 0.0
            for q in range(w):
                xv = x[w0 + q, j]
                d1 += coef1[p, q] * xv
                d2 += coef2[p, q] * xv
            u = m[i, j] * d2 + c[i, j] * d1 + k[i, j] * x[i, j]
            if not held:
                out[i, j] = u
            elif i > 0:
                out[i - 1, j] = 0.5 * (prev[j] + u)
            prev[j] = u


@compiled
def interp_rows_into(
    t_src: FloatArray, values: FloatArray, t_dst: FloatArray, idx: IntArray, out: FloatArray
) -> None:
    """Linear interpolation of the rows of ``values`` (M, K) at ``t_dst`` (N,) into out (N, K).

    ``idx[i]`` is the interval ``[t_src[j], t_src[j+1]]`` holding ``t_dst[i]``. The formula
    is numpy's ``interp`` (``slope (t - t_j) + v_j``); samples hit exactly are copied.
    """
    for i in range(t_dst.shape[0]):
        j = idx[i]
        t = t_dst[i]
        if t == t_src[j]:
            out[i, :] = values[j, :]
        elif t == t_src[j + 1]:
            out[i, :] = values[j + 1, :]
        else:
            h = t_src[j + 1] - t_src[j]
            dt = t - t_src[j]
            for c in range(values.shape[1]):
                out[i, c] = (values[j + 1, c] - values[j, c]) / h * dt + values[j, c]


@inlined
def interval_weights(
    t: FloatArray, i: int, s: int, e: int
) -> tuple[int, float, float, float, float]:
    """The integral over ``[t[i-1], t[i]]`` of the cubic through four samples of a segment.

    The segment is ``s .. e - 1`` (at least 4 samples, ``s < i < e``). The four samples are
    ``first .. first + 3``: the interval's two, one before and one after, shifted inwards at
    the segment's ends. Returns ``first`` and the Lagrange basis integrals ``w0 .. w3``, so
    the integral is ``w . f[first : first + 4]``.
    """
    first = min(max(i - 2, s), e - 4)
    origin = t[i - 1]
    b = t[i] - origin
    if first == i - 2:
        # Inside the segment: samples at a < 0 = origin < b < c; the weights in closed
        # form, and the origin's from their sum, which is b (constants integrate exactly).
        a = t[i - 2] - origin
        c = t[i + 1] - origin
        b3 = b * b * b
        wa = b3 * (2.0 * c - b) / (12.0 * a * (a - b) * (a - c))
        wb = b * (3.0 * b * b - 4.0 * (a + c) * b + 6.0 * a * c) / (12.0 * (b - a) * (b - c))
        wc = b3 * (2.0 * a - b) / (12.0 * c * (c - a) * (c - b))
        return first, wa, b - wa - wb - wc, wb, wc
    q1 = b
    q2 = b * b / 2.0
    q3 = b * b * b / 3.0
    q4 = b * b * b * b / 4.0  # integrals over [0, b] of s^0 .. s^3
    r0 = t[first] - origin
    r1 = t[first + 1] - origin
    r2 = t[first + 2] - origin
    r3 = t[first + 3] - origin
    return (
        first,
        _basis_integral(r0, r1, r2, r3, q1, q2, q3, q4),
        _basis_integral(r1, r0, r2, r3, q1, q2, q3, q4),
        _basis_integral(r2, r0, r1, r3, q1, q2, q3, q4),
        _basis_integral(r3, r0, r1, r2, q1, q2, q3, q4),
    )


@inlined
def _basis_integral(
    tj: float, r1: float, r2: float, r3: float, q1: float, q2: float, q3: float, q4: float
) -> float:
    """Integral of the Lagrange basis polynomial of node ``tj`` (other nodes ``r1 .. r3``),
    from the integrals ``q1 .. q4`` of ``s^0 .. s^3``."""
    denom = (tj - r1) * (tj - r2) * (tj - r3)
    e1 = r1 + r2 + r3
    e2 = r1 * r2 + r1 * r3 + r2 * r3
    e3 = r1 * r2 * r3
    return (q4 - e1 * q3 + e2 * q2 - e3 * q1) / denom


@compiled
def cubic_weights_into(
    t: FloatArray, starts: IntArray, counts: IntArray, lo: IntArray, w: FloatArray
) -> None:
    """Per sample i, :func:`interval_weights` of the interval ``[t[i-1], t[i]]`` in its segment:
    ``lo[i]`` the first of the four samples, ``w[i]`` (4,) their weights. Each segment's first
    row is zero.
    """
    for g in range(starts.shape[0]):
        s, n = starts[g], counts[g]
        e = s + n
        lo[s] = s
        w[s, :] = 0.0
        for i in range(s + 1, e):
            first, w0, w1, w2, w3 = interval_weights(t, i, s, e)
            lo[i] = first
            w[i, 0], w[i, 1], w[i, 2], w[i, 3] = w0, w1, w2, w3


@compiled
def cumulative_into(
    f: FloatArray,
    starts: IntArray,
    counts: IntArray,
    lo: IntArray,
    w: FloatArray,
    out: FloatArray,
) -> None:
    """``out`` = running integral of ``f`` (N,) from each segment's start (weights above)."""
    for g in range(starts.shape[0]):
        s, n = starts[g], counts[g]
        acc = 0.0
        out[s] = 0.0
        for i in range(s + 1, s + n):
            k = lo[i]
            acc += w[i, 0] * f[k] + w[i, 1] * f[k + 1] + w[i, 2] * f[k + 2] + w[i, 3] * f[k + 3]
            out[i] = acc


@compiled
def cumulative_adjoint_into(
    v: FloatArray,
    starts: IntArray,
    counts: IntArray,
    lo: IntArray,
    w: FloatArray,
    out: FloatArray,
) -> None:
    """``out`` = the transpose of :func:`cumulative_into`'s operator applied to ``v`` (N,)."""
    out[:] = 0.0
    for g in range(starts.shape[0]):
        s, n = starts[g], counts[g]
        acc = 0.0
        for i in range(s + n - 1, s, -1):
            acc += v[i]
            k = lo[i]
            out[k] += w[i, 0] * acc
            out[k + 1] += w[i, 1] * acc
            out[k + 2] += w[i, 2] * acc
            out[k + 3] += w[i, 3] * acc


@compiled
def run_figures_into(
    x: FloatArray,
    xdot: FloatArray,
    d: FloatArray,
    k: FloatArray,
    b: FloatArray,
    valid: NDArray[np.bool_],
    floats: FloatArray,
    ints: NDArray[np.int64],
) -> None:
    """Per axis over the valid samples of (N, T) arrays, in one pass.

    ``floats`` (5, T): max |x|, min b, min (b - |x|), max |k x + d xdot|, sum (k x + d xdot)^2;
    ``ints`` (3, T): the sample of the min margin, the samples with |x| > b, the samples used.
    """
    _start_figures(floats, ints)
    for i in range(x.shape[0]):
        if not valid[i]:
            continue
        for j in range(x.shape[1]):
            _add_figures(floats, ints, i, j, x[i, j], xdot[i, j], b[i, j], k[i, j], d[i, j])


@inlined
def _start_figures(floats: FloatArray, ints: NDArray[np.int64]) -> None:
    """The empty figures: zero sums and maxima, infinite minima."""
    for j in range(floats.shape[1]):
        for r in range(floats.shape[0]):
            floats[r, j] = np.inf if r in (1, 2) else 0.0
        for r in range(ints.shape[0]):
            ints[r, j] = 0


@inlined
def _add_figures(
    floats: FloatArray,
    ints: NDArray[np.int64],
    i: int,
    j: int,
    xi: float,
    vi: float,
    bi: float,
    ki: float,
    di: float,
) -> None:
    """Sample i of axis j into the figures of :func:`run_figures_into`."""
    ax = abs(xi)
    margin = bi - ax
    if ax > floats[0, j] or ax != ax:  # NaN propagates, as numpy's max
        floats[0, j] = ax
    if bi < floats[1, j]:
        floats[1, j] = bi
    if margin < floats[2, j]:
        floats[2, j] = margin
        ints[0, j] = i
    if margin < 0.0:
        ints[1, j] += 1
    force = ki * xi + di * vi
    floats[3, j] = max(floats[3, j], abs(force))
    floats[4, j] += force * force
    ints[2, j] += 1


@compiled
def simulate_figures_into(
    m: FloatArray,
    c: FloatArray,
    c_add: FloatArray,
    k: FloatArray,
    u: FloatArray,
    h: FloatArray,
    x0: FloatArray,
    d_force: FloatArray,
    k_force: FloatArray,
    b: FloatArray,
    valid: NDArray[np.bool_],
    reference: FloatArray,
    floats: FloatArray,
    ints: NDArray[np.int64],
) -> None:
    """:func:`simulate_into` and :func:`run_figures_into` in one pass, keeping no states.

    The N - 1 steps (``m``, ``c``, ``k``, ``u``, ``h`` as for :func:`simulate_into`) from
    ``x0`` (T, 2) give the states at N samples; each sample enters the figures of
    :func:`run_figures_into` (gains ``d_force``, ``k_force`` and bounds ``b``, (N, T)) as it
    is reached. ``floats`` (7, T): those five, then max |x| over every sample and, over the
    valid samples, sum (reference - x)^2 (zero when ``reference`` has no rows).
    """
    n_ax = m.shape[1]
    n = d_force.shape[0]
    with_ref = reference.shape[0] > 0
    _start_figures(floats, ints)
    state = x0.copy()
    last = np.full((n_ax, 4), np.nan)
    coef = np.zeros((n_ax, 6))
    for i in range(n):
        for j in range(n_ax):
            xi = state[j, 0]
            vi = state[j, 1]
            ax = abs(xi)
            if ax > floats[5, j] or ax != ax:
                floats[5, j] = ax
            if valid[i]:
                _add_figures(floats, ints, i, j, xi, vi, b[i, j], k_force[i, j], d_force[i, j])
                if with_ref:
                    r = reference[i, j] - xi
                    floats[6, j] += r * r
            if i < n - 1:
                state[j, 0], state[j, 1] = _advance(m, c, c_add, k, u, h, i, j, xi, vi, last, coef)
