"""``impplan inspect`` as a library function: :func:`inspect_log`."""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from impplan_cli.errors import SignalError
from impplan_cli.logs.reader import open_log
from impplan_cli.logs.recover import Recovery
from impplan_cli.report.jsonout import json_object
from impplan_cli.signals.fastpath import topic_log_times
from impplan_cli.signals.load import recovered_json
from impplan_cli.signals.messages import field_paths_of, first_tf_pairs
from impplan_cli.signals.profile import (
    SIGNAL_KEYS,
    TF_TYPES,
    TRACKING_KEYS,
    TYPES_FOR_KIND,
    candidates,
    detect_profile,
)
from impplan_cli.signals.series import ProgressCallback


@dataclass(frozen=True)
class TopicSummary:
    """One topic: type, count, mean rate (Hz) and largest gap (s) between log times."""

    name: str
    msgtype: str
    encoding: str
    count: int
    rate_hz: float | None
    largest_gap_s: float | None
    serves: tuple[str, ...]


@dataclass(frozen=True)
class InspectResult:
    """What is in a log.

    ``fields``: per topic of a custom type, the ``field:`` paths of the poses and twists its
    first message holds (by kind); ``undecodable``: custom topics whose messages cannot be
    decoded (no definition: ``--msg-dir``); ``recovered``: what was read of a log that is
    not whole.
    """

    path: Path
    format: str
    profile: str
    size_bytes: int
    start_ns: int
    end_ns: int
    topics: tuple[TopicSummary, ...]
    suggestions: dict[str, list[str]]
    detected: dict[str, Any]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    ambiguous: dict[str, list[str]] = field(default_factory=dict)
    tf_frames: dict[str, list[str]] = field(default_factory=dict)
    needs_transform: dict[str, str] = field(default_factory=dict)
    definitions: str = "stored"
    fields: dict[str, dict[str, list[str]]] = field(default_factory=dict)
    undecodable: tuple[str, ...] = ()
    recovered: tuple[Recovery, ...] = ()

    @property
    def warnings(self) -> list[str]:
        """What to know about the log: what was read of it where it is not whole."""
        return [r.note for r in self.recovered]

    @property
    def duration_s(self) -> float:
        """Seconds between the first and last message."""
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def message_count(self) -> int:
        """Messages on all topics."""
        return sum(t.count for t in self.topics)

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``impplan inspect --json``."""
        return json_object(
            {
                "log": str(self.path),
                "format": self.format,
                "profile": self.profile,
                "size_bytes": self.size_bytes,
                "start_ns": self.start_ns,
                "end_ns": self.end_ns,
                "start": _iso(self.start_ns),
                "end": _iso(self.end_ns),
                "duration_s": self.duration_s,
                "message_count": self.message_count,
                "topics": [
                    {
                        "name": t.name,
                        "type": t.msgtype,
                        "encoding": t.encoding,
                        "count": t.count,
                        "rate_hz": t.rate_hz,
                        "largest_gap_s": t.largest_gap_s,
                        "serves": list(t.serves),
                    }
                    for t in self.topics
                ],
                "signals": self.suggestions,
                "detected_profile": self.detected,
                "ambiguous": self.ambiguous,
                "tf_frames": self.tf_frames,
                "needs_transform": self.needs_transform,
                "definitions": self.definitions,
                "fields": self.fields,
                "undecodable": list(self.undecodable),
                "metadata": sorted(self.metadata),
                "warnings": self.warnings,
                "recovered": recovered_json(self.path, self.recovered),
            }
        )


def _iso(t_ns: int) -> str:
    stamp = dt.datetime.fromtimestamp(t_ns / 1e9, tz=dt.timezone.utc)
    return stamp.isoformat(timespec="milliseconds")


def inspect_log(
    log_path: str | Path,
    *,
    distro: str = "humble",
    msg_dirs: Sequence[str | Path] = (),
    progress: ProgressCallback | None = None,
    strict: bool = False,
) -> InspectResult:
    """Topics, types, counts, rates and largest gaps of a log, and which signals each can serve.

    Reads every message's log time once (no decoding). ``strict``: refuse a log that is not
    whole (see :func:`impplan_cli.logs.reader.open_log`).
    """
    with open_log(log_path, distro=distro, msg_dirs=msg_dirs, strict=strict) as log:
        total = log.message_count
        stamps: dict[str, Any] | None = topic_log_times(log)  # bulk, when the format allows
        if stamps is not None and progress is not None:
            progress(total, total)
        if stamps is None:
            stamps = {name: [] for name in log.topics}
            for i, msg in enumerate(log.messages(), start=1):
                stamps[msg.topic].append(msg.t_ns)
                if progress is not None and i % 8192 == 0:
                    progress(i, total)
        suggestions = {key: candidates(log.topics, key) for key in SIGNAL_KEYS}
        serves: dict[str, list[str]] = {}
        for key, names in suggestions.items():
            for name in names:
                serves.setdefault(name, []).append(key)
        try:
            detected = {
                k: v.describe() for k, v in detect_profile(log).signals.items() if v is not None
            }
        except SignalError:
            detected = {}
        ambiguous = {
            key: names
            for key, names in suggestions.items()
            if key in TRACKING_KEYS and key not in detected and len(names) > 1
        }
        needs_transform = {  # a lone tf candidate: which transform is the robot's is a choice
            key: names[0]
            for key, names in suggestions.items()
            if key in TRACKING_KEYS
            and key not in detected
            and len(names) == 1
            and log.topics[names[0]].msgtype in TF_TYPES
        }
        tf_frames = {
            name: [f"{p} -> {c}" for p, c in first_tf_pairs(log, name)]
            for name, info in log.topics.items()
            if info.msgtype in TF_TYPES
        }
        standard = set().union(*TYPES_FOR_KIND.values(), TF_TYPES)
        custom = [n for n, i in sorted(log.topics.items()) if i.msgtype not in standard and i.count]
        fields: dict[str, dict[str, list[str]]] = {}
        undecodable = []
        for name, paths in field_paths_of(log, custom).items():
            if paths is None:
                undecodable.append(name)
            elif paths:
                fields[name] = paths
        topics = []
        for name, info in sorted(log.topics.items()):
            t = np.asarray(stamps[name], dtype=np.int64)
            rate = gap = None
            if len(t) > 1 and t[-1] > t[0]:
                rate = (len(t) - 1) / ((t[-1] - t[0]) / 1e9)
                gap = float(np.diff(t).max()) / 1e9
            topics.append(
                TopicSummary(
                    name,
                    info.msgtype,
                    info.encoding,
                    len(t),
                    rate,
                    gap,
                    tuple(serves.get(name, ())),
                )
            )
        return InspectResult(
            path=log.path,
            format=log.format.value,
            profile=log.profile,
            size_bytes=log.size_bytes,
            start_ns=log.start_ns,
            end_ns=log.end_ns,
            topics=tuple(topics),
            suggestions={k: v for k, v in suggestions.items() if v},
            detected=detected,
            metadata=dict(log.metadata),
            ambiguous=ambiguous,
            tf_frames=tf_frames,
            needs_transform=needs_transform,
            definitions=log.definitions,
            fields=fields,
            undecodable=tuple(undecodable),
            recovered=tuple(log.recovered),
        )
