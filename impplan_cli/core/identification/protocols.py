"""Where the free response of one span starts, under each protocol labs use.

A span (from events, the logged gains or a table) holds one trial of one axis. Its free
response begins, depending on how the trial was run (:data:`PROTOCOLS`):

- ``hold``: the base is held still at a displacement and released
  (:func:`impplan_cli.core.identification.release.locate_release`);
- ``step``: under stiff holding gains the robot tracks a displaced reference, which steps
  back at the release while the gains switch to the trial's: the error jumps from about 0
  to the displacement within a sample or two, and the free response starts at the first
  sample after the jump (:func:`find_jump`);
- ``push``: from rest, a short external push sets the axis moving; the response is taken
  from its first extremum after the push, where the push has surely ended
  (:func:`find_push`);
- ``switch``: the trial's gains begin while the axis is already moving (nothing holds it):
  the free response starts at the span's first sample.

:func:`find_start` tells them apart in that order of evidence: a hold plateau, a jump, rest
before the motion, else motion from the start.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.identification.release import find_holds, locate_release

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int_]

HOLD = "hold"
STEP = "step"
PUSH = "push"
SWITCH = "switch"
PROTOCOLS = (HOLD, STEP, PUSH, SWITCH)
"""How a trial's free response was started (docs/identify.md)."""

JUMP_FRACTION = 0.3
"""A jump moves the error by at least this share of the span's largest displacement."""
JUMP_SAMPLES = 4
"""A jump takes at most this many sample intervals (a reference at a lower rate, interpolated)."""
REST_S = 0.1
"""Rest before a push: at least this long within the noise band, s."""


class Start(NamedTuple):
    """Where a span's free response starts.

    Attributes:
        sample: Index (within the samples given) of the free response's first sample.
        protocol: One of :data:`PROTOCOLS`.
        t_release: The estimated release time (hold), s; NaN where not estimated. Before
            the first sample when a span said to start at a hold starts after its release.
    """

    sample: int
    protocol: str
    t_release: float


def find_jump(y: FloatArray, *, sigma: float, first: int, last: int) -> int | None:
    """The first sample after a jump of the error that starts in ``[first, last)``, or None.

    A jump is a run of at most :data:`JUMP_SAMPLES` sample-to-sample changes of one sign,
    each larger than 10 noise standard deviations and four times the median change over the
    span, that together move the error by at least :data:`JUMP_FRACTION` of its largest
    displacement: a free response never changes that fast, a reference that steps does.
    """
    y = np.asarray(y, dtype=float)
    if len(y) < 3:
        return None
    amp = float(np.max(np.abs(y)))
    dy = np.diff(y)
    floor = max(10.0 * sigma, 4.0 * float(np.median(np.abs(dy))), 0.05 * amp)
    big = np.flatnonzero(np.abs(dy) > floor)
    for i in big[(big >= max(first - 1, 0)) & (big < last)]:
        sign = np.sign(dy[i])
        stop = i
        while (
            stop + 1 < len(dy)
            and stop + 1 - i < JUMP_SAMPLES
            and np.sign(dy[stop + 1]) == sign
            and abs(dy[stop + 1]) > floor
        ):
            stop += 1
        if abs(float(y[stop + 1] - y[i])) >= JUMP_FRACTION * amp:
            return int(stop + 1)
    return None


