"""Extract signals from a log into arrays, reading the log once for all of them.

The message layout is found by duck typing (:mod:`impplan_cli.signals.messages`), so
standard types and custom messages (through a profile's ``field:`` path) go through the same
code. The arrays are those of :mod:`impplan_cli.signals.series`.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from impplan_cli.errors import SignalError
from impplan_cli.logs.reader import Log
from impplan_cli.signals.clock import ClockCounter
from impplan_cli.signals.messages import (
    HOLDERS,
    field_paths,
    has,
    header_stamp_ns,
    matching_transforms,
    member,
    members,
    message_type_name,
    pose_values,
    text_value,
    tf_frames_error,
    twist_values,
    vector_values,
)
from impplan_cli.signals.profile import KIND, TF_TYPES, TYPES_FOR_KIND, SignalSpec, TimeSource
from impplan_cli.signals.screen import Window, screen
from impplan_cli.signals.series import (
    ProgressCallback,
    Series,
    StampedPoses,
    StampedTexts,
    StampedTwists,
    StampedVectors,
    backwards_error,
    bad_sample_error,
)


def extract(
    log: Log,
    specs: Mapping[str, SignalSpec],
    *,
    time: TimeSource = "header",
    progress: ProgressCallback | None = None,
    held: Collection[str] = (),
    window: Window | None = None,
) -> dict[str, Series]:
    """Read every signal in ``specs`` (keys as in :data:`impplan_cli.signals.profile.SIGNAL_KEYS`).

    The log is read once; a topic that serves several signals (``/odom`` gives pose
    and twist) is decoded once per message. Signals named in ``held`` are only read by
    zero-order hold afterwards: they may come back as the first sample of each run of
    equal values (the same hold at every time; see :func:`fastpath.read_topics`).
    With a ``window`` (ns on the signals' clock), NaN, inf and unusable orientations are
    looked for only in the samples the window uses (:mod:`impplan_cli.signals.screen`).

    Raises:
        SignalError: Missing topic, wrong type, a field path that does not exist, NaN or
            inf values, timestamps that go backwards, or a signal with no samples.
    """
    check_types(log, specs)
    from impplan_cli.signals import fastpath

    fast = fastpath.extract_fast(log, specs, time=time, progress=progress, held=held, window=window)
    rest = {key: spec for key, spec in specs.items() if key not in fast}
    if not rest:
        return dict(fast)
    from impplan_cli.signals.tf_chain import ChainCollector, plan_chain

    collectors: dict[str, _Collector | ChainCollector] = {}
    for key, spec in rest.items():
        chain = plan_chain(log, spec) if spec.parent is not None else None
        collectors[key] = (
            _Collector(key, spec, time) if chain is None else ChainCollector(key, spec, time, chain)
        )
    by_topic: dict[str, list[_Collector | ChainCollector]] = {}
    for c in collectors.values():
        by_topic.setdefault(c.spec.topic, []).append(c)
    total = sum(log.topics[t].count for t in by_topic)
    done = 0
    for done, msg in enumerate(log.messages(list(by_topic)), start=1):
        obj = log.decode(msg.topic, msg.data)
        for c in by_topic[msg.topic]:
            c.add(obj, msg.t_ns, log)
        if progress is not None and done % 4096 == 0:
            progress(done, total)
    if progress is not None:
        progress(total, total)
    return {**fast, **{key: c.finish(log, window) for key, c in collectors.items()}}


WIDTHS = {"inertia": 6, "gains": 12}
"""Values per message of the vector signals: the inertia diagonal; k then d for six axes."""


def signal_width(key: str, spec: SignalSpec) -> int | None:
    """Values per message of signal ``key`` read by ``spec`` (the inertia's by its layout)."""
    if key == "inertia":
        from impplan_cli.signals.inertia import layout_width

        return layout_width(spec.layout)
    return WIDTHS.get(key)


def check_first_messages(log: Log, specs: Mapping[str, SignalSpec]) -> None:
    """Each signal can be read from its topic's first message: its ``field:`` path is there
    and leads to what the signal needs (and a vector has :data:`WIDTHS` values). For entries
    a command does not read, so that a mistake in a shared profile shows at once.

    Raises:
        SignalError: As reading the signal would.
    """
    for key, spec in specs.items():
        if spec.parent is not None or not log.topics[spec.topic].count:
            continue
        first = next(iter(log.messages([spec.topic])), None)
        if first is None:
            continue
        try:
            msg = log.decode(spec.topic, first.data)
        except SignalError:  # no definition: it cannot be checked, and this command needs none
            continue
        collector = _Collector(key, spec, "log")
        collector.add(msg, first.t_ns, log)
        width = signal_width(key, spec)
        if width is not None and collector.values and len(collector.values[0]) != width:
            raise SignalError(
                f"the {key} signal on {spec.topic} has {len(collector.values[0])} values per "
                f"message, not {width}",
                path=log.path,
                hint="give a field: path to its values in the profile"
                if spec.field is None
                else "check the entry's field: path",
            )


def check_types(log: Log, specs: Mapping[str, SignalSpec]) -> None:
    """Every topic of ``specs`` is in the log, with a type its signal can be read from.

    Raises:
        SignalError: A missing topic (the log's topics listed) or a wrong type.
    """
    log.check_topics([s.topic for s in specs.values()])
    for key, spec in specs.items():
        _check_type(log, key, spec)


def _check_type(log: Log, key: str, spec: SignalSpec) -> None:
    msgtype = log.topics[spec.topic].msgtype
    kind = KIND[key]
    if (
        spec.field is None
        and msgtype not in TYPES_FOR_KIND[kind]
        and log.topics[spec.topic].encoding != "json"
    ):
        wanted = ", ".join(sorted(TYPES_FOR_KIND[kind]))
        hint = f"expected one of {wanted}, or give a field: path in the profile"
        if kind in ("pose", "twist") and (paths := (field_paths(log, spec.topic) or {}).get(kind)):
            hint = (
                f"its messages hold a {kind} at field {', '.join(paths[:3])}: give "
                f"--signal {key}={spec.topic}:{paths[0]}, or field: {paths[0]} in the profile"
            )
        raise SignalError(
            f"topic {spec.topic} has the wrong type for the {key} signal",
            value=msgtype,
            path=log.path,
            hint=hint,
        )
    if msgtype not in TF_TYPES and (spec.parent is not None or spec.child is not None):
        raise SignalError(
            f"parent: and child: apply to tf topics only, and {spec.topic} is not one",
            value=msgtype,
            path=log.path,
            hint=f"leave parent: and child: out of the {key} entry, or give a tf topic",
        )
    if msgtype in TF_TYPES and (spec.parent is None or spec.child is None):
        raise tf_frames_error(
            log, key, spec.topic, f"the {key} signal on {spec.topic} needs parent and child frames"
        )


class _Collector:
    """Accumulates one signal's samples while the log is read."""

    def __init__(self, key: str, spec: SignalSpec, time: TimeSource) -> None:
        self.key = key
        self.spec = spec
        self.kind = KIND[key]
        self.time = time
        self.t_ns: list[int] = []
        self.values: list[Sequence[float]] = []
        self.texts: list[str] = []
        self.pairs: set[tuple[str, str]] = set()  # the tf topic's parent -> child pairs seen
        self.clock = ClockCounter()

    def add(self, msg: Any, log_t_ns: int, log: Log) -> None:
        items: Iterable[Any] = [msg]
        if self.spec.parent is not None:
            items = matching_transforms(msg, self.spec.parent, self.spec.child, self.pairs)
        for item in items:
            self._add_one(item, log_t_ns, log)

    def _add_one(self, msg: Any, log_t_ns: int, log: Log) -> None:
        target = msg
        if self.spec.field:
            target = _resolve(msg, self.spec.field, self, log)
        t_ns = log_t_ns
        stamp = None
        if self.time == "header":
            stamp = header_stamp_ns(target) if self.spec.field else None
            stamp = stamp if stamp is not None else header_stamp_ns(msg)
        if stamp:
            t_ns = stamp
        self.clock.add_one(log_t_ns, stamp)
        try:
            if self.kind == "pose":
                self.values.append(pose_values(target))
            elif self.kind == "twist":
                self.values.append(twist_values(target))
            elif self.kind == "vector":
                self.values.append(vector_values(target))
            else:
                self.texts.append(text_value(target))
        except (AttributeError, KeyError, TypeError, ValueError):
            what = message_type_name(target)
            where = f"field {self.spec.field} is a {what}" if self.spec.field else f"a {what}"
            raise SignalError(
                f"messages on {self.spec.topic} have no {self.kind} for the {self.key} signal",
                value=f"{where}, which holds none",
                path=log.path,
                hint=f"give a field: path to a {HOLDERS[self.kind]} in it",
            ) from None
        self.t_ns.append(t_ns)

    def finish(self, log: Log, window: Window | None = None) -> Series:
        t_ns = np.asarray(self.t_ns, dtype=np.int64)
        if len(t_ns) == 0 and self.spec.parent is not None:
            pairs = sorted(self.pairs)
            shown = ", ".join(f"{p} -> {c}" for p, c in pairs[:8]) + (
                " ..." if len(pairs) > 8 else ""
            )
            raise SignalError(
                f"no transform {self.spec.parent} -> {self.spec.child} for the {self.key} signal "
                f"on {self.spec.topic}",
                value=f"it holds {shown}" if pairs else "it holds no transforms",
                path=log.path,
                hint=f"give one of its pairs in the profile, or as --signal {self.key}="
                f"{self.spec.topic}@PARENT,CHILD (or two frames a path of its pairs joins, "
                "within its first 2000 messages and its tf_static)",
            )
        if len(t_ns) == 0:
            raise SignalError(
                f"no samples for the {self.key} signal on {self.spec.topic}",
                path=log.path,
                hint="check the topic",
            )
        if len(t_ns) > 1 and np.any(np.diff(t_ns) < 0):
            mixed = ""
            counted = self.clock.clock()
            if counted.on_receive and counted.offset_ns is not None:
                mixed = (
                    f" ({counted.on_receive} of its messages have no header stamp and take their "
                    "receive time, another clock than the stamps')"
                )
            raise backwards_error(f"{self.spec.topic}{mixed}", t_ns, log)
        clock = self.clock.clock()
        if self.kind == "text":
            return StampedTexts(t_ns, tuple(self.texts), clock)
        lengths = {len(v) for v in self.values}
        if len(lengths) != 1:
            raise SignalError(
                f"messages on {self.spec.topic} change length",
                value=sorted(lengths),
                path=log.path,
            )
        screened = screen(self.kind, t_ns, np.asarray(self.values, dtype=np.float64), window)
        if screened.bad_row is not None:
            raise bad_sample_error(self.key, self.spec.topic, screened, t_ns, log)
        values, skipped = screened.values, screened.skipped
        if self.kind == "pose":
            return StampedPoses(t_ns, values[:, :3], values[:, 3:], skipped, clock)
        if self.kind == "twist":
            frame = self.spec.frame or "world"
            return StampedTwists(t_ns, values[:, :3], values[:, 3:], frame, skipped, clock)
        return StampedVectors(t_ns, values, skipped, clock)


def _resolve(msg: Any, path: str, collector: _Collector, log: Log) -> Any:
    obj = msg
    for part in path.split("."):
        name, _, index = part.partition("[")
        where = obj
        try:
            obj = member(obj, name) if name else obj
            if index:
                obj = obj[int(index.rstrip("]"))]
        except (AttributeError, KeyError, IndexError, ValueError, TypeError):
            names = members(where) if not (index and has(where, name)) else []
            there = f"; the fields there are {', '.join(names)}" if names else ""
            raise SignalError(
                f"field {path} not found in messages on {collector.spec.topic}",
                value=part,
                path=log.path,
                hint="check the field: path in the profile (dotted names, [i] for arrays)" + there,
            ) from None
    return obj
