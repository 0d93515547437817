"""ROS 1 bag chunks in bulk.

rosbags has already read the bag's index section (connections, chunk infos,
chunk positions and their decompressors) when the log was opened; this module
reads each chunk with the index data records that follow it (nearby uncompressed
chunks up to a batch's size in one call, straight into the batch's buffer),
decompresses it with rosbags' own decompressor, and locates the message data
records of the wanted connections through the index data with numpy.

Order: rosbags sorts each connection's index entries by time (stable; chunks in
index order, entries in file order) and merges the connections by time, ties in
the order the connections were asked for. The messages are collected in that
file order and tagged with their connection's rank, so a stable sort by (time,
rank) at the end reproduces it.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import itertools
import os
import re
import struct
from collections.abc import Iterator, Mapping
from typing import Any, BinaryIO

import numpy as np

from impplan_cli.logs.fast import batch as fast_batch
from impplan_cli.logs.fast.batch import (
    Batch,
    GiveUp,
    IntArray,
    TopicPart,
    U8Array,
    concat_parts,
    gather_fields,
    prefetch,
)

_MSGDATA = 2
_CONNECTION = 7
_IDXDATA = 4
_IDX_SLACK = 128  # bytes of an index data record beyond its 12-byte entries


def parse_header(raw: bytes | memoryview, at: int) -> tuple[dict[str, bytes], dict[str, int], int]:
    """A record header at ``at``: fields, each value's offset from ``at``, and its length.

    Raises:
        GiveUp: Malformed.
    """
    try:
        (size,) = struct.unpack_from("<I", raw, at)
        fields: dict[str, bytes] = {}
        where: dict[str, int] = {}
        pos = at + 4
        end = pos + size
        while pos < end:
            (flen,) = struct.unpack_from("<I", raw, pos)
            item = bytes(raw[pos + 4 : pos + 4 + flen])
            name, sep, value = item.partition(b"=")
            if not sep or pos + 4 + flen > end:
                raise GiveUp
            key = name.decode()
            fields[key] = value
            where[key] = pos + 4 + len(name) + 1 - at
            pos += 4 + flen
    except (struct.error, UnicodeDecodeError):
        raise GiveUp from None
    if pos != end:
        raise GiveUp
    return fields, where, size


def ros1_batches(
    stream: BinaryIO, reader: Any, conns: Mapping[int, tuple[str, int]]
) -> Iterator[Batch]:
    """Batches of the messages of ``conns`` (connection id -> (topic, rank)) in file order.

    Args:
        stream: The bag file.
        reader: rosbags' opened ``rosbag1.Reader`` of it.
        conns: The wanted connections with their topic and tie-break rank.

    Raises:
        GiveUp: Anything other than the records rosbags would read.
    """
    found = dict.fromkeys(conns, 0)
    template: dict[int, tuple[int, int, int, int]] = {}
    chunks = [i for i in reader.chunk_infos if any(c in conns for c in i.connection_counts)]
    groups = _groups(reader, chunks)
    loaded: Iterator[_Loaded] = (
        map(functools.partial(_load, stream, reader), groups)  # one read per batch
        if all(_is_plain(reader, g[0]) for g in groups)  # (only uncompressed ones are grouped)
        else prefetch(groups, functools.partial(_load, stream, reader))
    )
    pending = _Pending(conns, template)
    for buf, pieces in loaded:
        for at, size, entries in pieces:
            for cid, (_, offsets) in entries.items():
                if cid in conns:
                    found[cid] += len(offsets)
                    if cid not in template and len(offsets):
                        template[cid] = _template(buf[at : at + size].data, int(offsets[0]))
        if pending.size and pending.size + len(buf) > fast_batch.BATCH_BYTES:
            yield pending.take()
        pending.add(buf, pieces)
    if pending.size:
        yield pending.take()
    counts = {c.id: c.msgcount for c in reader.connections}
    if any(found[cid] != counts.get(cid) for cid in conns):
        raise GiveUp


_Piece = tuple[int, int, dict[int, tuple[IntArray, IntArray]]]
"""A chunk's data in a loaded buffer: its offset, its size, and its index entries."""
_Loaded = tuple[U8Array, list[_Piece]]
_GAP = 1 << 16
"""Bytes of unwanted records between two chunks that are still read past, not sought over."""


