"""The compiled loop of the output-error estimator (:mod:`.output_error`).

:func:`projected_fit_into` evaluates, at one ``(m, d)``, every trial's closed-form free
response ``x(t) = x0 h0(t) + xdot0 h1(t)`` (the formulas of
:mod:`impplan_cli.core.dynamics.free_response`: :func:`~.free_response.basis` and
:func:`~.free_response.basis_derivatives`, sample by sample), the least-squares initial
conditions of each trial, and the normal equations of the projected (variable-projection)
Jacobian: what numpy would build as several (N,) temporaries per evaluation is here one pass
of exponentials and sines per trial into a buffer that stays in cache, and two cheap passes
over it. Arrays are float64 (indices intp); the caller checks shapes.
"""

from __future__ import annotations

import math

import numpy as np

from impplan_cli.core.dynamics.kernels import FloatArray, IntArray, compiled, inlined

SERIES = 1e-2
"""Below this ``|s| t²`` the s-derivative of S is taken from its power series (as
:func:`impplan_cli.core.dynamics.free_response.basis_derivatives` does)."""

TINY = np.finfo(np.float64).tiny
"""The determinant of a trial's 2 x 2 system when it is exactly zero (no spread)."""


@inlined
def _ec_es(sigma: float, s: float, t: float) -> tuple[float, float, float]:
    """``e^{-σt}``, ``e^{-σt} C`` and ``e^{-σt} S`` at one time (``_ec_es`` of
    :mod:`~impplan_cli.core.dynamics.free_response`, without overflow)."""
    e = math.exp(-sigma * t)
    w = math.sqrt(abs(s))
    wt = w * t
    if s > 0.0:
        return e, e * math.cos(wt), e * math.sin(wt) / w
    a = math.exp((w - sigma) * t)  # over-damped: neither factor overflows (w < σ when k > 0)
    b = math.exp(-(w + sigma) * t)
    if wt < 1e-4:
        return e, 0.5 * (a + b), e * t * (1.0 + wt * wt / 6.0)
    return e, 0.5 * (a + b), (a - b) / (2.0 * w)


@inlined
def _solve2(g00: float, g01: float, g11: float, b0: float, b1: float) -> tuple[float, float]:
    """The 2 x 2 symmetric system ``[[g00, g01], [g01, g11]] c = b`` by Cramer's rule."""
    det = g00 * g11 - g01 * g01
    if det == 0.0:
        det = TINY
    return (g11 * b0 - g01 * b1) / det, (g00 * b1 - g01 * b0) / det


