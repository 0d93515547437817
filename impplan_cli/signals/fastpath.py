"""Vectorised extraction of fixed-layout messages straight from the containers' bytes.

:func:`extract_fast` returns the signals it can read without per-message Python
objects; :func:`impplan_cli.signals.extract.extract` reads the rest through the
libraries. Every signal it returns is bit-identical to the library path's: the
same messages in the same order, the same stamps and the same float64 values.

It reads the standard layouts of geometry_msgs/PoseStamped, TwistStamped,
nav_msgs/Odometry (pose and twist in one pass), std_msgs/Float64MultiArray and
std_msgs/String (events: few messages, decoded one by one from the raw bytes),
in CDR and ROS 1 encoding, from MCAP (bare or ROS 2 bag storage), ROS 1 bags and
ROS 2 sqlite3 bags. A topic is left to the library path when its message
definition is not the standard one, its bytes are anything the library decoder
would not read exactly the same way, or its signal would fail a check (no
samples, timestamps going backwards, NaN or inf): the library path then raises
the error with its usual message.

Memory: the containers are read in batches of about 16 MB; beyond the output
arrays nothing grows with the log's length.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable, Collection, Iterator, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from impplan_cli.logs.fast.batch import Batch, GiveUp, run_ahead
from impplan_cli.logs.fast.layout import (
    FLOAT64_ARRAY,
    KINDS_OF_TYPE,
    STRING,
    Columns,
    Layout,
    decode,
)
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.standard_types import STANDARD, signature
from impplan_cli.signals.clock import Clock, ClockCounter
from impplan_cli.signals.profile import KIND, SignalSpec, TimeSource
from impplan_cli.signals.screen import Window, screen

if TYPE_CHECKING:
    from impplan_cli.logs.reader import Log
    from impplan_cli.signals.series import Series


def extract_fast(
    log: Log,
    specs: Mapping[str, SignalSpec],
    *,
    time: TimeSource = "header",
    progress: Callable[[int, int], None] | None = None,
    held: Collection[str] = (),
    window: Window | None = None,
) -> dict[str, Series]:
    """The signals of ``specs`` that the fast path reads exactly; the others are left out.

    Args:
        log: The open log.
        specs: Signal key -> where it comes from (as for
            :func:`impplan_cli.signals.extract.extract`).
        time: ``header`` (header stamps, log time where a stamp is zero) or ``log``.
        progress: ``callback(done, total)`` in messages of the topics read, once per batch.
        held: Keys read only by zero-order hold: their topics keep the first sample of each
            run of equal values (when every key of the topic is held).
        window: The samples whose values are checked (:func:`impplan_cli.signals.screen.screen`).
    """
    keys_of: dict[str, list[str]] = {}
    for key, spec in specs.items():
        if spec.field is None and spec.parent is None and spec.child is None:
            keys_of.setdefault(spec.topic, []).append(key)
    layouts = {}
    for topic, keys in keys_of.items():
        layout = layout_for(log, topic)
        if layout is not None and all(KIND[k] in KINDS_OF_TYPE[layout.msgtype] for k in keys):
            layouts[topic] = layout
    if not layouts:
        return {}
    try:
        hold = {t for t, keys in keys_of.items() if t in layouts and set(keys) <= set(held)}
        clocks: dict[str, Clock] = {}
        columns = read_topics(log, layouts, time=time, progress=progress, held=hold, clocks=clocks)
    except GiveUp:
        return {}
    except Exception:  # a fast-path bug must not cost a result: the library path reads it
        if os.environ.get("IMPPLAN_DEBUG"):
            raise
        return {}
    out: dict[str, Series] = {}
    for topic, read in columns.items():
        for key in keys_of[topic]:
            series = _series(key, specs[key], read, window, held=topic in hold)
            if series is not None:
                out[key] = dataclasses.replace(series, clock=clocks[topic])
    return out


# -- which topics -----------------------------------------------------------------------------


def layout_for(log: Log, topic: str) -> Layout | None:
    """The fixed layout of ``topic``'s messages, or None when the fast path cannot read them.

    The message definition the library decoder would use must be the standard one
    (compared field by field, nested types expanded, with the distribution's).
    """
    info = log.topics.get(topic)
    if info is None or info.msgtype not in KINDS_OF_TYPE:
        return None
    try:
        if log.format is LogFormat.MCAP:
            return _mcap_layout(log, topic, info.msgtype)
        conns = log._connections.get(topic, [])
        if not conns or any(c.msgtype != info.msgtype for c in conns):
            return None
        encoding = "ros1" if log.format is LogFormat.ROS1 else "cdr"
        store = log._reader.typestore
        lookup = store.fielddefs
    except Exception:  # anything unexpected in the definitions: the library decides
        return None
    return _checked(lookup, info.msgtype, encoding, signed=_signed_sec(lookup))


def _mcap_layout(log: Log, topic: str, msgtype: str) -> Layout | None:
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    channel, schema = log._channels[topic]
    if schema is None:
        return None
    text = schema.data.decode()
    if channel.message_encoding == "cdr" and schema.encoding in {"ros2msg", "ros2idl"}:
        from impplan_cli.logs.typestores import default_typestore, is_ros1

        types = get_types_from_idl(text) if schema.encoding == "ros2idl" else None
        parsed = types or get_types_from_msg(text, msgtype)
        # The library registers the schema's types into the distribution's store, which fails
        # where one of them is defined otherwise there. Standard types under their standard
        # names cannot be (tested for every ROS 2 distribution): a schema of those alone is
        # checked on its own; anything else the way the library does it.
        seen = {msgtype}
        try:
            signature(parsed, msgtype, seen=seen)
            alone = set(parsed) <= seen and not log._msg_dirs and not is_ros1(log._distro)
        except (KeyError, TypeError, ValueError, IndexError):  # it needs the store's types
            alone = False
        if alone:
            time_type = "builtin_interfaces/msg/Time"
            signed = _signed_sec(parsed) if time_type in seen else True  # (no stamp: unused)
            return _checked(parsed, msgtype, "cdr", signed=signed)
        store = default_typestore(log._distro, log._msg_dirs)
        store.register(parsed)  # (raises where the library would)
        return _checked(store.fielddefs, msgtype, "cdr", signed=_signed_sec(store.fielddefs))
    if channel.message_encoding == "ros1" and schema.encoding == "ros1msg":
        # mcap's ROS 1 decoder (genpy) reads the schema alone: unsigned seconds, lax sizes.
        lookup = _Chain(get_types_from_msg(text, msgtype), _Later(_noetic_fielddefs))
        layout = _checked(lookup, msgtype, "ros1", signed=False)
        if layout is None:
            return None
        return Layout(msgtype, "ros1", signed_sec=False, exact_size=False, ascii_strings=False)
    return None


def _noetic_fielddefs() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC).fielddefs


class _Chain:
    """Look a type up in ``first``, then in ``second``."""

    def __init__(self, first: Mapping[str, Any], second: Any) -> None:
        self.first, self.second = first, second

    def __getitem__(self, name: str) -> Any:
        return self.first[name] if name in self.first else self.second[name]


class _Later:
    """A type table built when a type is first looked up in it."""

    def __init__(self, build: Callable[[], Any]) -> None:
        self.build = build
        self.table: Any = None

    def __getitem__(self, name: str) -> Any:
        if self.table is None:
            self.table = self.build()
        return self.table[name]


def _signed_sec(lookup: Any) -> bool:
    fields = dict(lookup["builtin_interfaces/msg/Time"][1])
    return bool(fields["sec"][1][0] == "int32")


def _checked(lookup: Any, msgtype: str, encoding: str, *, signed: bool) -> Layout | None:
    """The layout when ``lookup``'s definition of ``msgtype`` is the standard one."""
    try:
        same = signature(lookup, msgtype) == STANDARD[encoding][msgtype]
    except (KeyError, TypeError, ValueError, IndexError):
        return None
    if not same:
        return None
    return Layout(msgtype, "ros1" if encoding == "ros1" else "cdr", signed_sec=signed)


# -- reading ----------------------------------------------------------------------------------


class _Column:
    """A growable array of rows, allocated once for the expected count."""

    def __init__(self, capacity: int) -> None:
        self.capacity = max(capacity, 1)
        self.data: Any = None
        self.n = 0
        self.reserved: Any = None

    def append(self, values: Any) -> None:
        m = len(values)
        if self.data is None:
            self.data = np.empty((max(self.capacity, m), *values.shape[1:]), values.dtype)
        elif values.shape[1:] != self.data.shape[1:]:
            raise _LengthChanged
        self._room(m)
        self.data[self.n : self.n + m] = values
        self.n += m

    def _room(self, m: int) -> None:
        """Grow the storage (doubling) to take ``m`` more rows."""
        if self.n + m > len(self.data):
            size = max(2 * len(self.data), self.n + m)
            grown = np.empty((size, *self.data.shape[1:]), dtype=self.data.dtype)
            grown[: self.n] = self.data[: self.n]
            self.data = grown

    def reserve(self, m: int, width: int) -> Any:
        """An (m, width) float64 block after the rows so far, for :meth:`commit` to keep;
        None when this column holds rows of another kind."""
        if self.data is None:
            self.data = np.empty((max(self.capacity, m), width), np.dtype("<f8"))
        elif self.data.shape[1:] != (width,) or self.data.dtype != np.dtype("<f8"):
            return None
        self._room(m)
        self.reserved = self.data[self.n : self.n + m]
        return self.reserved

    def commit(self, block: Any) -> bool:
        """Keep ``block`` when it is the one :meth:`reserve` gave last; False otherwise."""
        if block is None or block is not self.reserved:
            return False
        self.n += len(block)
        self.reserved = None
        return True

    def array(self) -> Any:
        return None if self.data is None else self.data[: self.n]


class _LengthChanged(Exception):
    """A vector's length changed between messages."""


class _Topic:
    """What has been read of one topic, in preallocated columns.

    Only the chosen time (header stamp or log time) and the values are kept. The
    library yields messages sorted by (storage file, log time, connection rank),
    ties in container order; while the messages arrive in that order (the usual
    case) nothing else is needed. Otherwise :meth:`finish` reads the order keys
    again in a second pass and sorts.
    """

    def __init__(self, layout: Layout, count: int, time: TimeSource, *, held: bool = False) -> None:
        self.layout = layout
        self.header_time = time == "header" and layout.msgtype in _STAMPED
        self.failed = False
        self.t = _Column(count)
        self.values = {kind: _Column(count) for kind in KINDS_OF_TYPE[layout.msgtype]}
        self.in_order = True
        self.last: tuple[int, int, int] | None = None
        # Held: only the first sample of each run of equal values is kept (see read_topics).
        self.held = held and len(self.values) == 1
        self.last_t: int | None = None
        self.last_row: Any = None
        self.clock = ClockCounter()

    def add(self, batch: Batch, topic: str) -> None:
        part = batch.topics[topic]
        n = len(part.log_ns)
        if n == 0:
            return
        sink = None if self.held else self._reserve
        cols = decode(batch.buf, part.start, part.length, self.layout, sink=sink)
        if cols is None:
            self.fail()
            return
        if self.header_time:
            assert cols.stamp_ns is not None
            t = np.where(cols.stamp_ns != 0, cols.stamp_ns, part.log_ns)
            self.clock.add(part.log_ns, cols.stamp_ns)
        else:
            t = part.log_ns
            self.clock.add(part.log_ns, None)
        self._check_order(batch.major, part.log_ns, part.minor)
        if self.held:
            self._add_held(t, cols)
            return
        self.t.append(t)
        try:
            for kind, column in self.values.items():
                values = getattr(cols, kind)
                if not column.commit(values):  # decoded in place, or copied here
                    column.append(values)
        except _LengthChanged:
            self.fail()  # the library says so

    def _reserve(self, kind: str, n: int, width: int) -> Any:
        column = self.values.get(kind)
        return None if column is None else column.reserve(n, width)

    def _add_held(self, t: Any, cols: Columns) -> None:
        """Append the samples whose values differ from the sample before them."""
        ((kind, column),) = self.values.items()
        values = getattr(cols, kind)
        backwards = np.any(t[1:] < t[:-1]) or (self.last_t is not None and t[0] < self.last_t)
        if not self.in_order or backwards:
            self.fail()  # a sort, or an error the library reports, needs every sample
            return
        # Equal bit for bit: -0.0 and 0.0 stay apart; a NaN is kept and reported as usual.
        bits = np.ascontiguousarray(values).view(np.uint8).reshape(len(t), -1)
        keep = np.empty(len(t), bool)
        keep[1:] = np.any(bits[1:] != bits[:-1], axis=1)
        last = self.last_row
        keep[0] = last is None or last.shape != bits[0].shape or bool(np.any(last != bits[0]))
        self.last_t, self.last_row = int(t[-1]), bits[-1].copy()
        self.t.append(t[keep])
        try:
            column.append(values[keep])
        except _LengthChanged:
            self.fail()

    def _check_order(self, major: int, log_ns: Any, minor: Any) -> None:
        minor = np.zeros(len(log_ns), np.int64) if minor is None else minor
        if self.in_order:
            if self.last is not None and (major, int(log_ns[0]), int(minor[0])) < self.last:
                self.in_order = False
            step = log_ns[1:] - log_ns[:-1]
            if np.any(step < 0) or np.any((step == 0) & (minor[1:] < minor[:-1])):
                self.in_order = False
        self.last = (major, int(log_ns[-1]), int(minor[-1]))

    def fail(self) -> None:
        self.failed = True
        self.t = _Column(0)
        self.values = {}

    def finish(self, keys: Callable[[], tuple[Any, Any, Any]]) -> tuple[Any, Columns]:
        """Times and values of all messages in the library's order.

        Args:
            keys: Reads (major, log time, minor) of every message again, in arrival order.
        """
        t = self.t.array()
        if t is None:
            return np.zeros(0, np.int64), Columns()
        values = {kind: column.array() for kind, column in self.values.items()}
        if not self.in_order:
            major, log_ns, minor = keys()
            if len(log_ns) != len(t):
                raise GiveUp
            order = np.lexsort((np.arange(len(t)), minor, log_ns, major))
            t = t[order]
            values = {kind: v[order] for kind, v in values.items()}
        return t, Columns(**values)


_STAMPED = frozenset(KINDS_OF_TYPE) - {FLOAT64_ARRAY, STRING}


def _order_keys(log: Log, topic: str) -> tuple[Any, Any, Any]:
    """(major, log time, minor) of every message of ``topic``, in arrival order."""
    majors, stamps, minors = [], [], []
    for batch in batches(log, [topic]):
        part = batch.topics.get(topic)
        if part is None or len(part.log_ns) == 0:
            continue
        n = len(part.log_ns)
        majors.append(np.full(n, batch.major, np.int64))
        stamps.append(part.log_ns)
        minors.append(part.minor if part.minor is not None else np.zeros(n, np.int64))
    if not stamps:
        return (np.zeros(0, np.int64),) * 3
    return np.concatenate(majors), np.concatenate(stamps), np.concatenate(minors)


def read_topics(
    log: Log,
    layouts: Mapping[str, Layout],
    *,
    time: TimeSource = "header",
    progress: Callable[[int, int], None] | None = None,
    held: Collection[str] = (),
    clocks: dict[str, Clock] | None = None,
) -> dict[str, tuple[Any, Columns]]:
    """Read the topics of ``layouts`` from the log in one pass.

    A ``held`` topic (a signal read by zero-order hold, like gains) keeps only the first
    sample of each run of equal values: the hold of what is kept is the hold of every
    sample, at any time. A held topic whose samples come out of order, or whose stamps go
    backwards, is left to the library path.

    Returns:
        Per topic that could be read: its times (header stamps or log times, as
        ``time`` says) and values, in the library's order. ``clocks``, where given, gets
        each such topic's :class:`~impplan_cli.signals.clock.Clock`.

    Raises:
        GiveUp: The container is not one the fast path reads exactly.
    """
    topics = {
        t: _Topic(layout, log.topics[t].count, time, held=t in held)
        for t, layout in layouts.items()
    }
    total = sum(log.topics[t].count for t in layouts)
    done = 0
    for batch in run_ahead(batches(log, list(layouts))):
        for name, part in batch.topics.items():
            topic = topics.get(name)
            done += len(part.log_ns)
            if topic is not None and not topic.failed:
                topic.add(batch, name)
        if all(t.failed for t in topics.values()):
            break
        if progress is not None:
            progress(min(done, total), total)
    out = {
        name: topic.finish(functools.partial(_order_keys, log, name))
        for name, topic in topics.items()
        if not topic.failed
    }
    if clocks is not None:
        clocks.update({name: topics[name].clock.clock() for name in out})
    return out


def topic_log_times(log: Log) -> dict[str, Any] | None:
    """Every topic's log times (int64 ns) in the order ``log.messages()`` yields them.

    Reads the containers in bulk as :func:`extract_fast` does (every record is
    located and checked, chunks are decompressed and CRC-checked as the library
    does), without decoding any message. Returns None when the fast path cannot
    read the container exactly; the caller then iterates ``log.messages()``.
    """
    parts: dict[str, list[tuple[int, Any]]] = {name: [] for name in log.topics}
    try:
        for batch in batches(log, list(log.topics)):
            for name, part in batch.topics.items():
                parts[name].append((batch.major, part.log_ns))
    except GiveUp:
        return None
    except Exception:  # a fast-path bug must not cost a result: the library path reads it
        if os.environ.get("IMPPLAN_DEBUG"):
            raise
        return None
    out: dict[str, Any] = {}
    for name, pieces in parts.items():
        if not pieces:
            out[name] = np.zeros(0, np.int64)
            continue
        times = np.concatenate([t for _, t in pieces])
        major = np.concatenate([np.full(len(t), m, np.int64) for m, t in pieces])
        out[name] = times[np.lexsort((times, major))]
    return out


def batches(log: Log, topics: list[str]) -> Iterator[Batch]:
    """The container's batches holding the messages of ``topics``.

    Raises:
        GiveUp: A container variant the fast path does not read (e.g. per-message
            compressed ROS 2 bags, MCAP without message indexes).
    """
    fmt = log.format
    if fmt is LogFormat.MCAP:
        from impplan_cli.logs.fast.mcap import mcap_batches

        summary = log._reader.get_summary()
        channels = {c.id: c.topic for c in summary.channels.values() if c.topic in topics}
        check = bool(getattr(log._reader, "_validate_crcs", True))
        yield from mcap_batches(log._stream, summary, channels, check_crc=check)
    elif fmt is LogFormat.ROS1:
        from impplan_cli.logs.fast.ros1 import ros1_batches

        reader = log._reader.readers[0]
        conns = {c.id: (t, rank) for t in topics for rank, c in enumerate(log._connections[t])}
        with open(reader.path, "rb") as stream:
            yield from ros1_batches(stream, reader, conns)
    else:
        yield from _rosbag2_batches(log, topics)


def _rosbag2_batches(log: Log, topics: list[str]) -> Iterator[Batch]:
    bag = log._reader.readers[0].storage
    if getattr(bag, "metadata", None) is None or bag.metadata.compression_mode == "message":
        raise GiveUp
    wanted = {(c.topic, c.msgtype) for t in topics for c in log._connections[t]}
    for major, storage in enumerate(getattr(bag, "storages", None) or [bag]):
        ids = {c.id: c.topic for c in storage.connections if (c.topic, c.msgtype) in wanted}
        if not ids:
            continue
        if log.format is LogFormat.ROS2_SQLITE3:
            from impplan_cli.logs.fast.sqlite import sqlite_batches

            yield from sqlite_batches(storage.path, ids, major=major)
        else:
            from impplan_cli.logs.fast.mcap import mcap_batches, summary_of

            with open(storage.path, "rb") as stream:
                summary = summary_of(stream)
                if summary is None:
                    raise GiveUp
                names = set(ids.values())
                channels = {c.id: c.topic for c in summary.channels.values() if c.topic in names}
                yield from mcap_batches(stream, summary, channels, check_crc=True, major=major)


# -- signals ----------------------------------------------------------------------------------


def _series(
    key: str,
    spec: SignalSpec,
    read: tuple[Any, Columns],
    window: Window | None,
    *,
    held: bool = False,
) -> Series | None:
    """The signal as the library path builds it, or None where the library would raise or,
    for a ``held`` topic (runs of equal values kept once), where samples were skipped: the
    library path then counts them one by one."""
    from impplan_cli.signals.series import StampedPoses, StampedTexts, StampedTwists, StampedVectors

    t_ns, cols = read
    kind = KIND[key]
    if len(t_ns) == 0 or (len(t_ns) > 1 and np.any(t_ns[1:] < t_ns[:-1])):
        return None
    if kind == "text":
        return None if cols.text is None else StampedTexts(t_ns, tuple(cols.text.tolist()))
    found = {"pose": cols.pose, "twist": cols.twist, "vector": cols.vector}.get(kind)
    if found is None:
        return None
    screened = screen(kind, t_ns, found, window)
    if screened.bad_row is not None or (held and screened.skipped):
        return None
    values, skipped = screened.values, screened.skipped
    if kind == "pose":
        return StampedPoses(t_ns, values[:, :3], values[:, 3:], skipped)
    if kind == "twist":
        return StampedTwists(t_ns, values[:, :3], values[:, 3:], spec.frame or "world", skipped)
    return StampedVectors(t_ns, values, skipped)
