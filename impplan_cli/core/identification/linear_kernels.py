"""Compiled loops of the integrated-form (linear) estimator (:func:`estimators.fit_linear`).

Each loop makes one pass per segment (a trial, or an integration window within one) with its
running sums in registers, where numpy would make a pass and a temporary per term:

- :func:`integrate_into`: the cumulative integrals ``x1 = ∫x`` and ``x2 = ∫x1`` from each
  trial's start, by the cubic rule of :func:`kernels.interval_weights`, and those weights;
- :func:`projected_gram_into`: the regressors ``-x1`` and ``-k x2`` and the response ``x``
  with their per-segment least-squares affine fits ``a + b (t - t_start)`` removed, and the
  Gram matrix of the three projected columns; :func:`rough_gram_into` the same on whole
  trials from one pass of moments (to size the windows);
- :func:`sandwich_into`: the Gram matrix of ``Mᵀ c`` for the two projected regressors ``c``,
  ``Mᵀ c = c + Lᵀ((β + α d_c) c + α Lᵀ(k c))`` (``L`` the integration operator), which carries white
  position noise into the covariance of the estimate;
- :func:`free_response_into`: each trial's free response ``m x'' + d x' + k x = 0`` from its
  initial conditions, by the exact transition matrix of each sample interval, with the
  per-trial sums of the fit;
- :func:`windows_into`: the integration windows, about a natural period each, within trials.

Arrays are float64 (indices intp); :mod:`impplan_cli.core.identification.estimators` checks shapes.
"""

from __future__ import annotations

import math

import numpy as np

from impplan_cli.core.dynamics.kernels import (
    BoolArray,
    FloatArray,
    IntArray,
    compiled,
    inlined,
    interval_weights,
    reassociated,
    step,
)


@inlined
def _first(i: int, s: int, e: int) -> int:
    """The first of the four samples whose cubic integrates interval i of segment s .. e-1."""
    return min(max(i - 2, s), e - 4)


@inlined
def _regular(t: FloatArray, s: int, e: int, tol: float) -> bool:
    """Whether every interior interval of the trial ``s .. e-1`` has the spacings of its first
    one (``t[s .. s+3]``) to ``tol`` of its length: then all share that interval's weights."""
    origin = t[s + 1]
    ra, rb, rc = t[s] - origin, t[s + 2] - origin, t[s + 3] - origin
    ok = True
    for i in range(s + 3, e - 1):
        origin = t[i - 1]
        a, b, c = t[i - 2] - origin, t[i] - origin, t[i + 1] - origin
        near = tol * b
        ok &= (abs(a - ra) <= near) & (abs(b - rb) <= near) & (abs(c - rc) <= near)
    return ok