def _is_plain(reader: Any, info: Any) -> bool:
    from rosbags.rosbag1.reader import Compression, decompressors

    return bool(reader.chunks[info.pos].decompressor is decompressors[Compression.NONE.value])


def _region(reader: Any, info: Any) -> tuple[int, int]:
    """Where a chunk's data starts, and the most its data and index data records can end at."""
    chunk = reader.chunks[info.pos]
    index = sum(_IDX_SLACK + 12 * n for n in info.connection_counts.values())
    return chunk.datapos, chunk.datapos + chunk.datasize + index


def _data_end(reader: Any, info: Any) -> int:
    chunk = reader.chunks[info.pos]
    return int(chunk.datapos + chunk.datasize)


def _groups(reader: Any, chunks: list[Any]) -> list[list[Any]]:
    """The chunks in groups loaded at once: runs of nearby uncompressed chunks up to a
    batch's size (read in one call, no copy to join them), a compressed chunk alone."""
    groups: list[list[Any]] = []
    begin = end = -1
    for info in chunks:
        at, stop = _region(reader, info)
        plain = _is_plain(reader, info)
        group = groups[-1] if groups else None
        if (
            group is not None
            and plain
            and _is_plain(reader, group[-1])
            and _data_end(reader, group[-1]) <= at <= end + _GAP
            and stop - begin <= fast_batch.BATCH_BYTES
        ):
            group.append(info)
            end = max(end, stop)
            continue
        groups.append([info])
        begin, end = at, stop
    return groups


def _load(stream: BinaryIO, reader: Any, group: list[Any]) -> _Loaded:
    """The bytes of a group of chunks (decompressed) and where each chunk's data lies."""
    begin, _ = _region(reader, group[0])
    end = max(_region(reader, info)[1] for info in group)
    stream.seek(begin)
    raw = stream.read(end - begin)
    pieces: list[_Piece] = []
    for info in group:
        chunk = reader.chunks[info.pos]
        at, stop = (x - begin for x in _region(reader, info))
        if len(raw) < at + chunk.datasize:
            raise GiveUp
        entries = _index_data(raw, at + chunk.datasize, len(info.connection_counts), stop)
        pieces.append((at, chunk.datasize, entries))
    if _is_plain(reader, group[0]):  # (a group of several is uncompressed)
        return np.frombuffer(raw, dtype=np.uint8), pieces
    ((_, size, entries),) = pieces
    try:
        data = reader.chunks[group[0].pos].decompressor(memoryview(raw)[:size])
    except Exception:  # corrupt: the library says so
        raise GiveUp from None
    buf = np.frombuffer(data, dtype=np.uint8)
    return buf, [(0, len(buf), entries)]


class _Pending:
    """Chunks and their index entries, located as one batch at a time.

    Locating and checking the message records once per batch of chunks (not per chunk)
    keeps the number of numpy calls low; each entry keeps its own chunk's bounds, which
    its record must lie within, as when rosbags reads the chunk alone.
    """

    def __init__(
        self, conns: Mapping[int, tuple[str, int]], template: dict[int, tuple[int, int, int, int]]
    ) -> None:
        self.conns = conns
        self.template = template
        self.pieces: list[U8Array] = []
        self.entries: dict[int, list[tuple[IntArray, IntArray, int, int]]] = {}
        self.size = 0

    def add(self, buf: U8Array, pieces: list[_Piece]) -> None:
        """Add a loaded buffer: its chunks' offsets and sizes, and their index entries
        (offsets within each chunk's data)."""
        for at, size, entries in pieces:
            lo = self.size + at
            for cid, (times, offsets) in entries.items():
                if cid in self.conns and len(offsets):
                    if offsets.min() < 0:
                        raise GiveUp
                    self.entries.setdefault(cid, []).append((times, offsets + lo, lo, lo + size))
        self.pieces.append(buf)
        self.size += len(buf)

    def take(self) -> Batch:
        buf = self.pieces[0] if len(self.pieces) == 1 else np.concatenate(self.pieces)
        parts: dict[str, list[TopicPart]] = {}
        for cid, chunks in self.entries.items():
            times = np.concatenate([c[0] for c in chunks])
            offsets = np.concatenate([c[1] for c in chunks])
            bounds = np.array([(c[2], c[3]) for c in chunks], dtype=np.int64)
            counts = [len(c[0]) for c in chunks]
            topic, rank = self.conns[cid]
            part = _messages(buf, times, offsets, bounds, counts, cid, rank, self.template)
            parts.setdefault(topic, []).append(part)
        self.pieces, self.entries, self.size = [], {}, 0
        return Batch(buf, {t: concat_parts(p) for t, p in parts.items()})