def find_push(
    t: FloatArray, y: FloatArray, *, sigma: float, first: int, rest_s: float = REST_S
) -> int | None:
    """The start of the free response after a push from rest, or None when there is no rest.

    The motion's onset is the first of three samples in a row beyond 5 noise standard
    deviations (at or after ``first``, the span's start); before it (a quarter of ``rest_s``
    before, where the motion may already have begun) the axis must be at rest for
    ``rest_s``: its RMS within 2 noise standard deviations, its mean within 2, and nothing
    between ``first`` and it beyond the band (the push sets a resting axis moving). The
    response is taken from its first extremum after the onset (the release found there,
    :func:`locate_release`, if later): the push has ended by then for any push shorter
    than a quarter period, and a free sample lost costs little while a pushed one biases.
    """
    y = np.asarray(y, dtype=float)
    n = len(y)
    if n < 8:
        return None
    amp = float(np.max(np.abs(y[first:]))) if first < n else 0.0
    band = 5.0 * sigma + 0.02 * amp
    out = (np.abs(y) > band).astype(int)
    runs = np.flatnonzero(np.convolve(out, np.ones(3, dtype=int), "valid") == 3)
    rising = runs[(runs >= max(first, 1)) & (out[runs - 1] == 0)] if runs.size else runs
    dt = float(np.median(np.diff(t)))
    w = max(3, round(rest_s / dt)) if dt > 0 else 3
    onset = None
    gap = max(3, w // 4)  # the motion begins a little before it leaves the band
    for r in rising[rising >= w + gap][:1].tolist():  # the first motion in the span only
        edge = _edge(out, r, gap)
        if edge < w + gap:
            break
        before = y[edge - w - gap : edge - gap]
        rms = float(np.sqrt(np.mean(before**2)))
        still = not np.any(np.abs(y[first : edge - gap]) > band)  # no motion before it
        if still and rms <= 2.0 * sigma + 0.01 * amp and abs(float(np.mean(before))) <= 2.0 * sigma:
            onset = int(r)
    if onset is None:
        return None
    after = y[onset:]
    sign = 1.0 if after[min(2, len(after) - 1)] > 0 else -1.0
    peak = onset + int(np.argmax(sign * after))
    rel = locate_release(after, sigma=sigma, t=t[onset:])
    return max(peak, onset + rel.sample)


def _edge(out: IntArray, r: int, gap: int) -> int:
    """Where the motion whose first run beyond the band starts at ``r`` first left it: the
    earliest of the single samples beyond the band before ``r``, each within ``gap`` samples
    of the next (a slow push rises through the noise band in flickers before it stays out)."""
    edge = r
    for j in np.flatnonzero(out[:r])[::-1].tolist():
        if edge - j > gap:
            break
        edge = j
    return edge


def find_start(
    t: FloatArray,
    y: FloatArray,
    *,
    sigma: float,
    nominal: int,
    origin: str,
    min_hold_s: float,
    damped: bool = False,
    lookahead_s: float = 0.1,
) -> Start | None:
    """Where the free response of one span starts, and by which protocol.

    Args:
        t: (n,) sample times of the span and the samples before it that may be searched, s.
        y: (n,) position error of the axis there, m (rad).
        sigma: Its noise standard deviation.
        nominal: Index of the span's own start (the gains change, the event, the table row).
        origin: ``gains``, ``events`` or ``table``.
        min_hold_s: Shortest hold plateau, s.
        damped: The controller's damping gain is not zero in the span: only a hold or a
            step is a trial then (a damped axis that merely moves is no experiment).
        lookahead_s: How far after ``nominal`` a step's jump may be, s.

    Returns:
        The start, or None when the span holds no trial by any protocol (only possible for
        ``damped`` spans and spans from the gains).
    """
    own = slice(nominal, None) if origin == "gains" else slice(0, None)
    if find_holds(t[own], y[own], sigma=sigma, min_hold_s=min_hold_s):
        base = own.start or 0
        rel = locate_release(y[own], sigma=sigma, t=t[own])
        return Start(base + rel.sample, HOLD, rel.t_release)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    ahead = nominal + (max(1, round(lookahead_s / dt)) if dt > 0 else 1)
    jump = find_jump(y, sigma=sigma, first=0, last=min(ahead, len(y) - 1))
    if jump is not None:
        return Start(jump, STEP, float("nan"))
    if damped:
        return None
    push = find_push(t, y, sigma=sigma, first=0 if origin != "gains" else max(nominal - 1, 0))
    if push is not None:
        return Start(push, PUSH, float("nan"))
    if origin == "gains":
        return Start(nominal, SWITCH, float("nan"))
    rel = locate_release(y, sigma=sigma, t=t)
    return Start(rel.sample, HOLD, rel.t_release)
