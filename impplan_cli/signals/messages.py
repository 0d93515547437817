"""Decoded messages by duck typing: members, stamps, poses, twists, vectors, texts, tf pairs,
field paths and events.

A pose is anything with ``position`` and ``orientation`` (or ``translation`` and ``rotation``),
reached through ``pose`` or ``transform`` members; a twist anything with ``linear`` and
``angular``; a vector anything with ``data`` or a sequence of numbers.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from impplan_cli.errors import SignalError
from impplan_cli.logs.reader import Log
from impplan_cli.logs.writers import normalize_msgtype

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


HOLDERS = {
    "pose": "Pose, PoseStamped, Transform or Odometry",
    "twist": "Twist, TwistStamped or Odometry",
    "vector": "list of numbers",
    "text": "string",
}
"""What a field path must lead to, per kind of signal (for messages)."""


def matching_transforms(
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


START_WORDS = frozenset({"trial_start", "start", "release", "released", "begin", "go", "push"})
"""First words of a key=value event text that start a trial (case-insensitive)."""
END_WORDS = frozenset({"trial_end", "end", "stop", "done", "finish", "finished"})
"""First words of a key=value event text that end one."""
EVENT_GROUPS = frozenset({"axis", "k", "x0", "trial", "rep", "d"})
"""The named groups an event pattern may have (docs/identify.md)."""

_PAIR = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(\"[^\"]*\"|'[^']*'|[^\s,;]+)")
_WORD = re.compile(r"\s*([A-Za-z_][A-Za-z0-9_]*)")
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_UNITS = {"": 1.0, "m": 1.0, "mm": 1e-3, "cm": 1e-2, "rad": 1.0, "n/m": 1.0, "nm/rad": 1.0}
_ALIASES = {"id": "trial", "repetition": "rep", "kp": "k", "stiffness": "k", "kd": "d"}


@dataclass(frozen=True)
class EventPatterns:
    """Regular expressions that turn a lab's own event texts into trial starts and ends.

    Attributes:
        start: Patterns of a trial's start (its release); any one matching (``re.search``)
            makes the text a ``trial_start``.
        end: Patterns of a trial's end.

    The named groups ``axis``, ``k``, ``x0``, ``trial``, ``rep`` and ``d`` (the controller's
    damping gain) give the trial's values; numbers may carry a unit (``50mm``).
    """

    start: tuple[re.Pattern[str], ...] = ()
    end: tuple[re.Pattern[str], ...] = ()


def parse_event(text: str, patterns: EventPatterns | None = None) -> dict[str, Any] | None:
    """An event's fields, or None when the text is none of the known forms.

    The forms, in this order: a JSON object (kept as it is); a text a profile's
    ``event_patterns`` match (``trial_start`` or ``trial_end`` with the named groups); a
    text of ``key=value`` pairs (at least one) whose first word starts or ends a trial
    (``release k=1200 x0=0.050 axis=x rep=3``, ``end axis=x rep=3``; see
    :data:`START_WORDS`, :data:`END_WORDS`). Numbers become numbers (with ``mm``, ``cm``,
    ``m``, ``rad``, ``N/m`` units read), the rest stays text.
    """
    stripped = text.strip()
    if stripped.startswith("{"):
        try:
            data = json.loads(stripped)
        except ValueError:
            data = None
        if isinstance(data, dict):
            return data
    if patterns is not None:
        for kind, group in (("trial_start", patterns.start), ("trial_end", patterns.end)):
            for pattern in group:
                found = pattern.search(text)
                if found is not None:
                    fields = {
                        name: _value(value)
                        for name, value in found.groupdict().items()
                        if value is not None
                    }
                    return {"event": kind, **fields}
    word = _WORD.match(stripped)
    if word is None:
        return None
    first = word.group(1).lower()
    word_kind = (
        "trial_start" if first in START_WORDS else "trial_end" if first in END_WORDS else None
    )
    if word_kind is None:
        return None
    pairs = _PAIR.findall(stripped[word.end() :])
    if not pairs:  # a bare word ("start recording") is no trial event
        return None
    out: dict[str, Any] = {"event": word_kind}
    for name, value in pairs:
        key = name.lower()
        out[_ALIASES.get(key, key)] = _value(value.strip("\"'"))
    return out


def _value(text: str) -> Any:
    """A number when ``text`` is one (an integer stays an integer), with a unit if any."""
    text = text.strip()
    found = _NUMBER.fullmatch(text)
    if found is not None:
        number = float(text)
        return int(number) if re.fullmatch(r"[-+]?\d+", text) else number
    head = _NUMBER.match(text)
    if head is not None:
        scale = _UNITS.get(text[head.end() :].strip().lower())
        if scale is not None:
            return float(head.group(0)) * scale
    return text