@compiled
def integrate_into(
    t: FloatArray,
    x: FloatArray,
    starts: IntArray,
    counts: IntArray,
    w: FloatArray,
    regular: BoolArray,
    x1: FloatArray,
    x2: FloatArray,
) -> None:
    """``x1 = ∫x`` and ``x2 = ∫x1`` (N,) from each trial's start, by the cubic rule.

    Also writes the weights of every sample interval (:func:`kernels.interval_weights`), for
    :func:`sandwich_into`: ``regular[g]`` tells whether trial g's interior intervals (all but
    its first and last) have the spacings of its first interior interval to 1e-12 of their
    length (regular sampling, up to the rounding of the times; trials of 5 samples or more).
    They then share its weights, which are in ``w``'s row of the trial's first sample; the
    rows of its first and last intervals hold their own, and the other rows are not written.
    Otherwise the first sample's row is zero and every interval's row holds its
    weights, where an interval whose spacings agree with the last computed ones to 1e-12
    takes their weights, which then agree to about as much.
    """
    tol = 1e-12
    ra = rb = rc = math.nan  # spacings of the last computed interior interval
    r0 = r1 = r2 = r3 = 0.0
    for g in range(starts.shape[0]):
        s = starts[g]
        e = s + counts[g]
        reg = e - s >= 5 and _regular(t, s, e, tol)
        regular[g] = reg
        if reg:
            _integrate_regular(t, x, s, e, w, x1, x2)
            continue
        acc = 0.0
        x1[s] = 0.0
        w[s, 0] = w[s, 1] = w[s, 2] = w[s, 3] = 0.0
        for i in range(s + 1, e):
            f = _first(i, s, e)
            if f == i - 2:
                origin = t[i - 1]
                a, b, c = t[i - 2] - origin, t[i] - origin, t[i + 1] - origin
                near = tol * b
                if abs(a - ra) <= near and abs(b - rb) <= near and abs(c - rc) <= near:
                    w0, w1, w2, w3 = r0, r1, r2, r3
                else:
                    _, w0, w1, w2, w3 = interval_weights(t, i, s, e)
                    ra, rb, rc, r0, r1, r2, r3 = a, b, c, w0, w1, w2, w3
            else:
                _, w0, w1, w2, w3 = interval_weights(t, i, s, e)
            w[i, 0], w[i, 1], w[i, 2], w[i, 3] = w0, w1, w2, w3
            acc += w0 * x[f] + w1 * x[f + 1] + w2 * x[f + 2] + w3 * x[f + 3]
            x1[i] = acc
        acc = 0.0
        x2[s] = 0.0
        for i in range(s + 1, e):
            f = _first(i, s, e)
            acc += w[i, 0] * x1[f] + w[i, 1] * x1[f + 1]
            acc += w[i, 2] * x1[f + 2] + w[i, 3] * x1[f + 3]
            x2[i] = acc


@inlined
def _integrate_regular(
    t: FloatArray, x: FloatArray, s: int, e: int, w: FloatArray, x1: FloatArray, x2: FloatArray
) -> None:
    """:func:`integrate_into` on the regular trial ``s .. e-1`` (at least 5 samples).

    The interior's weights once (in ``w[s]``), the edges' in their rows, and both integrals
    in one pass: ``x2`` at interval i needs ``x1`` up to sample i+1, so it runs one
    interval behind ``x1`` (two at the start, where the first interval reaches sample 3).
    The two running sums then overlap; each is the sum of the separate passes, in order.
    """
    _, c0, c1, c2, c3 = interval_weights(t, s + 2, s, e)
    w[s, 0], w[s, 1], w[s, 2], w[s, 3] = c0, c1, c2, c3
    for i in (s + 1, e - 1):
        _, w0, w1, w2, w3 = interval_weights(t, i, s, e)
        w[i, 0], w[i, 1], w[i, 2], w[i, 3] = w0, w1, w2, w3
    a0, a1, a2, a3 = w[s + 1, 0], w[s + 1, 1], w[s + 1, 2], w[s + 1, 3]  # the first interval
    x1[s] = 0.0
    acc = a0 * x[s] + a1 * x[s + 1] + a2 * x[s + 2] + a3 * x[s + 3]
    x1[s + 1] = acc
    acc += c0 * x[s] + c1 * x[s + 1] + c2 * x[s + 2] + c3 * x[s + 3]
    x1[s + 2] = acc
    acc += c0 * x[s + 1] + c1 * x[s + 2] + c2 * x[s + 3] + c3 * x[s + 4]
    x1[s + 3] = acc
    x2[s] = 0.0
    bcc = a0 * x1[s] + a1 * x1[s + 1]
    bcc += a2 * x1[s + 2] + a3 * x1[s + 3]
    x2[s + 1] = bcc
    bcc += c0 * x1[s] + c1 * x1[s + 1]
    bcc += c2 * x1[s + 2] + c3 * x1[s + 3]
    x2[s + 2] = bcc
    for i in range(s + 4, e - 1):
        acc += c0 * x[i - 2] + c1 * x[i - 1] + c2 * x[i] + c3 * x[i + 1]
        x1[i] = acc
        bcc += c0 * x1[i - 3] + c1 * x1[i - 2]
        bcc += c2 * x1[i - 1] + c3 * x1[i]
        x2[i - 1] = bcc
    b0, b1, b2, b3 = w[e - 1, 0], w[e - 1, 1], w[e - 1, 2], w[e - 1, 3]  # the last interval
    f = e - 4
    acc += b0 * x[f] + b1 * x[f + 1] + b2 * x[f + 2] + b3 * x[f + 3]
    x1[e - 1] = acc
    bcc += c0 * x1[f] + c1 * x1[f + 1]
    bcc += c2 * x1[f + 2] + c3 * x1[f + 3]
    x2[e - 2] = bcc
    bcc += b0 * x1[f] + b1 * x1[f + 1]
    bcc += b2 * x1[f + 2] + b3 * x1[f + 3]
    x2[e - 1] = bcc


