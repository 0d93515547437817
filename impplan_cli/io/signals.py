"""Extract signals from a log into arrays, reading the log once for all of them.

The message layout is found by duck typing, so standard types and custom
messages (through a profile's ``field:`` path) go through the same code: a pose
is anything with ``position`` and ``orientation`` (or ``translation`` and
``rotation``), reached through ``pose`` or ``transform`` members; a twist
anything with ``linear`` and ``angular``; a vector anything with ``data`` or a
sequence of numbers.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.errors import SignalError
from impplan_cli.io.clock import Clock, ClockCounter
from impplan_cli.io.profile import KIND, TF_TYPES, TYPES_FOR_KIND, SignalSpec, TimeSource
from impplan_cli.io.reader import Log
from impplan_cli.io.screen import Window, screen
from impplan_cli.io.writers import normalize_msgtype

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class StampedPoses:
    """Poses: ``t_ns`` (N,) int64; ``position`` (N, 3) m; ``quat`` (N, 4) x, y, z, w;
    ``skipped``: unusable samples outside the window that were replaced (:mod:`screen`);
    ``clock``: which clock the times come from; ``via``: the tf path a transform that is
    not one stored pair was composed along (:mod:`impplan_cli.io.tf_chain`)."""

    t_ns: IntArray
    position: FloatArray
    quat: FloatArray
    skipped: int = 0
    clock: Clock | None = None
    via: str | None = None


@dataclass(frozen=True)
class StampedTwists:
    """Twists: ``t_ns`` (N,); ``linear`` (N, 3) m/s; ``angular`` (N, 3) rad/s; ``frame``;
    ``skipped`` and ``clock`` as for :class:`StampedPoses`."""

    t_ns: IntArray
    linear: FloatArray
    angular: FloatArray
    frame: str
    skipped: int = 0
    clock: Clock | None = None


@dataclass(frozen=True)
class StampedVectors:
    """Vectors: ``t_ns`` (N,), ``values`` (N, K); ``skipped`` and ``clock`` as for
    :class:`StampedPoses`."""

    t_ns: IntArray
    values: FloatArray
    skipped: int = 0
    clock: Clock | None = None


@dataclass(frozen=True)
class StampedTexts:
    """Strings: ``t_ns`` (N,), ``texts`` (N,); ``clock`` as for :class:`StampedPoses`."""

    t_ns: IntArray
    texts: tuple[str, ...]
    clock: Clock | None = None


Series = StampedPoses | StampedTwists | StampedVectors | StampedTexts
ProgressCallback = Callable[[int, int], None]


def extract(
    log: Log,
    specs: Mapping[str, SignalSpec],
    *,
    time: TimeSource = "header",
    progress: ProgressCallback | None = None,
    held: Collection[str] = (),
    window: Window | None = None,
) -> dict[str, Series]:
    """Read every signal in ``specs`` (keys as in :data:`impplan_cli.io.profile.SIGNAL_KEYS`).

    The log is read once; a topic that serves several signals (``/odom`` gives pose
    and twist) is decoded once per message. Signals named in ``held`` are only read by
    zero-order hold afterwards: they may come back as the first sample of each run of
    equal values (the same hold at every time; see :func:`fastpath.read_topics`).
    With a ``window`` (ns on the signals' clock), NaN, inf and unusable orientations are
    looked for only in the samples the window uses (:mod:`impplan_cli.io.screen`).

    Raises:
        SignalError: Missing topic, wrong type, a field path that does not exist, NaN or
            inf values, timestamps that go backwards, or a signal with no samples.
    """
    check_types(log, specs)
    from impplan_cli.io import fastpath

    fast = fastpath.extract_fast(log, specs, time=time, progress=progress, held=held, window=window)
    rest = {key: spec for key, spec in specs.items() if key not in fast}
    if not rest:
        return dict(fast)
    from impplan_cli.io.tf_chain import ChainCollector, plan_chain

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
        width = WIDTHS.get(key)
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
            items = _matching_transforms(msg, self.spec.parent, self.spec.child, self.pairs)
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
                hint=f"give a field: path to a {_HOLDERS[self.kind]} in it",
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


def backwards_error(where: str, t_ns: IntArray, log: Log) -> SignalError:
    """Stamps that go backwards in ``where``: the first pair, in s from the log's start."""
    i = int(np.argmax(np.diff(t_ns) < 0))
    a, b = ((int(t_ns[j]) - log.start_ns) / 1e9 for j in (i, i + 1))
    return SignalError(
        f"timestamps go backwards on {where}",
        value=f"t = {a:.6f} s then {b:.6f} s",
        path=log.path,
        hint="use --time log (or `time: log` in the profile) to time messages by their "
        "receive times",
    )


def bad_sample_error(key: str, topic: str, screened: Any, t_ns: IntArray, log: Log) -> SignalError:
    """A signal's first unusable sample (NaN, inf, a zero-norm orientation), with its time."""
    return SignalError(
        f"{screened.bad_what} in the {key} signal on {topic}",
        value=_when(int(t_ns[screened.bad_row]), log.start_ns),
        path=log.path,
        hint=_REPAIR,
    )


def _when(t_ns: int, start_ns: int) -> str:
    """A sample's time as ``--start/--end`` take it (s from the log's first message), and in ns."""
    return f"at t = {(t_ns - start_ns) / 1e9:.6f} s ({t_ns} ns)"


_REPAIR = "drop or repair those messages, or choose a window that avoids them (--start/--end)"


# -- duck typing ---------------------------------------------------------------------------


def member(obj: Any, name: str) -> Any:
    """``obj.name`` or ``obj[name]``; raises AttributeError when absent."""
    if isinstance(obj, Mapping):
        if name in obj:
            return obj[name]
        raise AttributeError(name)
    return getattr(obj, name)


def has(obj: Any, name: str) -> bool:
    """Whether ``obj`` has member ``name``."""
    if isinstance(obj, Mapping):
        return name in obj
    return hasattr(obj, name)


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


def members(obj: Any) -> list[str]:
    """The member names of a decoded message (rosbags' dataclasses, mcap's ROS 1 classes,
    JSON objects), in definition order; empty for anything else."""
    import dataclasses

    if isinstance(obj, Mapping):
        return [str(k) for k in obj]
    if dataclasses.is_dataclass(obj):
        return [f.name for f in dataclasses.fields(obj) if not f.name.startswith("_")]
    slots = getattr(type(obj), "__slots__", None)
    if isinstance(slots, (list, tuple)):
        return [str(n) for n in slots if not str(n).startswith("_")]
    return []


def header_stamp_ns(msg: Any) -> int | None:
    """The header stamp of ``msg`` in integer nanoseconds, or None when it has no header."""
    if not has(msg, "header"):
        return None
    stamp = member(member(msg, "header"), "stamp")
    return stamp_ns(stamp)


def stamp_ns(stamp: Any) -> int:
    """A ROS time (``sec``/``nanosec``, ROS 1 ``secs``/``nsecs``) in integer nanoseconds."""
    if has(stamp, "sec"):
        return int(member(stamp, "sec")) * 1_000_000_000 + int(member(stamp, "nanosec"))
    return int(member(stamp, "secs")) * 1_000_000_000 + int(member(stamp, "nsecs"))


def _xyz(v: Any) -> tuple[float, float, float]:
    return float(member(v, "x")), float(member(v, "y")), float(member(v, "z"))


def pose_values(obj: Any) -> tuple[float, ...]:
    """Position and quaternion (x, y, z, qx, qy, qz, qw) of a pose-like object."""
    for _ in range(4):
        if has(obj, "position") and has(obj, "orientation"):
            p, q = member(obj, "position"), member(obj, "orientation")
            return (*_xyz(p), *_xyz(q), float(member(q, "w")))
        if has(obj, "translation") and has(obj, "rotation"):
            p, q = member(obj, "translation"), member(obj, "rotation")
            return (*_xyz(p), *_xyz(q), float(member(q, "w")))
        obj = member(obj, "pose") if has(obj, "pose") else member(obj, "transform")
    raise ValueError("no position/orientation found")


def twist_values(obj: Any) -> tuple[float, ...]:
    """Linear and angular velocity (vx, vy, vz, wx, wy, wz) of a twist-like object."""
    for _ in range(3):
        if has(obj, "linear") and has(obj, "angular"):
            return (*_xyz(member(obj, "linear")), *_xyz(member(obj, "angular")))
        obj = member(obj, "twist")
    raise ValueError("no linear/angular found")


def vector_values(obj: Any) -> Sequence[float]:
    """The numbers of a Float64MultiArray-like object or a sequence."""
    if has(obj, "data"):
        obj = member(obj, "data")
    return [float(v) for v in obj]


def text_value(obj: Any) -> str:
    """The text of a std_msgs/String-like object."""
    if has(obj, "data"):
        obj = member(obj, "data")
    if not isinstance(obj, str):
        raise TypeError(f"expected a string, got {type(obj).__name__}")
    return obj


_HOLDERS = {
    "pose": "Pose, PoseStamped, Transform or Odometry",
    "twist": "Twist, TwistStamped or Odometry",
    "vector": "list of numbers",
    "text": "string",
}
"""What a field path must lead to, per kind of signal (for messages)."""


def _matching_transforms(
    msg: Any, parent: str | None, child: str | None, seen: set[tuple[str, str]]
) -> list[Any]:
    """The transforms of a tf message from ``parent`` to ``child``; every pair is added to
    ``seen`` (a few hundred at most are kept, for the message when none matches)."""
    out = []
    for tf, pair in zip(member(msg, "transforms"), tf_pairs(msg), strict=True):
        if len(seen) < 256:
            seen.add(pair)
        if pair == ((parent or "").lstrip("/"), (child or "").lstrip("/")):
            out.append(tf)
    return out


def message_type_name(obj: Any) -> str:
    """The ROS type of a decoded message (``geometry_msgs/msg/Quaternion``), from rosbags'
    ``__msgtype__`` or genpy's ``_type`` (mcap's ROS 1 decoder), else its class's name."""
    name = getattr(obj, "__msgtype__", None) or getattr(obj, "_type", None)
    if isinstance(name, str) and "/" in name:
        return normalize_msgtype(name)
    return type(obj).__name__


def tf_frames_error(log: Log, key: str, topic: str, problem: str) -> SignalError:
    """``problem`` about the transform of signal ``key`` on tf ``topic``, with the pairs the
    topic holds and how to name one."""
    pairs = first_tf_pairs(log, topic)
    listed = ", ".join(f"{p} -> {c}" for p, c in pairs[:12]) or "none could be read"
    example = f"{pairs[0][0]},{pairs[0][1]}" if pairs else "PARENT,CHILD"
    return SignalError(
        problem,
        value=f"pairs on {topic}: {listed}{', ...' if len(pairs) > 12 else ''}",
        path=log.path,
        hint=f"add parent: and child: to the profile entry, or --signal {key}={topic}@{example}",
    )


TF_MESSAGES = 200
"""How many of a tf topic's first messages are looked at for the frame pairs it holds."""


def first_tf_pairs(log: Log, topic: str, limit: int = TF_MESSAGES) -> list[tuple[str, str]]:
    """``(parent, child)`` of the transforms in a tf topic's first ``limit`` messages (what a
    profile's ``parent:`` and ``child:`` can name), sorted; none where they cannot be decoded."""
    pairs: set[tuple[str, str]] = set()
    try:
        for i, msg in enumerate(log.messages([topic])):
            pairs.update(tf_pairs(log.decode(topic, msg.data)))
            if i + 1 >= limit:
                break
    except Exception:  # an undecodable tf topic: callers go on without its pairs
        return []
    return sorted(pairs)


FIELD_DEPTH = 4
"""How deep :func:`field_paths` looks into a message for poses and twists."""


def field_paths(log: Log, topic: str) -> dict[str, list[str]] | None:
    """The ``field:`` paths at which the first message of a topic of a custom type holds a
    pose or a twist (what a profile's ``field:`` or ``--signal KEY=TOPIC:FIELD`` can name),
    by kind; None when it cannot be decoded (its definition is missing, say)."""
    return field_paths_of(log, [topic])[topic]


def field_paths_of(log: Log, topics: Sequence[str]) -> dict[str, dict[str, list[str]] | None]:
    """:func:`field_paths` of each topic, from one pass over the log that stops once every
    type has been seen (topics of one type share their paths)."""
    by_type: dict[str, list[str]] = {}
    for topic in topics:
        by_type.setdefault(log.topics[topic].msgtype, []).append(topic)
    read = {names[0]: msgtype for msgtype, names in by_type.items()}
    paths: dict[str, dict[str, list[str]] | None] = {}
    try:
        for msg in log.messages(list(read)):
            if read.get(msg.topic) in paths or msg.topic not in read:
                continue
            try:
                decoded = log.decode(msg.topic, msg.data)
            except Exception:  # an undecodable topic: callers say so
                paths[read[msg.topic]] = None
            else:
                paths[read[msg.topic]] = _paths_in(decoded)
            if len(paths) == len(read):
                break
    except Exception:  # a log that cannot be read further: what was found stands
        pass
    return {topic: paths.get(msgtype, {}) for msgtype, names in by_type.items() for topic in names}


def _paths_in(msg: Any) -> dict[str, list[str]]:
    """The field paths of the poses and twists in a decoded message, by kind."""
    found: dict[str, list[str]] = {}

    def walk(obj: Any, path: str, depth: int) -> None:
        if path and (
            (has(obj, "position") and has(obj, "orientation"))
            or (has(obj, "translation") and has(obj, "rotation"))
        ):
            found.setdefault("pose", []).append(path)
            return
        if path and has(obj, "linear") and has(obj, "angular"):
            if "Accel" not in message_type_name(obj):  # an acceleration has them too
                found.setdefault("twist", []).append(path)
            return
        if depth >= FIELD_DEPTH:
            return
        for name in members(obj):
            if name != "header":
                walk(member(obj, name), f"{path}.{name}" if path else name, depth + 1)

    walk(msg, "", 0)
    return found


def tf_pairs(msg: Any) -> list[tuple[str, str]]:
    """``(parent, child)`` frames of each transform of a tf message, without leading slashes."""
    return [
        (
            member(member(tf, "header"), "frame_id").lstrip("/"),
            member(tf, "child_frame_id").lstrip("/"),
        )
        for tf in member(msg, "transforms")
    ]


def parse_event(text: str) -> dict[str, Any] | None:
    """An event's JSON object, or None when the text is not a JSON object."""
    try:
        data = json.loads(text)
    except ValueError:
        return None
    return data if isinstance(data, dict) else None