def _index_data(
    raw: bytes, at: int, n_records: int, limit: int
) -> dict[int, tuple[IntArray, IntArray]]:
    """The index data records after a chunk (within ``raw[at:limit]``): per connection, entry
    times (ns) and offsets."""
    out: dict[int, tuple[IntArray, IntArray]] = {}
    for _ in range(n_records):
        fields, _, hsize = parse_header(raw, at)
        try:
            op, ver = fields["op"], fields["ver"]
            (cid,) = struct.unpack("<I", fields["conn"])
            (count,) = struct.unpack("<I", fields["count"])
            (dsize,) = struct.unpack_from("<I", raw, at + 4 + hsize)
        except (KeyError, struct.error):
            raise GiveUp from None
        if op != bytes([_IDXDATA]) or ver != b"\x01\x00\x00\x00" or dsize != 12 * count:
            raise GiveUp
        start = at + 8 + hsize
        if start + dsize > min(len(raw), limit):
            raise GiveUp
        rows = np.frombuffer(raw, dtype="<u4", count=3 * count, offset=start).reshape(-1, 3)
        times = rows[:, 0].astype(np.int64) * 1_000_000_000 + rows[:, 1].astype(np.int64)
        prev = out.get(cid)
        offsets = rows[:, 2].astype(np.int64)
        if prev is not None:
            times, offsets = np.concatenate([prev[0], times]), np.concatenate([prev[1], offsets])
        out[cid] = (times, offsets)
        at = start + dsize
    return out


def _messages(
    buf: U8Array,
    times: IntArray,
    offsets: IntArray,
    bounds: IntArray,
    counts: list[int],
    cid: int,
    rank: int,
    template: dict[int, tuple[int, int, int, int]],
) -> TopicPart:
    """Locate the message data records at ``offsets``; check op, connection and time.

    ``bounds`` (C, 2): the start and end in ``buf`` of each chunk the entries come from,
    ``counts[c]`` entries each, in order.
    """
    n = len(offsets)
    hi = np.repeat(bounds[:, 1], counts)
    if np.any(offsets + 4 > hi):
        raise GiveUp
    hsize, op_at, conn_at, time_at = template.get(cid, (-1, 0, 0, 0))
    if hsize < 0:
        ok = np.zeros(n, dtype=bool)  # no usable template: walk every record
        start, length = np.zeros(n, np.int64), np.zeros(n, np.int64)
    else:
        # Records of the template's header size fit: read each one's header size and the fields
        # checked (op, conn, time, data length) in one span, then keep those of that size.
        ok = offsets + 8 + hsize <= hi
        if not ok.any():  # (also when the buffer is shorter than one record's header)
            length = np.zeros(n, np.int64)
        else:
            safe = np.where(ok, offsets, 0)
            head, op, conn, stamp, size = gather_fields(
                buf,
                safe,
                [
                    (0, "<u4", 1),
                    (op_at, "u1", 1),
                    (conn_at, "<u4", 1),
                    (time_at, "<u4", 2),
                    (4 + hsize, "<u4", 1),
                ],
            )
            ok &= head[:, 0] == hsize
            ok &= op[:, 0] == _MSGDATA
            ok &= conn[:, 0] == cid
            ok &= stamp[:, 0].astype(np.int64) * 1_000_000_000 + stamp[:, 1] == times
            length = size[:, 0].astype(np.int64)
        start = offsets + 8 + hsize
    if not ok.all():
        lo = np.repeat(bounds[:, 0], counts)
        for i in np.flatnonzero(~ok):
            a, b = int(lo[i]), int(hi[i])
            chunk = buf[a:b].data  # as rosbags reads it: the chunk alone
            at, size = _walk(chunk, int(offsets[i]) - a, cid, int(times[i]))
            start[i], length[i] = at + a, size
    if np.any(start + length > hi):
        raise GiveUp
    return TopicPart(times, start, length, np.full(n, rank, dtype=np.int64))


