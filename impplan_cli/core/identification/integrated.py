"""The passes over the samples of the integrated-form (linear) estimator
(:func:`estimators.fit_linear`), as numpy operations on all trials at once.

The trials lie end to end (:class:`~impplan_cli.core.dynamics.free_response.Segments`); a
per-trial running sum is one cumulative sum over all samples less its value before each
trial, a per-trial sum one :func:`numpy.add.reduceat`, and a per-trial constant is spread
over its samples by :func:`numpy.repeat`. Nothing loops over samples in Python, and nothing
is compiled: ``impplan identify`` imports no compiler, which saves more start-up than these
passes take (docs/identify.md).

- :class:`CubicRule`: the integral over every sample interval of the cubic through four
  samples around it, as weights; its :meth:`~CubicRule.integrate` is the cumulative integral
  ``L f`` from each trial's start and :meth:`~CubicRule.adjoint` its transpose ``Lᵀ v``;
- :func:`projected_gram`: the regressors ``-x1`` and ``-k x2`` and the response ``x`` with
  their per-segment least-squares affine fits ``a + b (t - t_start)`` removed, and the Gram
  matrix of the three projected columns;
- :func:`sandwich`: the Gram matrix of ``Mᵀ c`` for the two projected regressors ``c``,
  ``Mᵀ c = c + Lᵀ((β + α d_c) c + α Lᵀ(k c))``, which carries white position noise into the
  covariance of the estimate;
- :func:`window_sizes`: the integration windows, about a natural period each, within trials.

Arrays are float64 (indices intp); :mod:`impplan_cli.core.identification.estimators` checks
shapes (every trial has at least 4 samples, its times non-decreasing from 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.dynamics.free_response import Segments

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_quiet = np.errstate(divide="ignore", invalid="ignore", over="ignore")
"""As the loops over samples would be: degenerate times (two samples at one instant) give
NaN weights, hence a NaN estimate, not warnings."""


def running_sums(v: FloatArray, seg: Segments) -> FloatArray:
    """``v``'s running sums from each segment's start (its first element included).

    One cumulative sum over all of ``v`` less its value before each segment: each segment's
    sums carry the rounding of the total before it (about that total times 1e-16), which is
    far below the noise of what they integrate.
    """
    total = np.cumsum(v)
    before = np.empty(seg.n)
    before[0] = 0.0
    before[1:] = total[seg.starts[1:] - 1]
    total -= np.repeat(before, seg.counts)
    return total


def _lagrange_integrals(nodes: FloatArray, b: FloatArray) -> FloatArray:
    """(J, 4) integrals over ``[0, b]`` (J,) of the Lagrange basis polynomials of the four
    ``nodes`` (J, 4), the times of the cubic's samples from the interval's start."""
    q1, q2, q3, q4 = b, b * b / 2.0, b * b * b / 3.0, b * b * b * b / 4.0
    out = np.empty_like(nodes)
    for j in range(4):
        r1, r2, r3 = (nodes[:, i] for i in range(4) if i != j)
        tj = nodes[:, j]
        denom = (tj - r1) * (tj - r2) * (tj - r3)
        e1 = r1 + r2 + r3
        e2 = r1 * r2 + r1 * r3 + r2 * r3
        e3 = r1 * r2 * r3
        out[:, j] = (q4 - e1 * q3 + e2 * q2 - e3 * q1) / denom
    return out


@dataclass(frozen=True, eq=False)
class CubicRule:
    """The integral over each sample interval ``[t[i-1], t[i]]`` of the cubic through four
    samples: the interval's two, one before and one after, shifted inwards at a trial's ends.

    Exact for cubics, so the cumulative integral is fourth-order accurate in the sample
    period on smooth signals, on any sample times (the weights of each interval are its
    own; the formulas are those of :func:`impplan_cli.core.dynamics.kernels.interval_weights`).

    Attributes:
        seg: The trials.
        inner: (4, N) weights of the interior intervals on samples ``i-2 .. i+1``, row i the
            interval ending at sample i; zero on each trial's first two and last rows.
        first: (J, 4) weights of each trial's first interval, on its samples 0 .. 3.
        last: (J, 4) weights of each trial's last interval, on its last four samples.
    """

    seg: Segments
    inner: FloatArray
    first: FloatArray
    last: FloatArray

    @classmethod
    @_quiet
    def on(cls, t: FloatArray, seg: Segments) -> CubicRule:
        """The weights for the times ``t`` (N,) of the trials ``seg`` (>= 4 samples each)."""
        n = len(t)
        inner = np.zeros((4, n))
        if n >= 4:
            # Samples at a < 0 = origin < b < c; the weights in closed form, and the origin's
            # from their sum, which is b (constants integrate exactly). The rows that span two
            # trials are computed too, then zeroed.
            origin = t[1:-2]
            a = t[:-3] - origin
            b = t[2:-1] - origin
            c = t[3:] - origin
            b3 = b * b * b
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                wa = b3 * (2.0 * c - b) / (12.0 * a * (a - b) * (a - c))
                wb = (
                    b * (3.0 * b * b - 4.0 * (a + c) * b + 6.0 * a * c) / (12.0 * (b - a) * (b - c))
                )
                wc = b3 * (2.0 * a - b) / (12.0 * c * (c - a) * (c - b))
                rows = inner[:, 2:-1]
                rows[0], rows[2], rows[3] = wa, wb, wc
                rows[1] = b - wa - wb - wc
            ends = seg.starts + seg.counts
            for edge in (seg.starts, seg.starts + 1, ends - 1):  # not interior intervals
                inner[:, edge] = 0.0
        s, e = seg.starts, seg.starts + seg.counts
        four = np.arange(4)
        head = t[s[:, None] + four]
        tail = t[e[:, None] - 4 + four]
        first = _lagrange_integrals(head - head[:, :1], head[:, 1] - head[:, 0])
        last = _lagrange_integrals(tail - tail[:, 2:3], tail[:, 3] - tail[:, 2])
        return cls(seg, inner, first, last)

    @_quiet
    def integrate(self, f: FloatArray) -> FloatArray:
        """``L f``: the cumulative integral of ``f`` (N,) from each trial's start (0 there)."""
        seg, w = self.seg, self.inner
        inc = np.zeros(len(f))
        if len(f) >= 4:
            body = inc[2:-1]
            np.multiply(w[0, 2:-1], f[:-3], out=body)
            body += w[1, 2:-1] * f[1:-2]
            body += w[2, 2:-1] * f[2:-1]
            body += w[3, 2:-1] * f[3:]
        s, e = seg.starts, seg.starts + seg.counts
        four = np.arange(4)
        inc[s + 1] = _dot4(self.first, f[s[:, None] + four])
        inc[e - 1] = _dot4(self.last, f[e[:, None] - 4 + four])
        inc[s] = 0.0
        return running_sums(inc, seg)

    @_quiet
    def adjoint(self, v: FloatArray) -> FloatArray:
        """``Lᵀ v`` for ``v`` (N,): the transpose of :meth:`integrate`.

        Interval i of a trial ending at sample e-1 adds its weights times ``Σ v[i .. e-1]``
        to its four samples.
        """
        seg = self.seg
        s, e = seg.starts, seg.starts + seg.counts
        total = np.cumsum(v)
        suffix = np.repeat(total[e - 1], seg.counts)  # Σ v[i ..] = total[e-1] - total[i-1]
        suffix[1:] -= total[:-1]
        w = self.inner
        out = np.zeros(len(v))
        if len(v) >= 4:
            tail = suffix[2:-1]
            out[:-3] += w[0, 2:-1] * tail
            out[1:-2] += w[1, 2:-1] * tail
            out[2:-1] += w[2, 2:-1] * tail
            out[3:] += w[3, 2:-1] * tail
        first_sum, last_sum = suffix[s + 1], suffix[e - 1]
        for j in range(4):  # (within one statement the indices are distinct)
            out[s + j] += self.first[:, j] * first_sum
            out[e - 4 + j] += self.last[:, j] * last_sum
        return out


