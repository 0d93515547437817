"""Log profiles: which topics (and fields) serve which signal (see docs/profiles.md).

A profile is YAML::

    measured:
      pose:  {topic: /odom}
      twist: {topic: /odom, frame: body}
    reference:
      pose:  {topic: /base_ref/pose}
      twist: {topic: /base_ref/twist, frame: world}
    inertia: {topic: /impedance/inertia}
    gains:   {topic: /impedance/gains}
    events:  {topic: /experiment/event}
    event_patterns:
      start: 'Trial (?P<trial>\\d+): release (?P<axis>[xyz]) at k=(?P<k>[\\d.]+)'
      end: 'Trial (?P<trial>\\d+) done'
    time: header

Without a profile, :func:`detect_profile` picks standard types by name and type
and says what it chose; ambiguity is an error that lists the candidates.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from impplan_cli.errors import ConfigError, SignalError
from impplan_cli.logs.decoding import TopicInfo
from impplan_cli.logs.reader import Log
from impplan_cli.signals.messages import EVENT_GROUPS, EventPatterns

POSE_TYPES = frozenset(
    {
        "nav_msgs/msg/Odometry",
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/PoseWithCovarianceStamped",
        "geometry_msgs/msg/TransformStamped",
        "geometry_msgs/msg/Pose",
        "tf2_msgs/msg/TFMessage",
        "tf/msg/tfMessage",
    }
)
TWIST_TYPES = frozenset(
    {
        "nav_msgs/msg/Odometry",
        "geometry_msgs/msg/TwistStamped",
        "geometry_msgs/msg/TwistWithCovarianceStamped",
        "geometry_msgs/msg/Twist",
    }
)
VECTOR_TYPES = frozenset({"std_msgs/msg/Float64MultiArray", "std_msgs/msg/Float32MultiArray"})
EVENT_TYPES = frozenset({"std_msgs/msg/String"})
TF_TYPES = frozenset({"tf2_msgs/msg/TFMessage", "tf/msg/tfMessage"})

TRACKING_KEYS = ("measured.pose", "reference.pose", "measured.twist", "reference.twist")
"""The signals the tracking errors are computed from."""
SIGNAL_KEYS = (
    "measured.pose",
    "measured.twist",
    "reference.pose",
    "reference.twist",
    "inertia",
    "gains",
    "events",
    "truth",
)
KIND = {
    "measured.pose": "pose",
    "measured.twist": "twist",
    "reference.pose": "pose",
    "reference.twist": "twist",
    "inertia": "vector",
    "gains": "vector",
    "events": "text",
    "truth": "text",
}
TYPES_FOR_KIND = {
    "pose": POSE_TYPES,
    "twist": TWIST_TYPES,
    "vector": VECTOR_TYPES,
    "text": EVENT_TYPES,
}

_REFERENCE_WORDS = re.compile(r"ref|des(ired)?|target|cmd|command|goal|setpoint|plan", re.I)
_NAME_HINTS = {
    "inertia": re.compile(r"inertia|mass", re.I),
    "gains": re.compile(r"gain", re.I),
    "events": re.compile(r"event", re.I),
    "truth": re.compile(r"impplan_truth", re.I),
}

TimeSource = Literal["header", "log"]


@dataclass(frozen=True)
class SignalSpec:
    """Where one signal comes from.

    Attributes:
        topic: The topic.
        field: Dotted path into the message (e.g. ``state.base.pose``), or None for the
            standard layout of the topic's type.
        frame: For twists: ``body`` (child frame, as nav_msgs/Odometry) or ``world``.
        parent: For /tf: the parent frame of the wanted transform.
        child: For /tf: its child frame.
        derived: How it was chosen: ``profile``, ``detected`` or ``option``.
        layout: For the inertia: ``diagonal`` (6 values, the default), ``full`` (36, the
            6x6 matrix row-major) or ``upper`` (21, its upper triangle row-major); None is
            ``diagonal``.
    """

    topic: str
    field: str | None = None
    frame: str | None = None
    parent: str | None = None
    child: str | None = None
    derived: str = "profile"
    layout: str | None = None

    def describe(self) -> dict[str, Any]:
        """The spec as a JSON object (for outputs' ``signals``)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


@dataclass(frozen=True)
class Profile:
    """The mapping from signals to topics. Missing entries are None."""

    signals: Mapping[str, SignalSpec] = field(default_factory=dict)
    time: TimeSource = "header"
    event_patterns: EventPatterns | None = None

    def get(self, key: str) -> SignalSpec | None:
        """The spec of ``key`` (one of :data:`SIGNAL_KEYS`)."""
        return self.signals.get(key)

    def with_signal(self, key: str, spec: SignalSpec) -> Profile:
        """A copy with ``key`` set to ``spec``."""
        return dataclasses.replace(self, signals={**self.signals, key: spec})


def parse_profile(data: Any, *, source: str = "<profile>") -> Profile:
    """Build a :class:`Profile` from parsed YAML, checking every key."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError("a profile must be a mapping", value=type(data).__name__, path=source)
    signals: dict[str, SignalSpec] = {}
    time: TimeSource = "header"
    patterns: EventPatterns | None = None
    for top, value in data.items():
        if top == "event_patterns":
            patterns = _parse_patterns(value, source)
        elif top == "time":
            if value not in ("header", "log"):
                raise ConfigError(
                    "profile key time must be header or log", value=value, path=source
                )
            time = value
        elif top in ("measured", "reference"):
            if not isinstance(value, Mapping):
                raise ConfigError(f"profile key {top} must be a mapping", value=value, path=source)
            for sub, entry in value.items():
                key = f"{top}.{sub}"
                if key not in SIGNAL_KEYS:
                    raise _unknown_key(key, source)
                signals[key] = _parse_entry(key, entry, source)
        elif top in SIGNAL_KEYS:
            signals[top] = _parse_entry(top, value, source)
        else:
            raise _unknown_key(str(top), source)
    return Profile(signals, time, patterns)


def _parse_patterns(value: Any, source: str) -> EventPatterns:
    """The ``event_patterns`` entry: ``start`` (needed) and ``end``, each a regular expression
    or a list of them, whose named groups are among :data:`EVENT_GROUPS`."""
    example = (
        "e.g. event_patterns: {start: 'release (?P<axis>[xyz]) k=(?P<k>[0-9.]+)', end: 'done'}"
    )
    if not isinstance(value, Mapping) or "start" not in value:
        raise ConfigError(
            "profile key event_patterns must be a mapping with start (and end) patterns",
            value=value,
            path=source,
            hint=example,
        )
    if extra := set(value) - {"start", "end"}:
        raise ConfigError(
            "unknown key in profile entry event_patterns",
            value=",".join(sorted(map(str, extra))),
            path=source,
            hint="allowed: start, end",
        )
    compiled: dict[str, tuple[re.Pattern[str], ...]] = {}
    for kind in ("start", "end"):
        raw = value.get(kind, [])
        items = [raw] if isinstance(raw, str) else raw
        if not isinstance(items, list) or not all(isinstance(p, str) and p for p in items):
            raise ConfigError(
                f"event_patterns.{kind} must be a regular expression or a list of them",
                value=repr(raw),
                path=source,
                hint=example,
            )
        if kind == "start" and not items:
            raise ConfigError("event_patterns.start is empty", path=source, hint=example)
        out = []
        for text in items:
            try:
                pattern = re.compile(text)
            except re.error as err:
                raise ConfigError(
                    f"event_patterns.{kind} is not a valid regular expression ({err})",
                    value=text,
                    path=source,
                    hint="Python re syntax; quote the pattern in single quotes in YAML",
                ) from None
            if unknown := set(pattern.groupindex) - EVENT_GROUPS:
                raise ConfigError(
                    f"event_patterns.{kind} has named groups impplan does not read",
                    value=",".join(sorted(unknown)),
                    path=source,
                    hint=f"name groups {', '.join(sorted(EVENT_GROUPS))}; use (?:...) for others",
                )
            out.append(pattern)
        compiled[kind] = tuple(out)
    return EventPatterns(compiled["start"], compiled["end"])


def load_profile(path: str | Path) -> Profile:
    """Read a profile YAML file."""
    from impplan_cli.files.textfile import parse_yaml, read_text

    path = Path(path)
    data = parse_yaml(read_text(path), path=path, what="profile is not valid YAML")
    if data is None:
        raise ConfigError(
            "the profile is empty",
            path=path,
            hint="map signals to topics (docs/profiles.md), or leave --profile out to detect them",
        )
    return parse_profile(data, source=str(path))


def parse_signal_option(text: str) -> tuple[str, SignalSpec]:
    """Parse ``--signal KEY=TOPIC[:FIELD]``, e.g. ``reference.pose=/ref/pose``; a twist may
    end in ``@body`` or ``@world`` (after the topic or after the field), and a pose on a tf
    topic names its transform as ``TOPIC@PARENT,CHILD`` (``measured.pose=/tf@odom,base``)."""
    key, sep, rest = text.partition("=")
    key = key.strip()
    if not sep or key not in SIGNAL_KEYS or not rest:
        raise ConfigError(
            "--signal must be KEY=TOPIC[:FIELD]",
            value=text,
            hint=f"KEY is one of {', '.join(SIGNAL_KEYS)}",
        )
    if KIND[key] == "pose" and "@" in rest:
        return key, _tf_signal(key, rest, text)
    topic, colon, field_path = rest.partition(":")
    frame = None
    if "@" in rest and KIND[key] != "twist":
        raise ConfigError(
            f"a frame (@...) applies to twists and tf poses only, not to --signal {key}",
            value=text,
            hint=f"e.g. {key}={topic.split('@')[0]}",
        )
    if KIND[key] == "twist" and "@" in rest:  # TOPIC@FRAME[:FIELD] or TOPIC:FIELD@FRAME
        if "@" in topic:
            topic, frame = topic.split("@", 1)
        else:
            field_path, frame = field_path.rsplit("@", 1)
        if "," in frame:  # a tf pair
            pose_key = key.replace("twist", "pose")
            raise ConfigError(
                f"a twist is not read from a tf transform, so --signal {key} cannot name one",
                value=text,
                hint=f"give the transform as {pose_key}={rest}, and a twist topic or nothing "
                f"for {key} (the twist is then differentiated from the pose)",
            )
        if frame not in ("body", "world"):
            raise ConfigError(
                f"the frame of --signal {key} must be body or world",
                value=text,
                hint=f"e.g. {key}={topic}@body",
            )
    if not topic or (colon and not field_path):
        raise ConfigError(
            "--signal needs a topic, and a field after ':'" if topic else "--signal needs a topic",
            value=text,
            hint=f"e.g. {key}=/topic or {key}=/topic:field.path",
        )
    return key, SignalSpec(topic=topic, field=field_path or None, frame=frame, derived="option")


def _tf_signal(key: str, rest: str, text: str) -> SignalSpec:
    """``TOPIC@PARENT,CHILD``: the transform from PARENT to CHILD on a tf topic."""
    topic, _, frames = rest.partition("@")
    if frames.strip() in ("body", "world"):
        raise ConfigError(
            f"a frame (@{frames.strip()}) applies to twists only, not to --signal {key}",
            value=text,
            hint=f"e.g. {key}={topic} (a pose on a tf topic names its transform instead: "
            f"{key}=/tf@PARENT,CHILD)",
        )
    if ":" in topic:
        raise ConfigError(
            f"--signal {key} names a tf transform, which takes no field",
            value=text,
            hint=f"e.g. {key}={topic.split(':')[0]}@{frames}",
        )
    parent, comma, child = (part.strip() for part in frames.partition(","))
    if not topic or not comma or not parent or not child or "," in child:
        raise ConfigError(
            f"--signal {key} on a tf topic must be TOPIC@PARENT,CHILD",
            value=text,
            hint=f"e.g. {key}={topic or '/tf'}@odom,base_link (impplan inspect lists the pairs)",
        )
    return SignalSpec(topic=topic, parent=parent, child=child, derived="option")


def _unknown_key(key: str, source: str) -> ConfigError:
    return ConfigError(
        "unknown profile key",
        value=key,
        path=source,
        hint=f"keys are {', '.join(SIGNAL_KEYS)}, event_patterns, time",
    )


def _parse_entry(key: str, entry: Any, source: str) -> SignalSpec:
    if isinstance(entry, str):
        entry = {"topic": entry}
    if not isinstance(entry, Mapping) or not isinstance(entry.get("topic"), str):
        raise ConfigError(f"profile entry {key} needs a topic", value=entry, path=source)
    allowed = {"topic", "field"}
    if KIND[key] == "twist":
        allowed.add("frame")
    if KIND[key] == "pose":
        allowed |= {"parent", "child"}
    if key == "inertia":
        allowed.add("layout")
    if extra := set(entry) - allowed:
        raise ConfigError(
            f"unknown key in profile entry {key}",
            value=",".join(sorted(map(str, extra))),
            path=source,
            hint=f"allowed: {', '.join(sorted(allowed))}",
        )
    layout = entry.get("layout")
    if layout is not None and layout not in ("diagonal", "full", "upper"):
        raise ConfigError(
            f"{key}.layout must be diagonal, full or upper",
            value=layout,
            path=source,
            hint="diagonal: 6 values; full: the 6x6 matrix row-major (36); upper: its upper "
            "triangle row-major (21)",
        )
    frame = entry.get("frame")
    if frame is not None and frame not in ("body", "world"):
        raise ConfigError(f"{key}.frame must be body or world", value=frame, path=source)
    if not entry["topic"].strip():
        raise ConfigError(f"profile entry {key} has an empty topic", path=source)
    for name in ("field", "parent", "child"):
        value = entry.get(name)
        if value is not None and (not isinstance(value, str) or not value.strip()):
            raise ConfigError(
                f"profile entry {key}'s {name} must be a non-empty text",
                value=repr(value),
                path=source,
                hint=f"leave {name} out"
                + (" to read the whole message" if name == "field" else ""),
            )
    return SignalSpec(
        topic=entry["topic"],
        field=entry.get("field"),
        frame=frame,
        parent=entry.get("parent"),
        child=entry.get("child"),
        layout=layout,
    )


# -- detection -----------------------------------------------------------------------------


def candidates(topics: Mapping[str, TopicInfo], key: str) -> list[str]:
    """Topics whose standard type can serve signal ``key``, in name order."""
    kind = KIND[key]
    found = sorted(
        name
        for name, info in topics.items()
        if info.msgtype in TYPES_FOR_KIND[kind]
        and not (info.msgtype in TF_TYPES and name.rstrip("/").endswith("tf_static"))
    )  # static transforms are no trajectory
    if kind in ("pose", "twist"):
        ref = [t for t in found if _REFERENCE_WORDS.search(t)]
        meas = [t for t in found if t not in ref]
        return ref if key.startswith("reference") else meas
    hint = _NAME_HINTS[key]
    return [t for t in found if hint.search(t)]


def detect_profile(
    log: Log, base: Profile | None = None, *, needed: tuple[str, ...] = ()
) -> Profile:
    """Fill the entries of ``base`` that are missing from the log's standard types.

    Args:
        log: The open log.
        base: Entries given by a profile or options; they are kept.
        needed: Keys that must be found; an ambiguous or missing one is an error.

    Raises:
        SignalError: A needed key with no candidate or several.
    """
    profile = base or Profile()
    for key in SIGNAL_KEYS:
        if (given := profile.get(key)) is not None:
            info = log.topics.get(given.topic)
            odometry = info is not None and info.msgtype == "nav_msgs/msg/Odometry"
            if KIND[key] == "twist" and given.frame is None:
                # Odometry's twist is in the child (body) frame (REP 105), however chosen; any
                # other twist is taken as world frame, and the outputs say so
                side = "body" if odometry else "world"
                profile = profile.with_signal(key, dataclasses.replace(given, frame=side))
            continue
        found = candidates(log.topics, key)
        if key == "measured.twist" and (pose := profile.get("measured.pose")) is not None:
            info = log.topics.get(pose.topic)
            if info is not None and info.msgtype == "nav_msgs/msg/Odometry" and pose.field is None:
                found = [pose.topic]
            else:  # an Odometry's twist goes with its own pose, not with another topic's
                odom_type = "nav_msgs/msg/Odometry"
                found = [t for t in found if log.topics[t].msgtype != odom_type or t == pose.topic]
        if key == "measured.pose":
            odom = [t for t in found if log.topics[t].msgtype == "nav_msgs/msg/Odometry"]
            found = odom or found
        if len(found) == 1 and log.topics[found[0]].msgtype in TF_TYPES:
            if key in needed:  # which of its transforms is the robot's is the user's choice
                from impplan_cli.signals.messages import tf_frames_error

                raise tf_frames_error(
                    log,
                    key,
                    found[0],
                    f"the {key} signal's one candidate is {found[0]}, a tf topic",
                )
        elif len(found) == 1:
            topic = found[0]
            frame = None
            if KIND[key] == "twist":
                is_odom = log.topics[topic].msgtype == "nav_msgs/msg/Odometry"
                frame = "body" if is_odom else "world"
            profile = profile.with_signal(key, SignalSpec(topic, frame=frame, derived="detected"))
        elif len(found) > 1 and key in needed:
            raise SignalError(
                f"several topics could be the {key} signal",
                value=", ".join(found),
                path=log.path,
                hint=f"choose one with a profile or --signal {key}=TOPIC",
            )
        elif not found and key in needed:
            wanted = ", ".join(sorted(t.split("/msg/")[-1] for t in TYPES_FOR_KIND[KIND[key]]))
            raise SignalError(
                f"no topic found for the {key} signal",
                value=f"looked for {wanted}",
                path=log.path,
                hint=f"map it with a profile or --signal {key}=TOPIC[:FIELD]",
            )
    return profile
