"""Identification trials in a log's arrays: where they are, where each is released, which to keep.

A trial is one free response of one axis: the damping gain is 0, the base is held at a
displacement, released, and left to oscillate back. Trials are delimited (a
:class:`TrialSpan`) by one of:

- ``trial_start`` / ``trial_end`` events (:func:`spans_from_events`);
- spans of the logged gains in which the axis's damping gain is 0 and its stiffness is
  constant (:func:`spans_from_gains`); one such span may hold several trials, which are
  told apart by their hold plateaus (:func:`impplan_cli.core.identification.release.split_holds`);
- a user's table (built by the caller).

Inside a span the release is found
(:func:`impplan_cli.core.identification.release.locate_release`): the
displacement is held (a plateau within the noise) and the free response starts where the
signal leaves it. Each
span then becomes a :class:`Trial` or a :class:`Rejection` with its reason
(:func:`extract_trials`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.identification.protocols import HOLD, find_start
from impplan_cli.core.identification.release import noise_sigma, split_holds
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

TOO_SHORT = "too short"
NO_DECAY = "no decay"
SATURATED = "saturated"
CLIPPED = "clipped at the start"
GAP = "gap in the data"
NO_STIFFNESS = "no stiffness"
REASONS = (TOO_SHORT, NO_DECAY, SATURATED, CLIPPED, GAP, NO_STIFFNESS)
"""Why a trial can be rejected."""


@dataclass(frozen=True)
class TrialSpan:
    """Where a trial is said to be, before its release is found.

    Attributes:
        axis: Axis name (``x`` ... ``yaw``).
        k: Stiffness of the trial, N/m (N m/rad); NaN when unknown.
        start_s: Start, s from the log's first message.
        end_s: End, s from the log's first message.
        origin: ``events``, ``gains`` or ``table``.
        x0: The nominal displacement when known (events, table), m (rad).
        label: The trial's name or number when known.
        source: Index of the log the span is in.
        search_from_s: Where the release may be looked for, when earlier than ``start_s``
            (an event may mark the release itself; the hold before it helps find it; a
            reference's step may come before the logged gains change).
        d_c: The controller's damping gain during the trial, N s/m (N m s/rad): the fit
            is of the total damping ``d_intrinsic + d_c``.
    """

    axis: str
    k: float
    start_s: float
    end_s: float
    origin: str
    x0: float | None = None
    label: str | None = None
    source: int = 0
    search_from_s: float | None = None
    d_c: float = 0.0


@dataclass(frozen=True, eq=False)
class Trial:
    """An accepted trial: the free response from its release.

    Attributes:
        span: Where it was found.
        release_s: Time of the release, s from the log's first message.
        t: (n,) s from the release (``t[0] == 0``).
        x: (n,) position error on the axis, m (rad).
        xdot: (n,) velocity error on the axis from the log, m/s (rad/s), or None.
        sigma: Noise level estimated from the samples, m (rad).
        protocol: How its free response was started (one of
            :data:`impplan_cli.core.identification.protocols.PROTOCOLS`).
    """

    span: TrialSpan
    release_s: float
    t: FloatArray
    x: FloatArray
    xdot: FloatArray | None
    sigma: float
    protocol: str = HOLD

    @property
    def k(self) -> float:
        """Stiffness, N/m (N m/rad)."""
        return self.span.k

    @property
    def d_c(self) -> float:
        """The controller's damping gain during the trial, N s/m (N m s/rad)."""
        return self.span.d_c

    @property
    def axis(self) -> str:
        """Axis name."""
        return self.span.axis

    @property
    def end_s(self) -> float:
        """Time of the last sample, s from the log's first message."""
        return self.release_s + float(self.t[-1])


@dataclass(frozen=True)
class Rejection:
    """A span that did not make a trial.

    Attributes:
        span: The span.
        reason: One of :data:`REASONS`.
        detail: What was seen, with numbers.
    """

    span: TrialSpan
    reason: str
    detail: str


@dataclass(frozen=True)
class TrialCriteria:
    """Thresholds of the trial checks.

    Attributes:
        min_duration_s: Shortest free response accepted, s.
        min_samples: Fewest samples of free response accepted.
        min_snr: Smallest peak displacement accepted, in noise standard deviations.
        max_decay_ratio: Largest ratio of the RMS of the last quarter of the response to
            that of the first quarter; above it the response does not decay.
        saturation_run: This many equal consecutive samples near the peak mean saturation.
        gap_factor: A sample interval longer than this many median intervals is a gap.
        min_hold_s: Shortest hold plateau that separates trials inside one gains span, s.
    """

    min_duration_s: float = 0.5
    min_samples: int = 50
    min_snr: float = 10.0
    max_decay_ratio: float = 0.9
    saturation_run: int = 3
    gap_factor: float = 3.0
    min_hold_s: float = 0.3


@dataclass(frozen=True)
class Detection:
    """The outcome of :func:`extract_trials`.

    Attributes:
        trials: Accepted trials.
        rejected: Rejected spans, with reasons.
        unexcited: Gains spans without motion on their axis, and damped gains spans with
            neither a hold nor a step (not trials; not rejections).
    """

    trials: tuple[Trial, ...] = ()
    rejected: tuple[Rejection, ...] = ()
    unexcited: tuple[TrialSpan, ...] = field(default=())


# -- where the trials are ----------------------------------------------------------------


def searched_before(spans: Sequence[TrialSpan], lookback_s: float = 0.25) -> list[TrialSpan]:
    """``spans`` (a user's table) with the release looked for from ``lookback_s`` before each
    start, not before the previous span of its axis (in its log) ends: a row that starts at
    the release itself, as a simulator's truth has it, then still sees the hold or the
    reference's step before it, as a start event does (:func:`spans_from_events`)."""
    out = []
    for span in spans:
        ends = [
            other.end_s
            for other in spans
            if other.axis == span.axis
            and other.source == span.source
            and other is not span
            and other.end_s <= span.start_s
        ]
        search = max([span.start_s - lookback_s, *ends])
        out.append(replace(span, search_from_s=search) if search < span.start_s else span)
    return out


def spans_from_events(
    events: Sequence[tuple[float, Mapping[str, Any] | None]],
    *,
    t_end: float,
    axes: Sequence[str] = AXES,
    gains: tuple[FloatArray, FloatArray] | None = None,
    source: int = 0,
    lookback_s: float = 0.25,
) -> tuple[list[TrialSpan], list[str]]:
    """Trial spans from ``trial_start`` / ``trial_end`` events.

    A start is paired with the end of the same axis and ``trial`` number (and ``rep``, where
    both carry them; without, the next end of that axis); without an end the trial runs to
    the next start or to ``t_end``. The stiffness is the event's ``k``, else the logged
    stiffness that holds longest over the span; the controller's damping gain likewise
    (``d``, else the logged one, else 0).
    The release is looked for from ``lookback_s`` before the start (not before the
    previous trial event), since a start event may mark the release itself.

    Args:
        events: ``(t, data)`` pairs, t in s from the log start, data the parsed JSON.
        t_end: End of the log, s.
        axes: Axes to keep.
        gains: ``(t, values)`` of the logged gains (12 columns: k then d), or None.
        source: Index of the log.
        lookback_s: How far before a start event the release may be, s.

    Returns:
        The spans in time order and notes on events that could not be used.
    """
    notes: list[str] = []
    starts: list[tuple[float, Mapping[str, Any]]] = []
    ends: list[tuple[float, Mapping[str, Any]]] = []
    for t, data in events:
        if not data:
            continue
        kind = data.get("event")
        if kind == "trial_start":
            starts.append((float(t), data))
        elif kind == "trial_end":
            ends.append((float(t), data))
    used = [False] * len(ends)
    start_times = sorted(t for t, _ in starts)
    marks = sorted([t for t, _ in starts] + [t for t, _ in ends])
    spans: list[TrialSpan] = []
    for t0, data in starts:
        axis = str(data.get("axis", ""))
        if axis not in AXES:
            notes.append(f"trial_start at t = {t0:.3f} s names no known axis ({axis!r})")
            continue
        if axis not in axes:
            continue
        number, rep = data.get("trial"), data.get("rep")
        t1 = None
        for j, (te, end) in enumerate(ends):
            if used[j] or te < t0 or str(end.get("axis", axis)) != axis:
                continue
            if not _same_id(number, end.get("trial")) or not _same_id(rep, end.get("rep")):
                continue
            used[j] = True
            t1 = te
            break
        if t1 is None:
            later = [t for t in start_times if t > t0]
            t1 = later[0] if later else t_end
            notes.append(f"trial_start at t = {t0:.3f} s has no trial_end; ends at {t1:.3f} s")
        col = AXES.index(axis)
        k = _number(data.get("k"))
        if k is None and gains is not None:
            k = _gain_over(gains, t0, t1, col)
        d_c = _number(data.get("d"))
        if d_c is None and gains is not None:
            d_c = _gain_over(gains, t0, t1, 6 + col, positive=False)
        before = [t for t in marks if t < t0]
        search = max(t0 - lookback_s, before[-1]) if before else t0 - lookback_s
        label = None if number is None else str(number)
        if label is None and rep is not None:
            label = f"rep {rep}"
        spans.append(
            TrialSpan(
                axis=axis,
                k=float("nan") if k is None else k,
                start_s=t0,
                end_s=t1,
                origin="events",
                x0=_number(data.get("x0")),
                label=label,
                source=source,
                search_from_s=search if search < t0 else None,
                d_c=0.0 if d_c is None else d_c,
            )
        )
    spans.sort(key=lambda s: (s.start_s, AXES.index(s.axis)))
    return spans, notes


def spans_from_gains(
    t: FloatArray,
    values: FloatArray,
    *,
    t_end: float,
    axes: Sequence[str] = AXES,
    source: int = 0,
    lookback_s: float = 0.25,
) -> list[TrialSpan]:
    """Spans in which an axis's logged gains are constant (stiffness positive).

    A span's damping gain is its ``d_c`` (0 for the classic protocol). Whether a span holds
    a trial is decided from the motion in it (:func:`extract_trials`). On a topic published
    at a rate (messages at most 0.05 s apart), a span ends one message period before the
    next change is logged: the topic shows a change at its first message after it. A span may be
    searched from ``lookback_s`` before its start, never before the previous change: a
    reference's step that comes with the gains change may be logged before it.

    Args:
        t: (M,) times of the gains messages, s from the log start.
        values: (M, 12) gains: k of the six axes, then d of the six axes.
        t_end: End of the log, s; the last span ends there.
        axes: Axes to look at.
        source: Index of the log.
        lookback_s: How far before a span's start it may be searched, s.
    """
    spans: list[TrialSpan] = []
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    # A topic published at a rate logs a change at its first message after it, up to one
    # period late: a span ends that much before the next change is seen, so that it holds no
    # sample of other gains. (A topic published on change, seconds apart, logs it at once.)
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    period = period if period <= 0.05 else 0.0
    for axis in axes:
        i = AXES.index(axis)
        k, d = values[:, i], values[:, 6 + i]
        change = np.ones(len(t), dtype=bool)
        change[1:] = (d[1:] != d[:-1]) | (k[1:] != k[:-1])
        starts = np.flatnonzero(change)
        stops = np.append(starts[1:], len(t))
        previous = None
        for a, b in zip(starts, stops, strict=True):
            usable = np.isfinite(k[a]) and k[a] > 0 and np.isfinite(d[a]) and d[a] >= 0
            if usable:
                end = float(t[b]) - period if b < len(t) else float(t_end)
                end = max(end, float(t[a]))
                search = float(t[a]) - lookback_s
                if previous is not None:
                    search = max(search, previous)
                spans.append(
                    TrialSpan(
                        axis,
                        float(k[a]),
                        float(t[a]),
                        end,
                        "gains",
                        source=source,
                        search_from_s=search if search < t[a] else None,
                        d_c=float(d[a]),
                    )
                )
            previous = float(t[a])
    spans.sort(key=lambda s: (s.start_s, AXES.index(s.axis)))
    return spans


# -- from spans to trials ----------------------------------------------------------------


def extract_trials(
    t: FloatArray,
    x: FloatArray,
    spans: Sequence[TrialSpan],
    *,
    xdot: FloatArray | None = None,
    valid: BoolArray | None = None,
    criteria: TrialCriteria | None = None,
) -> Detection:
    """Cut each span's free response out of the log's arrays, or say why not.

    Args:
        t: (N,) s from the log start.
        x: (N, 6) position errors, m (rad).
        spans: Where the trials are said to be.
        xdot: (N, 6) velocity errors or None.
        valid: (N,) False in gaps; NaN samples count as invalid too.
        criteria: Thresholds (defaults: :class:`TrialCriteria`).
    """
    crit = criteria or TrialCriteria()
    t = np.asarray(t, dtype=float)
    ok = np.ones(len(t), dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    trials: list[Trial] = []
    rejected: list[Rejection] = []
    unexcited: list[TrialSpan] = []
    for span in spans:
        col = AXES.index(span.axis)
        first = span.start_s if span.search_from_s is None else span.search_from_s
        i0, i_nom, i1 = (int(i) for i in np.searchsorted(t, [first, span.start_s, span.end_s]))
        pieces: list[tuple[TrialSpan, int, int]] = [(span, i0, i1)]
        y_own = x[i_nom:i1, col]
        if span.origin == "gains" and i1 - i_nom > 4 and np.all(np.isfinite(y_own)):
            # One gains span may hold several trials, told apart by their holds.
            sigma = noise_sigma(y_own)
            sub = split_holds(t[i_nom:i1], y_own, sigma=sigma, min_hold_s=crit.min_hold_s)
            if len(sub) > 1:
                pieces = [
                    (_sub_span(span, t, i_nom + a, i_nom + b), i_nom + a, i_nom + b) for a, b in sub
                ]
        for piece, a, b in pieces:
            nominal = max(a, int(np.searchsorted(t, piece.start_s)))
            outcome = _one_trial(t, x[:, col], xdot, col, ok, piece, a, b, crit, nominal)
            if isinstance(outcome, Trial):
                trials.append(outcome)
            elif outcome is None:
                unexcited.append(piece)
            else:
                rejected.append(outcome)
    return Detection(tuple(trials), tuple(rejected), tuple(unexcited))


def _one_trial(
    t: FloatArray,
    x: FloatArray,
    xdot: FloatArray | None,
    col: int,
    ok: BoolArray,
    span: TrialSpan,
    i0: int,
    i1: int,
    crit: TrialCriteria,
    nominal: int,
) -> Trial | Rejection | None:
    def reject(reason: str, detail: str) -> Rejection:
        return Rejection(span, reason, detail)

    if not np.isfinite(span.k) or span.k <= 0:
        return reject(NO_STIFFNESS, "no k in the event and no logged gains")
    if i1 - i0 < 4 or i1 - nominal < 4:
        return reject(TOO_SHORT, f"{max(i1 - nominal, 0)} samples in the span")
    ts, y = t[i0:i1], x[i0:i1]
    bad = ~ok[i0:i1] | ~np.isfinite(y)
    if bad.any():
        where = float(ts[np.flatnonzero(bad)[0]])
        return reject(GAP, f"{int(bad.sum())} invalid samples, first at t = {where:.3f} s")
    dt = np.diff(ts)
    med = float(np.median(dt))
    if np.any(dt > crit.gap_factor * med):
        j = int(np.argmax(dt))
        return reject(GAP, f"{dt[j]:.3f} s without samples at t = {ts[j]:.3f} s")
    sigma = noise_sigma(y)
    amp = float(np.max(np.abs(y[nominal - i0 :])))
    if amp <= crit.min_snr * sigma or amp == 0.0:
        if span.origin == "gains":
            return None
        return reject(NO_DECAY, f"no motion above the noise (peak {amp:.3g}, noise {sigma:.2g})")
    start = find_start(
        ts,
        y,
        sigma=sigma,
        nominal=nominal - i0,
        origin=span.origin,
        min_hold_s=crit.min_hold_s,
        damped=span.d_c > 0 and span.origin == "gains",
    )
    if start is None:
        return None
    r = start.sample
    free_t, free_y = _since(ts[r:], ts[r]), y[r:]
    n = len(free_y)
    duration = float(free_t[-1]) if n else 0.0
    if n < crit.min_samples or duration < crit.min_duration_s:
        return reject(TOO_SHORT, f"{duration:.3f} s ({n} samples) after the release")
    step = float(np.median(dt))
    if start.protocol == HOLD and r == 0 and start.t_release < ts[0] - 2.0 * step:
        return reject(
            CLIPPED,
            f"the release was {ts[0] - start.t_release:.3f} s before the span's first sample "
            f"(|x| = {abs(float(y[0])):.4g} there, moving, with no hold, jump or push before)",
        )
    run, value = _flat_run(free_y, 10.0 * sigma + 0.05 * amp)
    if run >= crit.saturation_run:
        return reject(SATURATED, f"{run} equal samples at x = {value:.4g}")
    q = max(n // 4, 1)
    early = float(np.sqrt(np.mean(free_y[:q] ** 2)))
    late = float(np.sqrt(np.mean(free_y[-q:] ** 2)))
    if early == 0.0 or late / early > crit.max_decay_ratio:
        return reject(
            NO_DECAY, f"RMS of the last quarter {late:.3g} vs {early:.3g} in the first quarter"
        )
    vel = None if xdot is None else np.asarray(xdot[i0 + r : i1, col], dtype=float)
    free_x = np.array(free_y, dtype=float)  # its own contiguous copy (y is a column)
    return Trial(span, float(ts[r]), free_t, free_x, vel, sigma, start.protocol)


def _since(ts: FloatArray, origin: float) -> FloatArray:
    """``ts - origin``, s, rounded to whole nanoseconds.

    Log stamps are integer nanoseconds. As seconds from the log's first message they carry
    float rounding (up to 2.8e-14 s at 300 s, 2.3e-13 s after an hour) that makes equal
    sample intervals differ in their last digits; rounded to the nanosecond, the times from
    the release are the exact stamp differences again, while the two times' rounding stays
    below 0.5 ns together (up to 48 days into a log). The times must be such stamps (every
    log format stores whole nanoseconds); times off that grid would be moved onto it.
    """
    return np.asarray(np.round((ts - origin) * 1e9) / 1e9)


def _flat_run(y: FloatArray, floor: float) -> tuple[int, float]:
    """Longest run of exactly equal consecutive samples with |y| above ``floor``, and its value.

    A free response is never constant away from equilibrium; a clipped sensor or a
    saturated actuator is.
    """
    high = np.abs(y) > floor
    same = np.concatenate([[False], (np.diff(y) == 0.0) & high[1:] & high[:-1]])
    if not same.any():
        return 1, 0.0
    edges = np.diff(np.concatenate([[0], same.astype(int), [0]]))
    starts = np.flatnonzero(edges == 1)
    lengths = np.flatnonzero(edges == -1) - starts
    i = int(np.argmax(lengths))
    return int(lengths[i]) + 1, float(y[starts[i]])


def _sub_span(span: TrialSpan, t: FloatArray, a: int, b: int) -> TrialSpan:
    end = float(t[b]) if b < len(t) else span.end_s
    return replace(span, start_s=float(t[a]), end_s=end, search_from_s=None)


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if np.isfinite(value) else None


def _same_id(a: Any, b: Any) -> bool:
    """Whether two events' trial numbers (or repetitions) agree; a missing one agrees."""
    return a is None or b is None or str(a) == str(b)


def _gain_over(
    gains: tuple[FloatArray, FloatArray],
    t0: float,
    t1: float,
    col: int,
    *,
    positive: bool = True,
) -> float | None:
    """The value of gains column ``col`` that holds longest over ``[t0, t1]`` (a gains topic
    at its own rate may log a change a little after the event that announced it)."""
    tg, values = gains
    if len(tg) == 0:
        return None
    i_first = max(int(np.searchsorted(tg, t0, side="right")) - 1, 0)
    i_last = max(int(np.searchsorted(tg, t1, side="left")), i_first + 1)
    edges = np.clip(np.append(tg[i_first + 1 : i_last], t1), t0, t1)
    starts = np.clip(tg[i_first:i_last], t0, t1)
    if tg[i_first] > t1:
        return None
    best = _longest_held(np.asarray(values[i_first:i_last, col], dtype=float), edges - starts)
    good = np.isfinite(best) and (best > 0 if positive else best >= 0)
    return best if good else None


def _longest_held(values: FloatArray, durations: FloatArray) -> float:
    """The value whose samples hold longest in all (``durations[i]`` s each); of several, the
    first to appear; NaN when there are none. Each NaN sample counts on its own."""
    if len(values) == 0:
        return float("nan")
    if np.isnan(values).any():  # (rare: every NaN its own value, as a dict keyed by them has)
        held: dict[float, float] = {}
        for value, dt in zip(values.tolist(), durations.tolist(), strict=True):
            held[value] = held.get(value, 0.0) + dt
        return max(held, key=lambda v: held[v])
    uniq, first, which = np.unique(values, return_index=True, return_inverse=True)
    totals = np.bincount(which.ravel(), weights=durations, minlength=len(uniq))  # sums in order
    tied = np.flatnonzero(totals == totals.max())
    return float(values[first[tied].min()])