@compiled
def projected_fit_into(
    t: FloatArray,
    x: FloatArray,
    k: FloatArray,
    d: FloatArray,
    starts: IntArray,
    counts: IntArray,
    m: float,
    fit_mass: bool,
    coef: FloatArray,
    normal: FloatArray,
    sums: FloatArray,
    fitted: FloatArray,
) -> None:
    """Every trial's response at ``(m, d)``, its initial conditions and the normal equations.

    Trial j (samples ``starts[j] ..``, ``counts[j]`` of them, ``t`` s from its start) is a
    free response of ``m x'' + d[j] x' + k[j] x = 0`` (``d`` the total damping, the
    intrinsic one plus the trial's controller damping). Writes:

    - ``coef`` (J, 2): each trial's least-squares ``x0``, ``xdot0`` for its samples ``x``;
    - ``sums`` (J, 3): per trial ``Σ r²``, ``Σ x`` and ``Σ x²``, ``r = x - fitted``;
    - ``normal`` (P, P + 1): ``JᵀJ`` and ``Jᵀr`` of the residual's Jacobian ``J`` with respect
      to ``(m, d)`` (P = 2) or to ``d`` alone (P = 1, ``fit_mass`` False; ``d`` moving all
      trials' damping alike), the initial conditions projected out: a column is
      ``-(u - Pu)`` with ``u = x0 ∂h0 + xdot0 ∂h1`` and ``Pu`` its least-squares fit by the
      trial's ``h0``, ``h1`` (Kaufman's variable projection);
    - ``fitted`` (N,) the responses, when it has N elements (else it is left alone).
    """
    longest = 0
    for g in range(counts.shape[0]):
        longest = max(longest, counts[g])
    buf = np.empty((longest, 6))  # h0, h1, ∂h0/∂m, ∂h1/∂m, ∂h0/∂d, ∂h1/∂d of one trial
    write = fitted.shape[0] == t.shape[0]
    a00 = a01 = a11 = r0 = r1 = 0.0
    for g in range(starts.shape[0]):
        s0 = starts[g]
        n = counts[g]
        kk = k[g]
        sigma = d[g] / (2.0 * m)
        s = kk / m - sigma * sigma
        dsig_dm, dsig_dd = -sigma / m, 1.0 / (2.0 * m)
        ds_dm, ds_dd = (2.0 * sigma * sigma - kk / m) / m, -sigma / m
        g00 = g01 = g11 = b0 = b1 = sx = sxx = 0.0
        for i in range(n):
            ti = t[s0 + i]
            xi = x[s0 + i]
            e, ec, es = _ec_es(sigma, s, ti)
            h0 = ec + sigma * es
            h1 = es
            # e^{-σt} ∂S/∂s = e^{-σt} (t C - S) / (2 s), from its series where that cancels.
            if abs(s) * ti * ti < SERIES:
                t3 = ti * ti * ti
                eq = e * (-t3 / 6.0 + s * t3 * ti * ti / 60.0 - s * s * t3 * ti**4 / 1680.0)
            else:
                eq = (ti * ec - es) / (2.0 * s)
            dh1_dsig = -ti * es
            dh0_dsig = -ti * h0 + es
            dh0_ds = -0.5 * ti * es + sigma * eq
            buf[i, 0] = h0
            buf[i, 1] = h1
            buf[i, 2] = dh0_dsig * dsig_dm + dh0_ds * ds_dm
            buf[i, 3] = dh1_dsig * dsig_dm + eq * ds_dm
            buf[i, 4] = dh0_dsig * dsig_dd + dh0_ds * ds_dd
            buf[i, 5] = dh1_dsig * dsig_dd + eq * ds_dd
            g00 += h0 * h0
            g01 += h0 * h1
            g11 += h1 * h1
            b0 += h0 * xi
            b1 += h1 * xi
            sx += xi
            sxx += xi * xi
        c0, c1 = _solve2(g00, g01, g11, b0, b1)
        coef[g, 0], coef[g, 1] = c0, c1
        # The derivatives of the response, and their fits by h0, h1.
        ssr = pm0 = pm1 = pd0 = pd1 = 0.0
        for i in range(n):
            h0, h1 = buf[i, 0], buf[i, 1]
            fit = c0 * h0 + c1 * h1
            if write:
                fitted[s0 + i] = fit
            r = x[s0 + i] - fit
            ssr += r * r
            um = c0 * buf[i, 2] + c1 * buf[i, 3]
            ud = c0 * buf[i, 4] + c1 * buf[i, 5]
            pm0 += h0 * um
            pm1 += h1 * um
            pd0 += h0 * ud
            pd1 += h1 * ud
        sums[g, 0], sums[g, 1], sums[g, 2] = ssr, sx, sxx
        am, bm = _solve2(g00, g01, g11, pm0, pm1)
        ad, bd = _solve2(g00, g01, g11, pd0, pd1)
        for i in range(n):
            h0, h1 = buf[i, 0], buf[i, 1]
            r = x[s0 + i] - (c0 * h0 + c1 * h1)
            jd = -(c0 * buf[i, 4] + c1 * buf[i, 5] - ad * h0 - bd * h1)
            a11 += jd * jd
            r1 += jd * r
            if fit_mass:
                jm = -(c0 * buf[i, 2] + c1 * buf[i, 3] - am * h0 - bm * h1)
                a00 += jm * jm
                a01 += jm * jd
                r0 += jm * r
    if fit_mass:
        normal[0, 0], normal[0, 1], normal[0, 2] = a00, a01, r0
        normal[1, 0], normal[1, 1], normal[1, 2] = a01, a11, r1
    else:
        normal[0, 0], normal[0, 1] = a11, r1