def _dot4(w: FloatArray, f: FloatArray) -> FloatArray:
    """Row-wise ``w . f`` of two (J, 4) arrays, summed left to right."""
    return ((w[:, 0] * f[:, 0] + w[:, 1] * f[:, 1]) + w[:, 2] * f[:, 2]) + w[:, 3] * f[:, 3]


@dataclass(frozen=True, eq=False)
class Projected:
    """The integrated form's columns with each segment's affine fit removed.

    Attributes:
        coef: (G, 3, 2) per segment the least-squares fits ``(a, b)`` of ``-x1``, ``-k x2``
            and ``x`` in ``a + b (t - t_first)``.
        gram: (3, 3) sums over all samples of the products of the projected columns.
        cols: (2, N) the projected regressors ``-x1`` and ``-k x2``.
    """

    coef: FloatArray
    gram: FloatArray
    cols: FloatArray


def projected_gram(
    t: FloatArray, x: FloatArray, x1: FloatArray, x2: FloatArray, k: FloatArray, seg: Segments
) -> Projected:
    """The columns ``-x1``, ``-k x2`` and ``x`` (N,) projected on each segment of ``seg``
    (``k`` (G,) per segment), their fits and Gram matrix (:class:`Projected`)."""
    counts = seg.counts
    tau = t - np.repeat(t[seg.starts], counts)
    cols = np.empty((3, len(t)))
    np.negative(x1, out=cols[0])
    np.multiply(np.repeat(-k, counts), x2, out=cols[1])
    cols[2] = x
    n = counts.astype(np.float64)
    st, stt = seg.sums(tau), seg.sums(tau * tau)
    sums = np.add.reduceat(cols, seg.starts, axis=1)  # (3, G)
    tsums = np.add.reduceat(cols * tau, seg.starts, axis=1)
    det = n * stt - st * st
    a = (stt * sums - st * tsums) / det
    b = (n * tsums - st * sums) / det
    coef = np.stack([a.T, b.T], axis=2)
    cols -= np.repeat(a, counts, axis=1)
    cols -= np.repeat(b, counts, axis=1) * tau
    gram = np.asarray(np.einsum("in,jn->ij", cols, cols))
    return Projected(coef, gram, cols[:2])


