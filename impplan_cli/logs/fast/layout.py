"""Fixed-layout message fields gathered with numpy from many serialised messages at once.

A batch is one ``uint8`` buffer holding many serialised messages, with each
message's start and length in it. :func:`decode` reads the header stamp and the
pose, twist or vector numbers of all of them with a few vectorised gathers.
String fields (``frame_id``) make offsets vary per message; CDR aligns the
fields that follow them relative to the payload start after the 4-byte
encapsulation header, ROS 1 does not align and has a ``seq`` in the header.

:func:`decode` returns None whenever the bytes are not exactly what the library
decoders would accept (a wrong encapsulation, a string running past the end, a
size mismatch, a vector whose length changes, non-ASCII strings the library
would have to decode), so the caller leaves the topic to the library path.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from impplan_cli.logs.fast.batch import find_runs, gather_bytes, gather_fields

Encoding = Literal["cdr", "ros1"]
U8Array = NDArray[np.uint8]
IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
FLOAT64_ARRAY = "std_msgs/msg/Float64MultiArray"
STRING = "std_msgs/msg/String"

KINDS_OF_TYPE: dict[str, frozenset[str]] = {
    POSE_STAMPED: frozenset({"pose"}),
    TWIST_STAMPED: frozenset({"twist"}),
    ODOMETRY: frozenset({"pose", "twist"}),
    FLOAT64_ARRAY: frozenset({"vector"}),
    STRING: frozenset({"text"}),
}
"""The types the fast path reads and the signal kinds each gives."""

_COV = 36 * 8  # bytes of a 6x6 float64 covariance


@dataclass(frozen=True)
class Layout:
    """How to read one topic's messages.

    Attributes:
        msgtype: One of :data:`KINDS_OF_TYPE`.
        encoding: ``cdr`` (little-endian CDR with encapsulation header) or ``ros1``.
        signed_sec: Whether the header's seconds are int32 (else uint32).
        exact_size: Require the message to end where the library decoder stops
            (rosbags checks it; mcap's ROS 1 decoder ignores trailing bytes).
        ascii_strings: Require string fields to be ASCII (rosbags decodes them as
            strict UTF-8; anything else is left to it).
    """

    msgtype: str
    encoding: Encoding
    signed_sec: bool = True
    exact_size: bool = True
    ascii_strings: bool = True


@dataclass(frozen=True)
class Columns:
    """Fields of a batch of messages.

    Attributes:
        stamp_ns: (n,) header stamps, integer ns, or None for types without a header.
        pose: (n, 7) x, y, z, qx, qy, qz, qw, or None.
        twist: (n, 6) vx, vy, vz, wx, wy, wz, or None.
        vector: (n, k) numbers of a Float64MultiArray, or None.
        text: (n,) object array of the str of std_msgs/String messages, or None.
    """

    stamp_ns: IntArray | None = None
    pose: FloatArray | None = None
    twist: FloatArray | None = None
    vector: FloatArray | None = None
    text: NDArray[np.object_] | None = None


class _Invalid(Exception):
    """The bytes are not what the layout expects: leave the topic to the library."""


Sink = Callable[[str, int, int], FloatArray | None]
"""``sink(kind, n, k)``: an (n, k) float64 C-contiguous array to write the ``kind`` column of
the next n messages into (``pose``, ``twist`` or ``vector``), or None for a new array."""


def decode(
    buf: U8Array, start: IntArray, length: IntArray, layout: Layout, *, sink: Sink | None = None
) -> Columns | None:
    """Gather the fields of the messages at ``buf[start[i] : start[i] + length[i]]``.

    Args:
        buf: The batch's bytes.
        start: (n,) message starts in ``buf``.
        length: (n,) message lengths in bytes.
        layout: The topic's layout.
        sink: Where messages of one size (the usual case) have their numbers copied to,
            straight from ``buf``; the columns returned are then those arrays.

    Returns:
        The columns, or None when any message does not fit the layout exactly.
    """
    start = np.asarray(start, dtype=np.int64)
    length = np.asarray(length, dtype=np.int64)
    end = start + length
    if layout.msgtype == STRING:
        return _decode_strings(buf, start, length, layout)
    if len(start) and np.all(length == length[0]):
        if int(start.min()) < 0 or int(end.max()) > len(buf):
            return None
        fixed = _decode_fixed_vector if layout.msgtype == FLOAT64_ARRAY else _decode_fixed
        uniform = fixed(buf, start, int(length[0]), layout, sink)
        if uniform is not None:
            return uniform
    reader = _Reader(buf, end, layout)
    try:
        if layout.encoding == "cdr":
            return _decode_cdr(reader, start, layout)
        return _decode_ros1(reader, start, layout)
    except _Invalid:
        return None


class _Reader:
    """Bounds-checked vectorised reads from one buffer."""

    def __init__(self, buf: U8Array, end: IntArray, layout: Layout) -> None:
        self.buf = buf
        self.end = end
        self.layout = layout

    def subset(self, mask: NDArray[np.bool_]) -> _Reader:
        """A reader for the messages selected by ``mask``."""
        return _Reader(self.buf, self.end[mask], self.layout)

    def need(self, pos: IntArray, size: int | IntArray) -> None:
        if len(pos) and np.any(pos + size > self.end):
            raise _Invalid

    def bytes_at(self, pos: IntArray, size: int) -> U8Array:
        self.need(pos, size)
        return gather_bytes(self.buf, pos, size)

    def u32(self, pos: IntArray) -> IntArray:
        return self.bytes_at(pos, 4).view("<u4")[:, 0].astype(np.int64)

    def stamp(self, pos: IntArray) -> IntArray:
        """A ROS time at ``pos`` (sec, nanosec) in integer ns."""
        raw = self.bytes_at(pos, 8)
        sec = raw.view("<i4" if self.layout.signed_sec else "<u4")[:, 0].astype(np.int64)
        nsec = raw.view("<u4")[:, 1].astype(np.int64)
        out: IntArray = sec * 1_000_000_000 + nsec
        return out

    def f64(self, pos: IntArray, k: int) -> FloatArray:
        """``k`` consecutive little-endian float64 at each ``pos`` (any alignment)."""
        self.need(pos, 8 * k)
        n = len(pos)
        out = np.empty((n, k), dtype=np.float64)
        if n == 0:
            return out
        residue = pos & 7
        cols = np.arange(k)
        first = int(residue[0])
        groups: list[tuple[int, Any]]
        if np.all(residue == first):
            groups = [(first, slice(None))]
        else:
            groups = [(r, residue == r) for r in range(8)]
        size = len(self.buf)
        for r, mask in groups:
            words = self.buf[r : r + (size - r) // 8 * 8].view("<f8")
            idx = (pos[mask] - r) >> 3
            if len(idx):
                out[mask] = words[idx[:, None] + cols]
        return out

    def string(self, pos: IntArray, *, cdr: bool) -> IntArray:
        """Skip a string at ``pos`` (uint32 length, then bytes); returns the position after it."""
        n_bytes = self.u32(pos)
        if cdr and len(n_bytes) and np.any(n_bytes == 0):
            raise _Invalid  # a CDR string holds at least its NUL
        after: IntArray = pos + 4 + n_bytes
        self.need(pos + 4, n_bytes)
        if cdr and len(pos) and np.any(self.buf[after - 1]):
            raise _Invalid  # no terminating NUL: rosbags refuses the string
        if self.layout.ascii_strings:
            self._check_ascii(pos + 4, n_bytes - 1 if cdr else n_bytes)
        return after

    def _check_ascii(self, pos: IntArray, n_bytes: IntArray) -> None:
        if len(pos) == 0:
            return
        longest = int(n_bytes.max())
        if longest <= 0:
            return
        if int(n_bytes.min()) == longest:
            chars = self.buf[pos[:, None] + np.arange(longest)]
        else:
            offsets = np.repeat(pos - np.cumsum(n_bytes) + n_bytes, n_bytes)
            chars = self.buf[offsets + np.arange(len(offsets))]
        if chars.size and int(chars.max()) >= 0x80:
            raise _Invalid

    def check_end(self, pos: IntArray, slack: int) -> None:
        """The messages end at ``pos`` (up to ``slack`` padding bytes), or later when lax."""
        if len(pos) == 0:
            return
        if np.any(pos > self.end):
            raise _Invalid
        if self.layout.exact_size and np.any(self.end - pos > slack):
            raise _Invalid


def _align(pos: IntArray, origin: IntArray, size: int) -> IntArray:
    out: IntArray = origin + ((pos - origin + size - 1) & -size)
    return out


def _decode_cdr(r: _Reader, start: IntArray, layout: Layout) -> Columns:
    head = r.bytes_at(start, 4)
    if len(head) and (np.any(head[:, 0] != 0) or np.any(head[:, 1] != 1)):
        raise _Invalid  # only little-endian plain CDR
    origin = start + 4
    msgtype = layout.msgtype
    if msgtype == FLOAT64_ARRAY:
        data, count = _cdr_vector(r, origin)
        return Columns(vector=r.f64(data, count))
    stamp = r.stamp(origin)
    pos = r.string(origin + 8, cdr=True)
    if msgtype == ODOMETRY:
        pos = r.string(_align(pos, origin, 4), cdr=True)
    body = _align(pos, origin, 8)
    return _fixed_body(r, body, stamp, msgtype, slack=3)


def _decode_ros1(r: _Reader, start: IntArray, layout: Layout) -> Columns:
    msgtype = layout.msgtype
    if msgtype == FLOAT64_ARRAY:
        data, count = _ros1_vector(r, start)
        return Columns(vector=r.f64(data, count))
    stamp = r.stamp(start + 4)
    pos = r.string(start + 12, cdr=False)
    if msgtype == ODOMETRY:
        pos = r.string(pos, cdr=False)
    return _fixed_body(r, pos, stamp, msgtype, slack=0)


def _fixed_body(
    r: _Reader, body: IntArray, stamp: IntArray, msgtype: str, *, slack: int
) -> Columns:
    if msgtype == POSE_STAMPED:
        r.check_end(body + 56, slack)
        return Columns(stamp_ns=stamp, pose=r.f64(body, 7))
    if msgtype == TWIST_STAMPED:
        r.check_end(body + 48, slack)
        return Columns(stamp_ns=stamp, twist=r.f64(body, 6))
    if msgtype == ODOMETRY:
        twist = body + 56 + _COV
        r.check_end(twist + 48 + _COV, slack)
        return Columns(stamp_ns=stamp, pose=r.f64(body, 7), twist=r.f64(twist, 6))
    raise _Invalid


def _same_count(count: IntArray) -> int:
    if len(count) == 0:
        return 0
    k = int(count[0])
    if k == 0 or np.any(count != k):
        raise _Invalid  # empty or changing length: the library says what is wrong
    return k


def _cdr_vector(r: _Reader, origin: IntArray) -> tuple[IntArray, int]:
    """Float64MultiArray: dims (label, size, stride), data_offset, then the float64 sequence."""
    n_dims = r.u32(origin)
    pos = origin + 4
    for d in range(int(n_dims.max()) if len(n_dims) else 0):
        has = n_dims > d
        label_end = r.subset(has).string(pos[has], cdr=True)
        moved = pos.copy()
        moved[has] = _align(label_end, origin[has], 4) + 8
        pos = moved
    pos = pos + 4  # data_offset (pos stays 4-aligned)
    count = r.u32(pos)
    k = _same_count(count)
    data = _align(pos + 4, origin, 8)
    r.check_end(data + 8 * k, 3)
    return data, k


def _ros1_vector(r: _Reader, start: IntArray) -> tuple[IntArray, int]:
    n_dims = r.u32(start)
    pos = start + 4
    for d in range(int(n_dims.max()) if len(n_dims) else 0):
        has = n_dims > d
        moved = pos.copy()
        moved[has] = r.subset(has).string(pos[has], cdr=False) + 8
        pos = moved
    pos = pos + 4
    count = r.u32(pos)
    k = _same_count(count)
    data = pos + 4
    r.check_end(data + 8 * k, 0)
    return data, k


def _decode_strings(
    buf: U8Array, start: IntArray, length: IntArray, layout: Layout
) -> Columns | None:
    """std_msgs/String, one message at a time: such topics carry few messages (events).

    The text is decoded as strict UTF-8, as rosbags does; anything else (a missing NUL in
    CDR, a length past the end, trailing bytes the library would reject, text that is not
    UTF-8) is left to the library.
    """
    texts = np.empty(len(start), dtype=object)
    cdr = layout.encoding == "cdr"
    head = 8 if cdr else 4
    for i, (s, n) in enumerate(zip(start.tolist(), length.tolist(), strict=True)):
        if s < 0 or s + n > len(buf) or n < head:
            return None
        raw = buf[s : s + n].tobytes()
        if cdr and (raw[0] != 0 or raw[1] != 1):
            return None  # only little-endian plain CDR
        size = int.from_bytes(raw[head - 4 : head], "little")
        stop = head + size
        if stop > n or (cdr and (size == 0 or raw[stop - 1] != 0)):
            return None
        if layout.exact_size and n - stop > (3 if cdr else 0):
            return None
        try:
            texts[i] = raw[head : stop - 1 if cdr else stop].decode("utf-8")
        except UnicodeDecodeError:
            return None
    return Columns(text=texts)


# -- one layout for the whole batch ----------------------------------------------------------


COMPACT_BYTES = 256
"""Fixed-size messages up to this size are copied out whole before their fields are read."""


def _decode_fixed(
    buf: U8Array, start: IntArray, size: int, layout: Layout, sink: Sink | None
) -> Columns | None:
    """All messages ``size`` bytes long; None unless their strings all have one length too.

    Then every field sits at the same offset in each message, and all are copied
    straight from the buffer as columns (see :func:`gather_fields`).
    """
    cdr = layout.encoding == "cdr"
    origin = 4 if cdr else 0
    runs = find_runs(start)
    if size <= COMPACT_BYTES and runs is not None:
        # The messages copied out once, side by side: the checks and fields below then read a
        # compact copy (in cache) rather than the batch's scattered lines, once each.
        (packed,) = gather_fields(buf, start, [(0, "u1", size)], runs)
        buf, start = packed.reshape(-1), np.arange(len(start), dtype=np.int64) * size
        runs = [(0, len(start), size)]

    def fields(*wanted: tuple[int, str, int], out: Sequence[Any] = ()) -> list[Any]:
        return gather_fields(buf, start, wanted, runs, out=out)

    if cdr:
        (head,) = fields((0, "u1", 2))
        if np.any(head[:, 0] != 0) or np.any(head[:, 1] != 1):
            return None
    at = origin + 8 if cdr else 12  # frame_id
    chars: list[tuple[int, str, int]] = []
    for _ in range(2 if layout.msgtype == ODOMETRY else 1):  # then child_frame_id
        if at + 4 > size:
            return None
        (lengths,) = fields((at, "<u4", 1))
        n_bytes = int(lengths[0, 0])
        if np.any(lengths != n_bytes) or (cdr and n_bytes == 0) or at + 4 + n_bytes > size:
            return None
        if cdr and np.any(fields((at + 3 + n_bytes, "u1", 1))[0]):  # rosbags wants the NUL
            return None
        chars.append((at + 4, "u1", n_bytes - (1 if cdr else 0)))
        at += 4 + n_bytes
        if cdr:  # the next string is 4-aligned, the numbers 8-aligned
            at = origin + ((at - origin + 3) & -4)
    body = origin + ((at - origin + 7) & -8) if cdr else at
    n_pose = 7 if layout.msgtype in (POSE_STAMPED, ODOMETRY) else 0
    n_twist = 6 if layout.msgtype in (TWIST_STAMPED, ODOMETRY) else 0
    twist_at = body + 8 * n_pose + (_COV if layout.msgtype == ODOMETRY else 0)
    end = twist_at + 8 * n_twist + (_COV if layout.msgtype == ODOMETRY else 0)
    if end > size or (layout.exact_size and size - end > (3 if cdr else 0)):
        return None
    wanted = [(origin if cdr else 4, "<u4", 2), (body, "<f8", n_pose), (twist_at, "<f8", n_twist)]
    texts = [c for c in chars if c[2] > 0] if layout.ascii_strings else []
    out: list[FloatArray | None] = [None] * len(wanted)
    if sink is not None:
        out[1] = sink("pose", len(start), n_pose) if n_pose else None
        out[2] = sink("twist", len(start), n_twist) if n_twist else None
    stamp_raw, pose, twist, *text_raw = fields(*wanted, *texts, out=out)
    if any(int(t.max()) >= 0x80 for t in text_raw if t.size):
        return None
    sec = stamp_raw.view("<i4" if layout.signed_sec else "<u4")[:, 0].astype(np.int64)
    stamp = sec * 1_000_000_000 + stamp_raw[:, 1].astype(np.int64)
    return Columns(stamp_ns=stamp, pose=pose if n_pose else None, twist=twist if n_twist else None)


def _decode_fixed_vector(
    buf: U8Array, start: IntArray, size: int, layout: Layout, sink: Sink | None
) -> Columns | None:
    """Float64MultiArray messages all ``size`` bytes long with one and the same layout.

    The first message's layout (dimensions, ``data_offset``, count) is read; when every
    message's bytes up to its numbers are those of the first, the numbers sit at the same
    offset in each (CDR: 8-aligned; ROS 1: unaligned), and are copied as one (n, k) column.
    None otherwise, or when the size does not match the count (the general decoder then
    reads or refuses them).
    """
    cdr = layout.encoding == "cdr"
    s0 = int(start[0])
    found = _vector_prefix(buf[s0 : s0 + size].tobytes(), layout)
    if found is None:
        return None
    data_at, k = found
    slack = size - data_at - 8 * k
    if k <= 0 or slack < 0 or (layout.exact_size and slack > (3 if cdr else 0)):
        return None
    runs = find_runs(start)
    (prefix,) = gather_fields(buf, start, [(0, "u1", data_at)], runs)
    if np.any(prefix != prefix[0]):
        return None
    out = [sink("vector", len(start), k) if sink is not None else None]
    (vector,) = gather_fields(buf, start, [(data_at, "<f8", k)], runs, out=out)
    return Columns(vector=vector)


def _vector_prefix(raw: bytes, layout: Layout) -> tuple[int, int] | None:
    """Where the numbers of one serialised Float64MultiArray start, and how many there are;
    None for anything the library might read otherwise (not plain little-endian CDR, a
    label without its NUL or not UTF-8, or not ASCII where the layout wants that)."""
    cdr = layout.encoding == "cdr"
    origin = 4 if cdr else 0
    if cdr and raw[:2] != b"\x00\x01":
        return None

    def u32(at: int) -> int:
        if at + 4 > len(raw):
            raise IndexError
        return int.from_bytes(raw[at : at + 4], "little")

    def aligned(at: int, width: int) -> int:
        return origin + ((at - origin + width - 1) & -width) if cdr else at

    try:
        n_dims, at = u32(origin), origin + 4
        if n_dims > len(raw) // 12:
            return None
        for _ in range(n_dims):
            at = aligned(at, 4)
            n_bytes, at = u32(at), at + 4
            if at + n_bytes > len(raw) or (cdr and (n_bytes == 0 or raw[at + n_bytes - 1] != 0)):
                return None
            label = raw[at : at + n_bytes - (1 if cdr else 0)]
            label.decode("utf-8")
            if layout.ascii_strings and not label.isascii():
                return None
            at = aligned(at + n_bytes, 4) + 8  # size, stride
        at = aligned(at, 4) + 4  # data_offset
        count, at = u32(at), at + 4
    except (IndexError, UnicodeDecodeError):
        return None
    return aligned(at, 8), count