@reassociated
def rough_gram_into(
    t: FloatArray,
    x: FloatArray,
    k: FloatArray,
    x1: FloatArray,
    x2: FloatArray,
    starts: IntArray,
    counts: IntArray,
    rough: FloatArray,
) -> None:
    """``rough`` (3, 3): :func:`projected_gram_into`'s Gram matrix on whole trials (``k`` per
    trial), from moments in one pass (the products less their affine fits' part, in closed form).

    That loses a few digits to cancellation, so it only serves to size the integration
    windows (the estimate itself takes the two-pass sums); ``rough[2, 2]`` is NaN.
    """
    g00 = g01 = g02 = g11 = g12 = 0.0
    for g in range(starts.shape[0]):
        s = starts[g]
        e = s + counts[g]
        t0 = t[s]
        kk = k[g]
        st = stt = s1 = s2 = sy = st1 = st2 = sty = 0.0
        c11 = c12 = c22 = c1y = c2y = 0.0
        for i in range(s, e):
            tau = t[i] - t0
            a = -x1[i]
            b = -kk * x2[i]
            y = x[i]
            st += tau
            stt += tau * tau
            s1 += a
            s2 += b
            sy += y
            st1 += tau * a
            st2 += tau * b
            sty += tau * y
            c11 += a * a
            c12 += a * b
            c22 += b * b
            c1y += a * y
            c2y += b * y
        n = float(e - s)
        det = n * stt - st * st
        g00 += c11 - (stt * s1 * s1 - 2.0 * st * s1 * st1 + n * st1 * st1) / det
        g11 += c22 - (stt * s2 * s2 - 2.0 * st * s2 * st2 + n * st2 * st2) / det
        g01 += c12 - (stt * s1 * s2 - st * (s1 * st2 + st1 * s2) + n * st1 * st2) / det
        g02 += c1y - (stt * s1 * sy - st * (s1 * sty + st1 * sy) + n * st1 * sty) / det
        g12 += c2y - (stt * s2 * sy - st * (s2 * sty + st2 * sy) + n * st2 * sty) / det
    rough[0, 0], rough[0, 1], rough[0, 2] = g00, g01, g02
    rough[1, 0], rough[1, 1], rough[1, 2] = g01, g11, g12
    rough[2, 0], rough[2, 1], rough[2, 2] = g02, g12, math.nan