def sandwich(
    rule: CubicRule,
    cols: FloatArray,
    k: FloatArray,
    dc: FloatArray,
    beta: float,
    alpha: float,
) -> FloatArray:
    """(2, 2) the Gram matrix of ``Mᵀ c`` for the two projected regressors ``cols`` (2, N).

    ``Mᵀ c = c + Lᵀ((β + α d_c) c + α Lᵀ(k c))`` per trial (``k``, ``dc`` (J,) its stiffness and
    controller damping), ``Lᵀ`` the transpose of ``rule``'s integration.
    """
    counts = rule.seg.counts
    k_s = np.repeat(k, counts)
    bb = np.repeat(beta + alpha * dc, counts)
    out = np.empty((2, len(k_s)))
    for j in range(2):
        c = cols[j]
        inner = rule.adjoint(k_s * c)
        inner *= alpha
        inner += bb * c
        out[j] = rule.adjoint(inner)
        out[j] += c
    return np.asarray(np.einsum("in,jn->ij", out, out))


def window_sizes(
    t: FloatArray, seg: Segments, lengths: FloatArray, min_window: int
) -> tuple[IntArray, IntArray]:
    """Each trial cut into windows of about ``lengths[j]`` s: the window sizes, and the index
    of each trial's first window.

    Trial j (``t`` s from its start, non-decreasing) is cut before the first sample at or
    after each multiple of ``lengths[j]`` short of its last sample. A piece shorter than
    ``min_window`` samples or than half the first piece joins the window before it; a first
    piece shorter than ``min_window`` joins the second. A length that is not finite and
    positive leaves the trial whole.
    """
    counts = seg.counts
    usable = np.isfinite(lengths) & (lengths > 0.0)
    length = np.where(usable, lengths, 1.0)
    t_last = t[seg.starts + counts - 1]
    cuts = _edges_at_or_below(t_last, length)  # edges i * length < t_last: the cuts made
    cuts -= (cuts * length == t_last) & (cuts > 0)
    cuts[~usable] = 0
    per_sample = np.repeat(length, counts)
    piece = _edges_at_or_below(t, per_sample)  # the cuts at or before each sample
    np.minimum(piece, np.repeat(cuts, counts), out=piece)
    # The pieces: runs of one piece number within a trial (empty pieces have no run).
    change = np.ones(len(t), dtype=bool)
    change[1:] = piece[1:] != piece[:-1]
    change[seg.starts] = True
    heads = np.flatnonzero(change)
    sizes = np.diff(np.append(heads, len(t)))
    trial = np.repeat(np.arange(seg.n), np.add.reduceat(change, seg.starts, dtype=np.intp))
    leads = np.ones(len(heads), dtype=bool)
    leads[1:] = trial[1:] != trial[:-1]
    first_size = np.repeat(sizes[leads], np.diff(np.append(np.flatnonzero(leads), len(heads))))
    keep = leads | ((sizes >= min_window) & (sizes >= 0.5 * first_size))
    windows = np.add.reduceat(sizes, np.flatnonzero(keep))
    window_trial = trial[keep]
    firsts = np.searchsorted(window_trial, np.arange(seg.n))
    # A first window shorter than min_window joins the second (where the trial has one).
    nxt = firsts + 1
    has_second = np.append(window_trial[1:] == window_trial[:-1], False)[firsts]
    short = (windows[firsts] < min_window) & has_second
    if short.any():
        windows[nxt[short]] += windows[firsts[short]]
        drop = np.zeros(len(windows), dtype=bool)
        drop[firsts[short]] = True
        windows = windows[~drop]
        firsts = firsts - np.concatenate([[0], np.cumsum(short)[:-1]])
    return windows.astype(np.intp), firsts.astype(np.intp)


def _edges_at_or_below(t: FloatArray, length: FloatArray) -> IntArray:
    """How many of the edges ``i * length`` (i = 1, 2, ...; the products rounded as floats)
    are at or below ``t``: ``t / length`` rounded down, corrected by one where the rounding
    of the division and of the product disagree."""
    q = np.floor(t / length)
    q += (q + 1.0) * length <= t
    q -= (q * length > t) & (q > 0)
    return q.astype(np.intp)
