"""Load a log's tracking errors and companion signals into arrays: :func:`load_tracking`.

This is the common input of ``errors``, ``identify``, ``plan`` and ``replay``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.tracking.errors import ERROR_FRAMES, ErrorFrame, ErrorSeries
from impplan_cli.errors import ConfigError, SignalError
from impplan_cli.logs.reader import Log, open_log
from impplan_cli.logs.recover import Recovery
from impplan_cli.signals.align import Gap, align, same_times_offset, seconds
from impplan_cli.signals.extract import (
    WIDTHS,
    check_first_messages,
    check_types,
    extract,
    signal_width,
)
from impplan_cli.signals.messages import EventPatterns, parse_event
from impplan_cli.signals.not_whole import read_not_whole
from impplan_cli.signals.profile import (
    TRACKING_KEYS,
    Profile,
    SignalSpec,
    detect_profile,
    load_profile,
)
from impplan_cli.signals.screen import Window
from impplan_cli.signals.series import (
    ProgressCallback,
    StampedPoses,
    StampedTexts,
    StampedTwists,
    StampedVectors,
)

FloatArray = NDArray[np.float64]

EXTRA_KEYS = ("inertia", "gains", "events", "truth")


@dataclass(frozen=True)
class VectorSeries:
    """A vector signal: ``t`` (M,) s from the log start, ``values`` (M, K)."""

    t: FloatArray
    values: FloatArray

    def hold(self, t: FloatArray) -> FloatArray:
        """Values at times ``t`` by zero-order hold (the last sample at or before ``t``)."""
        same = same_times_offset(self.t, np.asarray(t, np.float64))
        if same is not None:  # sampled at the very times asked for: the rows themselves
            return self.values[same : same + len(t)]
        idx = np.searchsorted(self.t, t, side="right") - 1
        return take_rows(self.values, np.clip(idx, 0, len(self.t) - 1))


def take_rows(values: NDArray[Any], idx: NDArray[np.intp]) -> NDArray[Any]:
    """``values[idx]``, as a view (no copy) when ``idx`` is one run of consecutive rows or
    ``values`` repeats one row."""
    n = len(idx)
    if values.ndim and len(values) and (values.strides[0] == 0 or len(values) == 1):
        return np.broadcast_to(values[0], (n, *values.shape[1:]))
    if n and int(idx[-1]) - int(idx[0]) == n - 1 and np.all(idx[1:] - idx[:-1] == 1):
        return values[int(idx[0]) : int(idx[0]) + n]
    return values[idx]


@dataclass(frozen=True)
class Event:
    """An event: ``t`` s from the log start, its ``text``, and ``data`` when the text is JSON."""

    t: float
    text: str
    data: dict[str, Any] | None

    @property
    def label(self) -> str:
        """A short label: its ``kind``, ``name`` or ``event``, with its axis; else the start of
        its text."""
        data = self.data or {}
        name = data.get("kind") or data.get("name") or data.get("event")
        label = str(name) if name is not None else self.text.strip()[:40]
        if isinstance(axis := data.get("axis"), str):
            label += f" ({axis})"
        return label

    @property
    def span_s(self) -> float:
        """How long it lasts, s (its ``duration_s``; 0 for an instant)."""
        value = (self.data or {}).get("duration_s")
        if isinstance(value, bool) or not isinstance(value, int | float):
            return 0.0
        return float(value) if math.isfinite(value) and value > 0 else 0.0


@dataclass(frozen=True)
class TrackingData:
    """A log's tracking errors on one time base, with its gains, inertia and events.

    Attributes:
        path: The log.
        t0_ns: Time origin: the log's first message, integer ns since the epoch.
        t: (N,) s from ``t0_ns``.
        errors: The errors on ``t``, computed when first asked for (:attr:`x`, :attr:`xdot`;
            their maxima alone need not keep them).
        valid: (N,) False inside gaps of any stream.
        gains: Logged gains (12 columns: k then d) or None.
        inertia: Logged task-space inertia diagonal (6 columns) or None.
        events: Events in time order.
        truth: The simulator's ground truth, when the log has it.
        source: Which topics served which signal, how they were chosen, and the frame.
        gaps: Gaps found in the streams.
        recovered: What was read of a log that is not whole (:attr:`Log.recovered`).
        position: (N, 3) measured position on ``t``, world frame, m, when asked for
            (``load_tracking(keep_position=True)``), else None.
    """

    path: Path
    t0_ns: int
    t: FloatArray
    errors: ErrorSeries
    valid: NDArray[np.bool_]
    gains: VectorSeries | None = None
    inertia: VectorSeries | None = None
    events: tuple[Event, ...] = ()
    truth: dict[str, Any] | None = None
    source: dict[str, Any] = field(default_factory=dict)
    gaps: tuple[Gap, ...] = ()
    recovered: tuple[Recovery, ...] = ()
    position: FloatArray | None = None

    @property
    def x(self) -> FloatArray:
        """(N, 6) errors x y z (m), roll pitch yaw (rad)."""
        return self.errors.x

    @property
    def xdot(self) -> FloatArray:
        """(N, 6) velocity errors (m/s, rad/s)."""
        return self.errors.xdot


def resolve_profile(
    log: Log,
    profile: Profile | str | Path | None,
    *,
    overrides: Sequence[tuple[str, SignalSpec]] = (),
    needed: tuple[str, ...] = (),
) -> Profile:
    """The given profile (or file) with option overrides, completed by detection."""
    if profile is None:
        base = Profile()
    elif isinstance(profile, Profile):
        base = profile
    else:
        base = load_profile(profile)
    seen: set[str] = set()
    for key, spec in overrides:
        if key in seen:
            raise ConfigError(
                f"--signal {key} is given twice", hint="give each signal once on the command line"
            )
        seen.add(key)
        base = base.with_signal(key, spec)
    return detect_profile(log, base, needed=needed)


def load_tracking(
    log_path: str | Path,
    *,
    profile: Profile | str | Path | None = None,
    overrides: Sequence[tuple[str, SignalSpec]] = (),
    start_s: float | None = None,
    end_s: float | None = None,
    frame: ErrorFrame = "world",
    extras: Sequence[str] = EXTRA_KEYS,
    distro: str = "humble",
    msg_dirs: Sequence[str | Path] = (),
    progress: ProgressCallback | None = None,
    held: Sequence[str] = (),
    optional: Sequence[str] = (),
    strict: bool = False,
    keep_position: bool = False,
) -> TrackingData:
    """Read a log once and compute its tracking errors on the measured pose's time base.

    Args:
        log_path: The log (any format :func:`impplan_cli.logs.reader.open_log` reads).
        profile: A :class:`Profile`, a profile YAML path, or None to detect standard types.
        overrides: ``(key, spec)`` pairs that replace single profile entries.
        start_s, end_s: Window, s from the log's first message.
        frame: ``world``, ``base`` or ``heading`` (see :mod:`impplan_cli.core.tracking.errors`).
        extras: Which of inertia, gains, events, truth to read when the log has them.
        distro, msg_dirs: Type definitions for bags without stored definitions or custom types.
        progress: ``callback(done, total)`` in messages.
        held: Extras the caller only reads by :meth:`Series.hold` (gains, inertia): they may
            hold just the first sample of each run of equal values, which is much less to
            keep for a signal that rarely changes.
        optional: Extras the caller can do without (a replay given the logged gains): a
            profile's entry for one whose topic the log lacks is noted, as for an entry the
            command does not read, instead of being an error.
        strict: Refuse a log that is not whole (see :func:`impplan_cli.logs.reader.open_log`).
        keep_position: Keep the measured world position (:attr:`TrackingData.position`),
            where a contact's surface is fixed while the reference moves.

    Raises:
        LogError, SignalError, ConfigError: Bad log, missing or bad signals, empty window.
    """
    if frame not in ERROR_FRAMES:
        raise ConfigError("the errors' frame must be world, base or heading", value=frame)
    check_window(start_s, end_s)
    with open_log(log_path, distro=distro, msg_dirs=msg_dirs, strict=strict) as log:
        prof = resolve_profile(
            log, profile, overrides=overrides, needed=("measured.pose", "reference.pose")
        )
        _check_distinct(log, prof)
        keys = [k for k in TRACKING_KEYS if prof.get(k) is not None]
        # Extras named by a profile or option are read (and their problems reported); detected
        # ones only when their topic has messages.
        keys += [
            k
            for k in extras
            if _wanted(log, prof.get(k)) and not (k in optional and _absent(log, prof.get(k)))
        ]
        specs = {k: spec for k in keys if (spec := prof.get(k)) is not None}
        # Entries a profile or option names are checked even where this command does not read
        # them: a wrong type in a shared profile shows now, not in the next command. A topic this
        # log lacks is only noted (one robot profile serves its walking and its identification
        # logs, which record different topics).
        named = {
            k: spec
            for k in EXTRA_KEYS
            if k not in specs and (spec := prof.get(k)) is not None and spec.derived != "detected"
        }
        absent = {k: spec for k, spec in named.items() if _absent(log, spec)}
        present = {k: spec for k, spec in named.items() if k not in absent}
        check_types(log, present)
        check_first_messages(log, present)
        t0_ns = log.start_ns
        window = _window_ns(t0_ns, start_s, end_s)
        series = extract(log, specs, time=prof.time, progress=progress, held=held, window=window)
        clocks = clock_notes(log, specs, series)
        for key in WIDTHS:
            got = series.get(key)  # one the command can do without is not checked
            width = signal_width(key, specs[key]) if key in specs else None
            if (
                key not in optional
                and isinstance(got, StampedVectors)
                and got.values.shape[1] != width
            ):
                raise SignalError(
                    f"the {key} signal on {specs[key].topic} has {got.values.shape[1]} values per "
                    f"message, not {width}",
                    path=log.path,
                    hint="check the entry's field: path"
                    if specs[key].field
                    else f"give the topic and a field: path to its values (--signal {key}="
                    "TOPIC:FIELD or a profile)",
                )
        metadata = log.metadata
        path = log.path
        recovered = tuple(log.recovered)
    read_not_whole(path, recovered)
    meas_pose = series["measured.pose"]
    ref_pose = series["reference.pose"]
    assert isinstance(meas_pose, StampedPoses)
    assert isinstance(ref_pose, StampedPoses)
    meas_twist = series.get("measured.twist")
    ref_twist = series.get("reference.twist")
    assert meas_twist is None or isinstance(meas_twist, StampedTwists)
    assert ref_twist is None or isinstance(ref_twist, StampedTwists)
    aligned = align(t0_ns, meas_pose, ref_pose, meas_twist, ref_twist, start_s=start_s, end_s=end_s)
    if len(aligned.t) == 0:
        raise SignalError(
            "empty window: no measured pose samples overlap the reference in it",
            value=_window_text(start_s, end_s),
            path=path,
            hint="choose a window inside the log (see `impplan inspect`)",
        )
    errors = ErrorSeries(
        (
            aligned.p_meas,
            aligned.q_meas,
            aligned.p_ref,
            aligned.q_ref,
            aligned.v_meas,
            aligned.w_meas,
            aligned.v_ref,
            aligned.w_ref,
        ),
        frame=frame,
    )
    source: dict[str, Any] = {key: specs[key].describe() for key in keys}
    for key, got in series.items():
        if skipped := getattr(got, "skipped", 0):
            source[key]["skipped_outside_window"] = skipped
        if via := getattr(got, "via", None):
            source[key]["via"] = via
    for key, count in aligned.repeated.items():
        source[key]["repeated_stamps"] = count
    for key in aligned.derived:
        source[key] = {"derived": "differentiated from " + key.split(".")[0] + ".pose"}
    for key, spec in absent.items():
        source[key] = {**spec.describe(), "not_in_log": True}
    source["time"] = prof.time
    source["frame"] = frame
    if clocks:
        source["clock"] = clocks
    return TrackingData(
        path=path,
        t0_ns=t0_ns,
        t=aligned.t,
        errors=errors,
        valid=aligned.valid,
        gains=_vectors(series.get("gains"), t0_ns),
        inertia=_vectors(series.get("inertia"), t0_ns),
        events=_events(series.get("events"), t0_ns, prof.event_patterns),
        truth=_truth(metadata, series.get("truth")),
        source=source,
        gaps=aligned.gaps,
        recovered=recovered,
        position=aligned.p_meas if keep_position else None,
    )


def _check_distinct(log: Log, prof: Profile) -> None:
    """The measured and the reference pose are not one signal (the errors would be zero)."""
    meas, ref = prof.get("measured.pose"), prof.get("reference.pose")
    if meas is None or ref is None:
        return

    def key(spec: SignalSpec) -> tuple[str, str | None, str | None, str | None]:
        def bare(frame: str | None) -> str | None:  # tf frames match without a leading slash
            return None if frame is None else frame.strip().lstrip("/")

        return (spec.topic, spec.field, bare(spec.parent), bare(spec.child))

    if key(meas) == key(ref):
        where = meas.topic + (f":{meas.field}" if meas.field else "")
        raise ConfigError(
            "the measured and the reference pose are the same signal, so every error is zero",
            value=where,
            path=log.path,
            hint="give the reference with --signal reference.pose=TOPIC or a profile",
        )


def source_notes(source: Mapping[str, Any]) -> list[str]:
    """Notes on the signals: clocks that do not agree (:func:`clock_notes`), and the profile
    entries whose topics the log lacks (entries the command did not need: a needed one is an
    error)."""
    clocks = source.get("clock")
    return [str(note) for note in (clocks if isinstance(clocks, list) else [])] + [
        f"the profile's {key} entry names {spec.get('topic')}, which this log does not have "
        "(not needed here)"
        for key, spec in source.items()
        if isinstance(spec, dict) and spec.get("not_in_log")
    ]


LATENCY_NS = 1_000_000
"""Header stamps this far (ns) from the receive times are a latency worth a note when other
signals of the comparison are on receive times."""

FAR_NS = 60_000_000_000
"""Header stamps this far (ns) from the receive times are on another clock (a simulation's)."""


def clock_notes(log: Log, specs: Mapping[str, SignalSpec], series: Mapping[str, Any]) -> list[str]:
    """Notes on the clocks of the tracking signals: some on header stamps and some on receive
    times, a latency apart (the latency then shows as tracking error); or header stamps on
    another clock than the log's (a simulation's), which puts every time far off.

    Raises:
        SignalError: Signals on receive times beside header stamps on another clock: the
            errors would compare samples seconds or years apart.
    """
    clocks = {
        key: clock
        for key in TRACKING_KEYS
        if (clock := getattr(series.get(key), "clock", None)) is not None and clock.samples
    }
    # A signal is on the clock most of its samples take: a few messages without a stamp do not
    # move a signal to receive times (stamps going backwards would show those).
    receive = {k: c for k, c in clocks.items() if 2 * c.on_receive > c.samples}
    stamped = {k: c for k, c in clocks.items() if c.offset_ns is not None and k not in receive}
    if not stamped:
        return []
    key, worst = max(stamped.items(), key=lambda kc: abs(kc[1].offset_ns or 0))
    offset = worst.offset_ns or 0
    span = abs(offset) / 1e9
    lead = f"{span:.0f} s" if span >= 1000 else f"{span:.3g} s"
    lead += " before" if offset < 0 else " after"
    topic = specs[key].topic
    if receive:
        r_key, r_clock = next(iter(receive.items()))
        r_topic = specs[r_key].topic
        share = (
            "all of its samples"
            if r_clock.on_receive == r_clock.samples
            else f"{r_clock.on_receive} of its {r_clock.samples} samples"
        )
        mixed = (
            f"{r_key} on {r_topic} takes the receive times ({share} have no header stamp), "
            f"while {key} on {topic} takes header stamps {lead} them"
        )
        if abs(offset) > FAR_NS:
            raise SignalError(
                f"the tracking signals are on two clocks: {mixed}",
                path=log.path,
                hint="use --time log (receive times for every signal), or `time: log` in the "
                "profile",
            )
        if abs(offset) > LATENCY_NS:
            return [
                f"{mixed}: that latency shows as tracking error (use --time log, or stamp every "
                "message)"
            ]
        return []
    if abs(offset) > FAR_NS:
        return [
            f"the header stamps of {key} on {topic} are {lead} the log's receive times (a "
            "simulation clock?): times count from the log's first message, so t, the peaks' "
            "times and --start/--end are that far off (use --time log to count on receive times)"
        ]
    return []


def _window_text(start_s: float | None, end_s: float | None) -> str:
    """The window as given on the command line (``--start 5.0``), or ``the whole log``."""
    given = [
        f"{flag} {v:g}" for flag, v in (("--start", start_s), ("--end", end_s)) if v is not None
    ]
    return " ".join(given) or "the whole log"


@dataclass(frozen=True)
class Companions:
    """A log's inertia, gains and events alone (what ``plan`` reads of a log; no poses).

    Attributes:
        path: The log.
        t0_ns: Time origin: the log's first message, integer ns since the epoch.
        inertia, gains: As in :class:`TrackingData`, or None.
        events: Events in time order.
        source: Which topics served which signal.
        recovered: What was read of a log that is not whole.
    """

    path: Path
    t0_ns: int
    inertia: VectorSeries | None
    gains: VectorSeries | None
    events: tuple[Event, ...]
    source: dict[str, Any]
    recovered: tuple[Recovery, ...] = ()


def load_companions(
    log_path: str | Path,
    *,
    keys: Sequence[str] = ("inertia", "gains", "events"),
    profile: Profile | str | Path | None = None,
    overrides: Sequence[tuple[str, SignalSpec]] = (),
    distro: str = "humble",
    msg_dirs: Sequence[str | Path] = (),
    progress: ProgressCallback | None = None,
    strict: bool = False,
    optional: Sequence[str] = (),
) -> Companions:
    """Read only ``keys`` of inertia, gains and events from a log (its poses need not exist).

    ``optional`` are keys the caller can do without (the events of an inertia log, which
    ``plan`` reads only for bounds events): a profile's entry for one whose topic the log lacks
    is not read, and is marked ``not_in_log`` in :attr:`Companions.source`
    (:func:`source_notes` words it), as :func:`load_tracking` does.

    Raises:
        LogError, SignalError, ConfigError: Bad log or bad signals.
    """
    with open_log(log_path, distro=distro, msg_dirs=msg_dirs, strict=strict) as log:
        prof = resolve_profile(log, profile, overrides=overrides)
        absent = {k: spec for k in optional if k in keys and _absent(log, spec := prof.get(k))}
        specs = {
            k: spec
            for k in keys
            if k not in absent and _wanted(log, spec := prof.get(k)) and spec is not None
        }
        series = extract(log, specs, time=prof.time, progress=progress) if specs else {}
        t0_ns, path, recovered = log.start_ns, log.path, tuple(log.recovered)
    read_not_whole(path, recovered)
    source: dict[str, Any] = {key: spec.describe() for key, spec in specs.items()}
    for key, spec in absent.items():
        assert spec is not None  # _absent holds only for an entry
        source[key] = {**spec.describe(), "not_in_log": True}
    return Companions(
        path=path,
        t0_ns=t0_ns,
        inertia=_vectors(series.get("inertia"), t0_ns),
        gains=_vectors(series.get("gains"), t0_ns),
        events=_events(series.get("events"), t0_ns, prof.event_patterns),
        source=source,
        recovered=recovered,
    )


def recovered_json(path: Path, recovered: Sequence[Recovery]) -> list[dict[str, Any]]:
    """The JSON outputs' ``recovered`` entries of one log: what was read of it, where it
    was not whole (an empty list for a whole log)."""
    return [{"log": str(path), **r.to_json()} for r in recovered]


MAX_WINDOW_S = 1e9
"""The largest ``--start``/``--end`` magnitude, s (31 years: beyond it a time in ns overflows)."""


def check_window(start_s: float | None, end_s: float | None) -> None:
    """Raise ConfigError unless ``--end`` is after ``--start`` (where both are given) and both
    are within :data:`MAX_WINDOW_S` of the log's start."""
    for name, value in (("--start", start_s), ("--end", end_s)):
        if value is not None and not (math.isfinite(value) and abs(value) <= MAX_WINDOW_S):
            raise ConfigError(
                f"{name} is beyond any log's length",
                value=f"{value:g} s",
                hint="give seconds from the log's first message (see `impplan inspect`)",
            )
    if start_s is not None and end_s is not None and end_s <= start_s:
        raise ConfigError("--end must be after --start", value=f"{start_s} .. {end_s}")


def _window_ns(t0_ns: int, start_s: float | None, end_s: float | None) -> Window | None:
    """The window in integer ns (rounded outwards), or None for the whole log."""
    if start_s is None and end_s is None:
        return None
    lo = None if start_s is None else t0_ns + math.floor(start_s * 1e9)
    hi = None if end_s is None else t0_ns + math.ceil(end_s * 1e9)
    return lo, hi


def _absent(log: Log, spec: SignalSpec | None) -> bool:
    """A profile's entry whose topic the log lacks (a --signal's never is: it is an error)."""
    return spec is not None and spec.derived == "profile" and spec.topic not in log.topics


def _wanted(log: Log, spec: SignalSpec | None) -> bool:
    if spec is None:
        return False
    if spec.derived != "detected":
        return True
    info = log.topics.get(spec.topic)
    return info is not None and info.count > 0


def _vectors(series: object, t0_ns: int) -> VectorSeries | None:
    if series is None:
        return None
    assert isinstance(series, StampedVectors)
    return VectorSeries(seconds(series.t_ns, t0_ns), series.values)


def _events(series: object, t0_ns: int, patterns: EventPatterns | None = None) -> tuple[Event, ...]:
    if series is None:
        return ()
    assert isinstance(series, StampedTexts)
    t = seconds(series.t_ns, t0_ns)
    return tuple(
        Event(float(ti), text, parse_event(text, patterns))
        for ti, text in zip(t, series.texts, strict=True)
    )


def _truth(metadata: dict[str, dict[str, str]], series: object) -> dict[str, Any] | None:
    text = metadata.get("impplan_truth", {}).get("json")
    if text is None and isinstance(series, StampedTexts) and series.texts:
        text = series.texts[0]
    if text is None:
        return None
    try:
        data = json.loads(text)
    except ValueError:
        return None
    return data if isinstance(data, dict) else None