@reassociated
def projected_gram_into(
    t: FloatArray,
    x: FloatArray,
    k: FloatArray,
    x1: FloatArray,
    x2: FloatArray,
    starts: IntArray,
    counts: IntArray,
    coef: FloatArray,
    gram: FloatArray,
) -> None:
    """The columns ``-x1``, ``-k x2`` and ``x`` (N,), each segment's affine fit removed
    (``k`` (G,) per segment).

    Writes ``coef`` (G, 3, 2), per segment the least-squares fits ``(a, b)`` of the three
    columns in ``a + b (t - t_first)``, and ``gram`` (3, 3), the sums over all samples of
    the products of the columns with their fits removed. The sums are reassociated (run on
    vector registers): they agree with the in-order sums to about 1e-14 relative.
    """
    g00 = g01 = g02 = g11 = g12 = g22 = 0.0
    for g in range(starts.shape[0]):
        s = starts[g]
        e = s + counts[g]
        t0 = t[s]
        kk = k[g]
        st = stt = 0.0
        s1 = s2 = sy = st1 = st2 = sty = 0.0
        for i in range(s, e):
            tau = t[i] - t0
            c1 = -x1[i]
            c2 = -kk * x2[i]
            y = x[i]
            st += tau
            stt += tau * tau
            s1 += c1
            s2 += c2
            sy += y
            st1 += tau * c1
            st2 += tau * c2
            sty += tau * y
        n = float(e - s)
        det = n * stt - st * st
        a1, b1 = (stt * s1 - st * st1) / det, (n * st1 - st * s1) / det
        a2, b2 = (stt * s2 - st * st2) / det, (n * st2 - st * s2) / det
        ay, by = (stt * sy - st * sty) / det, (n * sty - st * sy) / det
        coef[g, 0, 0], coef[g, 0, 1] = a1, b1
        coef[g, 1, 0], coef[g, 1, 1] = a2, b2
        coef[g, 2, 0], coef[g, 2, 1] = ay, by
        # The products of the projected columns (a second pass: the segment is in cache).
        for i in range(s, e):
            tau = t[i] - t0
            p1 = -x1[i] - a1 - b1 * tau
            p2 = -kk * x2[i] - a2 - b2 * tau
            py = x[i] - ay - by * tau
            g00 += p1 * p1
            g01 += p1 * p2
            g02 += p1 * py
            g11 += p2 * p2
            g12 += p2 * py
            g22 += py * py
    gram[0, 0], gram[0, 1], gram[0, 2] = g00, g01, g02
    gram[1, 0], gram[1, 1], gram[1, 2] = g01, g11, g12
    gram[2, 0], gram[2, 1], gram[2, 2] = g02, g12, g22


@inlined
def _adjoint(v: FloatArray, n: int, w: FloatArray, s: int, out: FloatArray) -> None:
    """``out[:n]`` = ``Lᵀ v[:n]`` (both (n, 2)) on one trial; ``w[s + i]`` its weights.

    Backwards through the trial: the suffix sum of ``v`` times each interval's weights
    lands on that interval's four samples, which move down by at most one per interval, so
    they are kept in registers and each is written once, when no interval reaches it again.
    """
    acc0 = acc1 = 0.0
    base = _first(n - 1, 0, n)
    r00 = r01 = r02 = r03 = r10 = r11 = r12 = r13 = 0.0
    for i in range(n - 1, 0, -1):
        if base > _first(i, 0, n):
            out[base + 3, 0], out[base + 3, 1] = r03, r13
            r03, r02, r01, r00 = r02, r01, r00, 0.0
            r13, r12, r11, r10 = r12, r11, r10, 0.0
            base -= 1
        acc0 += v[i, 0]
        acc1 += v[i, 1]
        w0, w1, w2, w3 = w[s + i, 0], w[s + i, 1], w[s + i, 2], w[s + i, 3]
        r00 += w0 * acc0
        r01 += w1 * acc0
        r02 += w2 * acc0
        r03 += w3 * acc0
        r10 += w0 * acc1
        r11 += w1 * acc1
        r12 += w2 * acc1
        r13 += w3 * acc1
    out[3, 0], out[3, 1] = r03, r13
    out[2, 0], out[2, 1] = r02, r12
    out[1, 0], out[1, 1] = r01, r11
    out[0, 0], out[0, 1] = r00, r10