def _template(data: bytes | memoryview, at: int) -> tuple[int, int, int, int]:
    """Header size and the offsets of op, conn and time values (from the record start).

    Taken from the message record at (or, past connection records, after) ``at``.
    """
    while True:
        fields, where, hsize = parse_header(data, at)
        if fields.get("op") != bytes([_CONNECTION]):
            break
        try:
            (dsize,) = struct.unpack_from("<I", data, at + 4 + hsize)
        except struct.error:
            raise GiveUp from None
        at += 8 + hsize + dsize
    if set(fields) != {"op", "conn", "time"} or fields["op"] != bytes([_MSGDATA]):
        return (-1, 0, 0, 0)  # not a plain message record: every message is walked
    return hsize, where["op"], where["conn"], where["time"]


def _walk(data: bytes | memoryview, at: int, cid: int, t_ns: int) -> tuple[int, int]:
    """Find a message record as rosbags does: skip connection records, then expect data."""
    while True:
        fields, _, hsize = parse_header(data, at)
        op = fields.get("op", b"")
        if op != bytes([_CONNECTION]):
            break
        try:
            (dsize,) = struct.unpack_from("<I", data, at + 4 + hsize)
        except struct.error:
            raise GiveUp from None
        at += 8 + hsize + dsize
    try:
        (conn,) = struct.unpack("<I", fields["conn"])
        secs, nsecs = struct.unpack("<II", fields["time"])
        (dsize,) = struct.unpack_from("<I", data, at + 4 + hsize)
    except (KeyError, struct.error):
        raise GiveUp from None
    if op != bytes([_MSGDATA]) or conn != cid or secs * 1_000_000_000 + nsecs != t_ns:
        raise GiveUp
    return at + 8 + hsize, dsize


# -- opening without the per-message index ------------------------------------------------------


