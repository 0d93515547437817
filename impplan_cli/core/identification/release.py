"""Inside one span of one axis: the noise, the hold plateaus and the release.

A trial's span holds the base held at a displacement (a plateau within the noise), the
release, and the free response. :func:`locate_release` finds where the free response
starts; :func:`find_holds` and :func:`split_holds` tell several trials in one long span
apart by their holds; :func:`noise_sigma` estimates the noise they all compare against.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def noise_sigma(y: FloatArray) -> float:
    """Robust noise standard deviation from fourth differences.

    The fourth difference of white noise has 70 times its variance, while that of a
    smooth response is of order ``(ω h)⁴`` of its amplitude: negligible at any usable
    sample rate, so the estimate does not mistake motion for noise.
    """
    if len(y) < 7:
        return 0.0
    d4 = np.diff(np.asarray(y, dtype=float), 4)
    mad = float(np.median(np.abs(d4 - np.median(d4))))
    return float(mad / 0.6745 / np.sqrt(70.0))


class Release(NamedTuple):
    """Where a free response starts.

    Attributes:
        sample: The release sample: the last held sample before the free response.
        level: The held displacement, m (rad).
        t_release: Estimated release time, s (on the samples' time axis); NaN when not
            estimated. Before the first sample when the span starts after the release.
    """

    sample: int
    level: float
    t_release: float


def find_release(y: FloatArray, *, sigma: float, t: FloatArray | None = None) -> int:
    """Index of the release: the last held sample before the free response.

    See :func:`locate_release`.
    """
    return locate_release(y, sigma=sigma, t=t).sample


def locate_release(y: FloatArray, *, sigma: float, t: FloatArray | None = None) -> Release:
    """Find the release in one span of one axis.

    The hold is the plateau at the largest displacement. The signal has departed for good
    once three samples in a row lie beyond the noise band towards equilibrium. The release
    is then moved back to the start of the departure: right after a release from rest the
    response leaves its level as ``level - y ≈ |level| (1 - cos ω (t - t_r))`` (lightly
    damped), so ``arcsin sqrt((level - y) / 2|level|)`` is nearly linear in t with root
    ``t_r``, fitted on the early departure (up to half the displacement). The release is
    the first sample at or after ``t_r`` plus two standard errors (a held sample in the
    free response biases the fit more than a lost free one), never before the plateau nor
    further back than 1.5 times what the response needs to leave the noise band (so
    without noise the last held sample stands). A ``t_r`` before the
    first sample means the span starts after the release.

    Args:
        y: Position error of one axis over the span, m (rad).
        sigma: Its noise standard deviation.
        t: Sample times, s (default: sample numbers).
    """
    y = np.asarray(y, dtype=float)
    t = np.arange(len(y), dtype=float) if t is None else np.asarray(t, dtype=float)
    amp = float(np.max(np.abs(y)))
    if amp == 0.0:
        return Release(0, 0.0, float("nan"))
    band = 4.0 * sigma + 1e-9 * amp
    peak = int(np.argmax(np.abs(y)))
    sign = 1.0 if y[peak] > 0 else -1.0
    near = np.abs(y - y[peak]) <= 2.0 * band
    lo = peak
    while lo > 0 and near[lo - 1]:
        lo -= 1
    hi = peak
    while hi + 1 < len(y) and near[hi + 1]:
        hi += 1
    level = float(np.median(y[lo : hi + 1]))
    run = 3
    if len(y) - peak <= run:
        return Release(peak, level, float("nan"))
    below = sign * (y - level) < -band
    departed = np.convolve(below[peak + 1 :].astype(int), np.ones(run, dtype=int), "valid")
    hits = np.flatnonzero(departed == run)
    j = peak + int(hits[0]) if hits.size else peak
    # The early departure, up to half the displacement.
    dev = sign * (level - y)
    stop = j + 1
    while stop < len(y) and stop - j <= 400 and dev[stop] <= 0.5 * abs(level):
        stop += 1
    idx = np.arange(j + 1, stop)
    use = idx[dev[idx] > 3.0 * sigma]
    if use.size < 3:
        return Release(j, level, float("nan"))
    tu = t[use] - t[use[0]]
    design = np.column_stack([tu, np.ones_like(tu)])
    root = np.arcsin(np.sqrt(np.clip(dev[use] / (2.0 * abs(level)), 0.0, 1.0)))
    (slope, icpt), *_ = np.linalg.lstsq(design, root, rcond=None)
    if not slope > 0:
        return Release(j, level, float("nan"))
    resid = root - design @ np.array([slope, icpt])
    s2 = float(resid @ resid) / max(use.size - 2, 1)
    cov = s2 * np.linalg.inv(design.T @ design)
    g = np.array([icpt / slope**2, -1.0 / slope])
    t_r = float(t[use[0]] - icpt / slope + 2.0 * np.sqrt(max(g @ cov @ g, 0.0)))
    step = float(np.median(np.diff(t[max(0, j - 3) : j + 3])))
    omega = 2.0 * slope
    tau = float(np.arccos(max(1.0 - band / abs(level), -1.0))) / omega
    earliest = t[j] - 1.5 * tau
    r = int(np.searchsorted(t, max(t_r, earliest) - 1e-6 * step, side="left"))
    # One sample later still when moved back at all: losing a free sample costs nothing,
    # keeping a held one biases the fit.
    r = min(max(r, lo) + 1, j) if r < j else j
    return Release(int(r), level, t_r)


def find_holds(
    t: FloatArray, y: FloatArray, *, sigma: float, min_hold_s: float
) -> list[tuple[int, int]]:
    """Hold plateaus in one span: ``(first, stop)`` sample indices.

    A hold is at least ``min_hold_s`` of samples whose mean is well above the noise
    (10 standard deviations and 1 % of the span's largest displacement) and whose
    least-squares slope and curvature over the window are within the noise: a free
    response is never that still away from equilibrium, not even at its peaks.
    """
    n = len(y)
    if n < 4:
        return []
    amp = float(np.max(np.abs(y)))
    dt = float(np.median(np.diff(t)))
    w = max(3, round(min_hold_s / dt)) if dt > 0 else 3
    if w >= n:
        return []
    # Per window of w samples: mean, slope and curvature (orthogonal polynomials in u).
    u = np.linspace(-1.0, 1.0, w)
    p2 = u * u - np.mean(u * u)
    m0 = np.correlate(y, np.full(w, 1.0 / w), "valid")
    m1 = np.correlate(y, u / (u @ u), "valid")
    m2 = np.correlate(y, p2 / (p2 @ p2), "valid")
    level_min = 10.0 * sigma + 0.01 * amp
    tol = 0.005 * np.abs(m0)
    ok = np.zeros(n, dtype=bool)
    ok[: n - w + 1] = (
        (np.abs(m0) >= level_min)
        & (np.abs(m1) <= 4.0 * sigma / np.sqrt(u @ u) + tol)
        & (np.abs(m2) <= 4.0 * sigma / np.sqrt(p2 @ p2) + tol)
    )
    cover = np.convolve(ok.astype(int), np.ones(w, dtype=int), "full")[:n] > 0
    edges = np.diff(np.concatenate([[0], cover.astype(int), [0]]))
    holds: list[tuple[int, int]] = []
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        # A plateau broken by a noise spike is one hold.
        if holds and a - holds[-1][1] < w and np.sign(y[a]) == np.sign(y[holds[-1][0]]):
            level_prev = float(np.median(y[holds[-1][0] : holds[-1][1]]))
            if abs(float(np.median(y[a:b])) - level_prev) <= 6.0 * sigma + 0.02 * abs(level_prev):
                holds[-1] = (holds[-1][0], int(b))
                continue
        holds.append((int(a), int(b)))
    return holds


def split_holds(
    t: FloatArray, y: FloatArray, *, sigma: float, min_hold_s: float
) -> list[tuple[int, int]]:
    """Sub-spans of one long span, one per hold plateau (:func:`find_holds`).

    Each sub-span runs from where the previous one ends to just before the displacement
    towards the next hold begins (or to the span's end). Without two holds, the whole span.
    """
    n = len(y)
    holds = find_holds(t, y, sigma=sigma, min_hold_s=min_hold_s)
    if len(holds) <= 1:
        return [(0, n)]
    dt = float(np.median(np.diff(t)))
    smooth = np.convolve(y, np.ones(5) / 5, "same")
    guard = max(1, round(0.05 / dt)) if dt > 0 else 1
    cuts = [0]
    for i in range(1, len(holds)):
        h_end_prev = holds[i - 1][1]
        j = holds[i][0]
        level = float(np.median(y[holds[i][0] : holds[i][1]]))
        sign = 1.0 if level > 0 else -1.0
        # Walk back over the displacement towards this hold: while the signal is on the
        # hold's side and was rising towards it.
        while (
            j - 1 > h_end_prev
            and sign * smooth[j - 1] > 0.1 * abs(level)
            and sign * (smooth[j] - smooth[j - 1]) >= -2.0 * sigma
        ):
            j -= 1
        cuts.append(max(h_end_prev + 1, j - guard))
    cuts.append(n)
    return [(cuts[i], cuts[i + 1]) for i in range(len(holds))]