@inlined
def _adjoint_regular(v: FloatArray, n: int, w: FloatArray, s: int, out: FloatArray) -> None:
    """:func:`_adjoint` on a regular trial (n >= 5): the interior intervals' weights in ``w[s]``
    (see :func:`integrate_into`), its first and last intervals' in ``w[s + 1]``, ``w[s + n - 1]``.

    The same sums in the same order, without loading weights per interval: interval i
    (interior) adds its weights times the suffix sum of ``v`` to samples i-2 .. i+1, after
    which sample i+1 is complete.
    """
    c0, c1, c2, c3 = w[s, 0], w[s, 1], w[s, 2], w[s, 3]
    e = s + n - 1
    acc0, acc1 = v[n - 1, 0], v[n - 1, 1]
    r00, r01, r02, r03 = w[e, 0] * acc0, w[e, 1] * acc0, w[e, 2] * acc0, w[e, 3] * acc0
    r10, r11, r12, r13 = w[e, 0] * acc1, w[e, 1] * acc1, w[e, 2] * acc1, w[e, 3] * acc1
    for i in range(n - 2, 1, -1):  # registers: samples i-2 .. i+1
        acc0 += v[i, 0]
        acc1 += v[i, 1]
        r00 += c0 * acc0
        r01 += c1 * acc0
        r02 += c2 * acc0
        r03 += c3 * acc0
        r10 += c0 * acc1
        r11 += c1 * acc1
        r12 += c2 * acc1
        r13 += c3 * acc1
        out[i + 1, 0], out[i + 1, 1] = r03, r13
        r03, r02, r01, r00 = r02, r01, r00, 0.0
        r13, r12, r11, r10 = r12, r11, r10, 0.0
    acc0 += v[1, 0]
    acc1 += v[1, 1]
    f0, f1, f2, f3 = w[s + 1, 0], w[s + 1, 1], w[s + 1, 2], w[s + 1, 3]
    out[3, 0] += f3 * acc0
    out[3, 1] += f3 * acc1
    out[2, 0], out[2, 1] = r03 + f2 * acc0, r13 + f2 * acc1
    out[1, 0], out[1, 1] = r02 + f1 * acc0, r12 + f1 * acc1
    out[0, 0], out[0, 1] = r01 + f0 * acc0, r11 + f0 * acc1


@compiled
def sandwich_into(
    t: FloatArray,
    k: FloatArray,
    x1: FloatArray,
    x2: FloatArray,
    starts: IntArray,
    counts: IntArray,
    w: FloatArray,
    regular: BoolArray,
    win_starts: IntArray,
    win_counts: IntArray,
    coef: FloatArray,
    beta: float,
    alpha: float,
    out: FloatArray,
    dc: FloatArray,
) -> None:
    """``out`` (2, 2) = the Gram matrix of ``Mᵀ c`` for the two projected regressors ``c``.

    ``Mᵀ c = c + Lᵀ((β + α d_c) c + α Lᵀ(k c))`` per trial (``starts``, ``counts``, ``k``
    (J,) their stiffness, ``dc`` (J,) their controller damping), ``Lᵀ`` the transpose
    of :func:`integrate_into`'s integration with its weights ``w`` and ``regular``; ``c``
    are ``-x1`` and ``-k x2`` with the affine fits ``coef`` of the windows (``win_starts``,
    ``win_counts``, within the trials, in order) removed, as from :func:`projected_gram_into`.
    """
    longest = 0
    for g in range(counts.shape[0]):
        longest = max(longest, counts[g])
    c = np.empty((longest, 2))  # one trial at a time: stays in cache
    z = np.empty((longest, 2))
    u = np.empty((longest, 2))
    o00 = o01 = o11 = 0.0
    win = 0
    for g in range(starts.shape[0]):
        s = starts[g]
        n = counts[g]
        kk = k[g]
        bb = beta + alpha * dc[g]
        while win < win_starts.shape[0] and win_starts[win] < s + n:
            ws = win_starts[win]
            t0 = t[ws]
            a1, b1, a2, b2 = coef[win, 0, 0], coef[win, 0, 1], coef[win, 1, 0], coef[win, 1, 1]
            for i in range(ws, ws + win_counts[win]):
                tau = t[i] - t0
                c0 = -x1[i] - a1 - b1 * tau
                c1 = -kk * x2[i] - a2 - b2 * tau
                c[i - s, 0], c[i - s, 1] = c0, c1
                z[i - s, 0], z[i - s, 1] = kk * c0, kk * c1
            win += 1
        if regular[g]:
            _adjoint_regular(z, n, w, s, u)
        else:
            _adjoint(z, n, w, s, u)
        for i in range(n):
            z[i, 0] = bb * c[i, 0] + alpha * u[i, 0]
            z[i, 1] = bb * c[i, 1] + alpha * u[i, 1]
        if regular[g]:
            _adjoint_regular(z, n, w, s, u)
        else:
            _adjoint(z, n, w, s, u)
        for i in range(n):
            m0 = c[i, 0] + u[i, 0]
            m1 = c[i, 1] + u[i, 1]
            o00 += m0 * m0
            o01 += m0 * m1
            o11 += m1 * m1
    out[0, 0], out[0, 1], out[1, 0], out[1, 1] = o00, o01, o01, o11