def lazy_index_reader_class() -> type[Any]:
    """A subclass of rosbags' ROS 1 ``Reader`` that reads the per-message index lazily.

    rosbags' ``Reader.open`` turns every index entry of the bag into a Python
    object (about 2 us and 100 bytes per message: 12 s and 1 GB for 5.76 M
    messages) although topics, counts and times need only the chunk infos and the
    index records' counts. This subclass reads those and builds the per-message
    index, exactly as rosbags does (entries per connection in chunk order, sorted
    by time), the first time ``messages()`` asks for it; the fast path never does.

    Use: ``AnyReader([path])``, then ``reader.readers = [cls(path)]`` before ``open()``.
    """
    from rosbags.interfaces import Connection
    from rosbags.rosbag1 import reader as r1

    class LazyIndexReader(r1.Reader):
        """rosbags' ROS 1 reader with a lazily built per-message index."""

        _pending: list[tuple[int, int, int, int]] | None = None
        _indexes: dict[int, list[Any]]

        @property
        def indexes(self) -> dict[int, list[Any]]:
            if self._pending is not None:
                closed = self.bio is None  # close() clears the index: nothing to build
                self._indexes = {} if closed else self._build_indexes(self._pending)
                self._pending = None
            return self._indexes

        @indexes.setter
        def indexes(self, value: dict[int, list[Any]]) -> None:
            self._indexes = value
            self._pending = None

        def open(self) -> None:
            """Open the bag as rosbags does, without reading the per-message index."""
            if self.bio is not None:
                raise r1.ReaderError("Reader is already open.")
            try:
                self.bio = self.path.open("rb")
            except PermissionError:
                raise
            except OSError as err:
                msg = f"Could not open file {str(self.path)!r}: {err.strerror}."
                raise r1.ReaderError(msg) from err
            try:
                self._open_index()
            except BaseException:
                with contextlib.suppress(Exception):
                    self.close()
                raise

        def _open_index(self) -> None:
            assert self.bio is not None
            magic = self.bio.readline().decode()
            if not magic:
                raise r1.ReaderError(f"File {str(self.path)!r} seems to be empty.")
            matches = re.match(r"#ROSBAG V(\d+).(\d+)\n", magic)
            if not matches:
                raise r1.ReaderError("File magic is invalid.")
            major, minor = matches.groups()
            version = int(major) * 100 + int(minor)
            if version != 200:
                raise r1.ReaderError(f"Bag version {version!r} is not supported.")
            header = r1.Header.read(self.bio, r1.RecordType.BAGHEADER)
            index_pos = header.get_uint64("index_pos")
            conn_count = header.get_uint32("conn_count")
            chunk_count = header.get_uint32("chunk_count")
            try:
                encryptor: str | None = header.get_string("encryptor")
            except r1.ReaderError:
                encryptor = None
            if encryptor:
                raise r1.ReaderError(f"Bag encryption {encryptor!r} is not supported.")
            if index_pos == 0:
                raise r1.ReaderError("Bag is not indexed, reindex before reading.")
            if chunk_count == 0:
                return
            self.bio.seek(index_pos)
            try:
                self.connections = [self.read_connection() for _ in range(conn_count)]
                self.chunk_infos = [self.read_chunk_info() for _ in range(chunk_count)]
            except r1.ReaderError as err:
                raise r1.ReaderError(f"Bag index looks damaged: {err.args}") from None
            self.chunks = {}
            pending: list[tuple[int, int, int, int]] = []
            counts: dict[int, int] = collections.defaultdict(int)
            for chunk_info in self.chunk_infos:
                self.bio.seek(chunk_info.pos)
                self.chunks[chunk_info.pos] = self.read_chunk()
                for _ in range(len(chunk_info.connection_counts)):
                    pending.append(self._skip_index_data(chunk_info.pos, counts))
            self._indexes = {}
            self._pending = pending
            self.connections = [Connection(*x[0:5], counts[x.id], *x[6:]) for x in self.connections]

        def _skip_index_data(self, pos: int, counts: dict[int, int]) -> tuple[int, int, int, int]:
            """Read an index data record's header (as rosbags does) and skip its entries."""
            assert self.bio is not None
            buf = self.bio.read(55)
            if len(buf) < 55:
                raise r1.ReaderError("Index data record is truncated.")
            fields, _, size = parse_header(buf, 0)
            if size != 47 or fields.get("ver") != b"\x01\x00\x00\x00":
                raise r1.ReaderError("IDXDATA version or header is not supported.")
            (conn,) = struct.unpack("<I", fields["conn"])
            (count,) = struct.unpack("<I", fields["count"])
            (dsize,) = struct.unpack_from("<I", buf, 51)
            if dsize != count * 12:
                raise r1.ReaderError("Index data size does not match its count.")
            start = self.bio.tell()
            self.bio.seek(dsize, os.SEEK_CUR)
            counts[conn] += count
            return pos, conn, start, count

        def _build_indexes(self, pending: list[tuple[int, int, int, int]]) -> dict[int, list[Any]]:
            assert self.bio is not None
            here = self.bio.tell()
            entries: dict[int, list[Any]] = collections.defaultdict(list)
            for pos, conn, start, count in pending:
                self.bio.seek(start)
                raw = self.bio.read(12 * count)
                rows = np.frombuffer(raw, dtype="<u4", count=3 * count).reshape(-1, 3)
                times = rows[:, 0].astype(np.int64) * 1_000_000_000 + rows[:, 1]
                entries[conn].extend(
                    map(r1.IndexData, times.tolist(), itertools.repeat(pos), rows[:, 2].tolist())
                )
            self.bio.seek(here)
            return {x.id: sorted(entries[x.id]) for x in self.connections}

    return LazyIndexReader