@compiled
def free_response_into(
    t: FloatArray,
    x: FloatArray,
    k: FloatArray,
    starts: IntArray,
    counts: IntArray,
    m: float,
    d: FloatArray,
    x0: FloatArray,
    v0: FloatArray,
    fitted: FloatArray,
    sums: FloatArray,
) -> None:
    """Each trial's free response from ``x0``, ``v0`` (J,), and the sums of its fit to ``x``.

    ``fitted`` (N,) is the response of ``m x'' + d x' + k x = 0`` (m kg, d (J,) N s/m and
    k (J,) N/m per trial) at the samples' times ``t`` s. Each interval applies the exact
    transition matrix of :func:`kernels.step`; intervals within 1e-10 of the last computed
    one (relative) share its matrix (sample times from nanosecond stamps differ by rounding),
    so a trial's time is kept to 1e-10 of its duration. ``sums`` (J, 3): per
    trial ``Σ (x - fitted)²``, ``Σ x`` and ``Σ x²``.
    """
    h_last = k_last = d_last = -1.0
    p11 = p12 = p21 = p22 = 0.0
    for g in range(starts.shape[0]):
        s = starts[g]
        e = s + counts[g]
        pos = x0[g]
        vel = v0[g]
        fitted[s] = pos
        r = x[s] - pos
        ssr = r * r
        sx = x[s]
        sxx = x[s] * x[s]
        kk = k[g]
        dd = d[g]
        for i in range(s + 1, e):
            h = t[i] - t[i - 1]
            if kk != k_last or dd != d_last or abs(h - h_last) > 1e-10 * abs(h_last):
                p11, p12, p21, p22, _, _ = step(m, dd, kk, h)
                h_last, k_last, d_last = h, kk, dd
            pos, vel = p11 * pos + p12 * vel, p21 * pos + p22 * vel
            fitted[i] = pos
            r = x[i] - pos
            ssr += r * r
            sx += x[i]
            sxx += x[i] * x[i]
        sums[g, 0], sums[g, 1], sums[g, 2] = ssr, sx, sxx


@compiled
def windows_into(
    t: FloatArray,
    starts: IntArray,
    counts: IntArray,
    lengths: FloatArray,
    min_window: int,
    out: IntArray,
    firsts: IntArray,
) -> int:
    """Cut each trial into windows of about ``lengths[j]`` s; returns the number of windows.

    Trial j (samples ``starts[j] ..``, ``t`` s from its start) is cut before the first
    sample at or after each multiple of ``lengths[j]`` short of its last sample. A piece
    shorter than ``min_window`` samples or than half the first piece joins the window before
    it; a first piece shorter than ``min_window`` joins the second. A length that is not
    finite and positive leaves the trial whole. Writes the window sizes to ``out`` and the
    index of each trial's first window to ``firsts``.
    """
    pos = 0
    for j in range(starts.shape[0]):
        s = starts[j]
        n = counts[j]
        firsts[j] = pos
        length = lengths[j]
        if not (math.isfinite(length) and length > 0.0):
            out[pos] = n
            pos += 1
            continue
        t_last = t[s + n - 1]
        first_piece = -1
        prev = 0
        idx = 0
        i = 1
        while True:
            cut = n
            edge = i * length
            if edge < t_last:
                while t[s + idx] < edge:
                    idx += 1
                cut = idx
            piece = cut - prev
            if piece > 0:
                if first_piece < 0:
                    first_piece = piece
                    out[pos] = piece
                    pos += 1
                elif piece < min_window or piece < 0.5 * first_piece:
                    out[pos - 1] += piece
                else:
                    out[pos] = piece
                    pos += 1
                prev = cut
            if cut == n:
                break
            # Edges before the next sample would cut nothing: skip to the last of them.
            i = max(i + 1, int(t[s + idx] // length))
        head = firsts[j]
        if out[head] < min_window and pos - head > 1:
            out[head + 1] += out[head]
            for g in range(head, pos - 1):
                out[g] = out[g + 1]
            pos -= 1
    return pos
