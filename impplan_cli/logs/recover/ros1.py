"""ROS 1 bags without an index (never closed) or cut anywhere, read by scanning.

A bag's index section (connection and chunk info records) is written when the bag is
closed; a recorder that was killed leaves ``index_pos = 0`` in the bag header, and a file
cut short loses the index with its end. :func:`scanning_reader_class` gives a subclass of
rosbags' ROS 1 ``Reader`` that rebuilds what the index would say by reading the file's
records in order, as ``rosbag reindex`` does, but in memory and without writing anything:
every chunk whose record is whole is decompressed and its connection and message data
records located; a chunk that does not decompress or whose records do not parse is
skipped (a note gives the log time it held); the scan stops at the first record that is
cut short or malformed. The reader then serves messages, and the fast path, exactly as for
an indexed bag: the same connections, chunk infos and per-message index entries.

In a bag whose index is whole, a chunk can still be damaged (a bad copy, a bad disk):
:func:`tolerant_reader_class` gives the reader whose ``messages()`` skips such a chunk and
tells who opened it, as the scan does.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from impplan_cli.logs.recover import Recovery, count_text, seconds

ROS1_MAGIC = b"#ROSBAG V2.0\n"
_MSGDATA, _BAGHEADER, _CHUNK, _CONNECTION = 2, 3, 5, 7
_MAX_HEADER = 64 << 20
"""Bytes of a record header beyond which the record is taken for garbage."""


def needs_scan(path: Path) -> bool:
    """Whether the bag at ``path`` has no usable index: never closed (``index_pos = 0``) or
    cut before its index section. A bag header that cannot be read says False (rosbags then
    reports what is wrong)."""
    try:
        with path.open("rb") as bio:
            size = os.fstat(bio.fileno()).st_size
            if bio.read(len(ROS1_MAGIC)) != ROS1_MAGIC:
                return False
            fields, _, _ = _record(bio, len(ROS1_MAGIC), size)
    except (OSError, _Bad):
        return False
    if fields is None or "index_pos" not in fields:
        return False
    (index_pos,) = struct.unpack("<Q", fields["index_pos"].ljust(8, b"\0")[:8])
    return bool(index_pos == 0 or index_pos >= size)


class _Bad(Exception):
    """A record that does not parse."""


def _fields(raw: bytes) -> dict[str, bytes]:
    """The ``name=value`` fields of a record header."""
    out: dict[str, bytes] = {}
    at = 0
    while at < len(raw):
        if at + 4 > len(raw):
            raise _Bad
        (size,) = struct.unpack_from("<I", raw, at)
        item = raw[at + 4 : at + 4 + size]
        if at + 4 + size > len(raw):
            raise _Bad
        name, sep, value = item.partition(b"=")
        if not sep:
            raise _Bad
        try:
            out[name.decode()] = value
        except UnicodeDecodeError:
            raise _Bad from None
        at += 4 + size
    return out


def _record(bio: BinaryIO, at: int, size: int) -> tuple[dict[str, bytes] | None, int, int]:
    """The record at ``at``: its header fields, where its data starts and its length; fields
    None when the file ends before the record does.

    Raises:
        _Bad: The record header does not parse.
    """
    bio.seek(at)
    head = bio.read(4)
    if len(head) < 4:
        return None, 0, 0
    (hlen,) = struct.unpack("<I", head)
    if hlen > _MAX_HEADER:
        raise _Bad
    if at + 8 + hlen > size:
        return None, 0, 0
    fields = _fields(bio.read(hlen))
    (dlen,) = struct.unpack("<I", bio.read(4))
    data_at = at + 8 + hlen
    if data_at + dlen > size:
        return None, 0, 0
    return fields, data_at, dlen


def _op(fields: dict[str, bytes]) -> int:
    op = fields.get("op", b"")
    if len(op) != 1:
        raise _Bad
    return op[0]


def _u32(fields: dict[str, bytes], name: str) -> int:
    try:
        return int(struct.unpack("<I", fields[name])[0])
    except (KeyError, struct.error):
        raise _Bad from None


def _time(fields: dict[str, bytes]) -> int:
    try:
        secs, nsecs = struct.unpack("<II", fields["time"])
    except (KeyError, struct.error):
        raise _Bad from None
    return int(secs) * 1_000_000_000 + int(nsecs)


@dataclass
class _Scan:
    """What the scan found."""

    connections: dict[int, tuple[dict[str, bytes], dict[str, bytes]]] = field(default_factory=dict)
    chunks: list[tuple[int, int, int, str, list[tuple[int, int, int]]]] = field(
        default_factory=list
    )
    """Per whole chunk: record position, data position, data size, compression, and its
    messages as (connection, time ns, offset in the chunk's data)."""
    bad: list[tuple[int, int]] = field(default_factory=list)
    """Skipped chunks: (record position, index into ``chunks`` of the next whole chunk)."""
    stop: int | None = None
    """Where the scan stopped before the end of the file (a cut or malformed record)."""


def _chunk_records(raw: bytes, scan: _Scan) -> list[tuple[int, int, int]]:
    """The message data records of a chunk's decompressed data; its connection records go
    into ``scan``.

    Raises:
        _Bad: A record that does not parse or runs past the chunk's end.
    """
    out: list[tuple[int, int, int]] = []
    at = 0
    n = len(raw)
    while at < n:
        if at + 4 > n:
            raise _Bad
        (hlen,) = struct.unpack_from("<I", raw, at)
        if at + 8 + hlen > n:
            raise _Bad
        fields = _fields(raw[at + 4 : at + 4 + hlen])
        (dlen,) = struct.unpack_from("<I", raw, at + 4 + hlen)
        end = at + 8 + hlen + dlen
        if end > n:
            raise _Bad
        op = _op(fields)
        if op == _MSGDATA:
            out.append((_u32(fields, "conn"), _time(fields), at))
        elif op == _CONNECTION:
            scan.connections.setdefault(
                _u32(fields, "conn"), (fields, _fields(raw[at + 8 + hlen : end]))
            )
        at = end
    return out


def scan_bag(bio: BinaryIO, decompressors: dict[str, Any]) -> tuple[_Scan, int]:
    """Scan the bag open as ``bio`` record by record; also return the header's index_pos.

    Raises:
        ValueError: Not a ROS 1 bag 2.0, or its bag header record is cut or malformed.
    """
    size = os.fstat(bio.fileno()).st_size
    bio.seek(0)
    if bio.read(len(ROS1_MAGIC)) != ROS1_MAGIC:
        raise ValueError("File magic is invalid.")
    try:
        fields, data_at, dlen = _record(bio, len(ROS1_MAGIC), size)
        if fields is None or _op(fields) != _BAGHEADER:
            raise _Bad
        (index_pos,) = struct.unpack("<Q", fields["index_pos"])
    except (_Bad, KeyError, struct.error):
        raise ValueError("the bag header record is cut short or malformed") from None
    if fields.get("encryptor"):
        raise ValueError(f"Bag encryption {fields['encryptor'].decode(errors='replace')!r}")
    scan = _Scan()
    at = data_at + dlen
    while at < size:
        try:
            fields, data_at, dlen = _record(bio, at, size)
            if fields is None:
                scan.stop = at
                break
            op = _op(fields)
            if op == _CHUNK:
                _scan_chunk(bio, at, fields, data_at, dlen, decompressors, scan)
            elif op == _CONNECTION:
                bio.seek(data_at)
                scan.connections.setdefault(_u32(fields, "conn"), (fields, _fields(bio.read(dlen))))
        except _Bad:
            scan.stop = at
            break
        at = data_at + dlen
    return scan, index_pos


def _scan_chunk(
    bio: BinaryIO,
    at: int,
    fields: dict[str, bytes],
    data_at: int,
    dlen: int,
    decompressors: dict[str, Any],
    scan: _Scan,
) -> None:
    compression = fields.get("compression", b"").decode(errors="replace")
    if compression not in decompressors:
        raise ValueError(f"Compression {compression!r} is not supported.")
    bio.seek(data_at)
    data = bio.read(dlen)
    try:
        raw = decompressors[compression](data)
        if "size" in fields and len(raw) != _u32(fields, "size"):
            raise _Bad
        found = _chunk_records(raw, scan)
    except Exception:  # a chunk that does not decompress or parse: skipped, noted
        scan.bad.append((at, len(scan.chunks)))
        return
    scan.chunks.append((at, data_at, dlen, compression, found))


def scanning_reader_class() -> type[Any]:
    """A subclass of rosbags' ROS 1 ``Reader`` that builds its index by scanning the bag.

    After ``open()``, ``recovery`` holds the notes on what was read (:class:`Recovery`).
    Use: ``AnyReader([path])``, then ``reader.readers = [cls(path)]`` before ``open()``.
    """
    from rosbags.interfaces import (
        Connection,
        ConnectionExtRosbag1,
        MessageDefinition,
        MessageDefinitionFormat,
    )
    from rosbags.rosbag1 import reader as r1
    from rosbags.typesys.msg import normalize_msgtype

    class ScanningReader(r1.Reader):
        """rosbags' ROS 1 reader, its index rebuilt from the bag's records."""

        recovery: list[Recovery]

        def open(self) -> None:
            if self.bio is not None:
                raise r1.ReaderError("Reader is already open.")
            try:
                self.bio = self.path.open("rb")
            except OSError as err:
                raise r1.ReaderError(f"Could not open file {str(self.path)!r}: {err}") from err
            try:
                scan, index_pos = scan_bag(self.bio, r1.decompressors)
                self._build(scan, index_pos)
            except BaseException:
                bio, self.bio = self.bio, None
                bio.close()
                raise

        def _connection(self, cid: int, parts: tuple[dict[str, bytes], dict[str, bytes]]) -> Any:
            head, body = parts

            def text(name: str) -> str | None:
                value = body.get(name)
                return None if value is None else value.decode(errors="replace")

            latching = text("latching")
            return Connection(
                cid,
                r1.normalize((head.get("topic") or b"").decode(errors="replace")),
                normalize_msgtype(text("type") or "unknown/Unknown"),
                MessageDefinition(MessageDefinitionFormat.MSG, text("message_definition") or ""),
                text("md5sum") or "",
                0,
                ConnectionExtRosbag1(text("callerid"), int(latching) if latching else None),
                self,
            )

        def _build(self, scan: _Scan, index_pos: int) -> None:
            conns = {cid: self._connection(cid, p) for cid, p in sorted(scan.connections.items())}
            entries: dict[int, list[Any]] = {cid: [] for cid in conns}
            self.chunk_infos, self.chunks = [], {}
            orphans = 0
            for pos, data_at, dlen, compression, found in scan.chunks:
                counts: dict[int, int] = {}
                times = []
                for cid, t_ns, offset in found:
                    if cid not in conns:  # its connection record was in a lost chunk
                        orphans += 1
                        continue
                    counts[cid] = counts.get(cid, 0) + 1
                    times.append(t_ns)
                    entries[cid].append(r1.IndexData(t_ns, pos, offset))
                start, end = (min(times), max(times) + 1) if times else (2**63 - 1, 0)
                self.chunk_infos.append(r1.ChunkInfo(pos, start, end, counts))
                self.chunks[pos] = r1.Chunk(dlen, data_at, r1.decompressors[compression])
            self.indexes = {cid: sorted(e) for cid, e in entries.items()}
            self.connections = [
                c._replace(msgcount=len(self.indexes[c.id])) for c in conns.values()
            ]
            self.recovery = _notes(self, scan, index_pos, orphans)

    return ScanningReader


def _notes(reader: Any, scan: _Scan, index_pos: int, orphans: int) -> list[Recovery]:
    """What the scan recovered, as notes."""
    total = sum(c.msgcount for c in reader.connections)
    infos = [i for i in reader.chunk_infos if i.connection_counts]
    t0 = min((i.start_time for i in infos), default=0)
    t1 = max((i.end_time - 1 for i in infos), default=0)
    read = f"read {count_text(total)} messages by scanning"
    if infos:
        read += f", up to t = {seconds(t1, t0)}"
    if scan.stop is not None:
        cut = f"cut short at byte {count_text(scan.stop)}"
        if index_pos == 0:
            kind, note = "not-indexed", f"not indexed and {cut}: {read}"
        else:
            kind, note = "truncated", f"truncated ({cut}, the index is lost): {read}"
    else:
        kind, note = "not-indexed", f"not indexed: {read}"
    if orphans:
        note += f" ({count_text(orphans)} more whose connection record was lost are left out)"
    notes = [Recovery(kind, note, messages=total)]
    for pos, following in scan.bad:
        before = [i for i in reader.chunk_infos[:following] if i.connection_counts]
        after = [i for i in reader.chunk_infos[following:] if i.connection_counts]
        lo = before[-1].end_time - 1 if before else t0
        hi = after[0].start_time if after else t1
        span = (round((lo - t0) / 1e9, 6), round((hi - t0) / 1e9, 6))
        notes.append(
            Recovery(
                "corrupt-chunk",
                f"corrupt chunk at byte {count_text(pos)} skipped: the messages between "
                f"t = {seconds(lo, t0)} and {seconds(hi, t0)} in it are lost",
                lost_s=span,
            )
        )
    return notes


def bad_records_note(chunk_at: int, count: int, lo_ns: int, hi_ns: int, t0_ns: int) -> Recovery:
    """The note on ``count`` messages of one chunk (log time ``lo_ns`` to ``hi_ns``) that
    cannot be read, skipped: their record or its index entry is damaged (which of the two,
    and so the messages' own times, cannot be told); the chunk's other messages are read."""
    what = "1 message" if count == 1 else f"{count_text(count)} messages"
    return Recovery(
        "corrupt-record",
        f"{what} of the chunk at byte {count_text(chunk_at)} (t = {seconds(lo_ns, t0_ns)} to "
        f"{seconds(hi_ns, t0_ns)}) cannot be read (a record or its index entry is damaged): "
        "skipped; the chunk's other messages are read",
    )


def tolerant_reader_class(base: type[Any]) -> type[Any]:
    """``base`` (rosbags' ROS 1 ``Reader`` or a subclass) whose ``messages()`` skips what it
    cannot read: a chunk that does not decompress (``on_bad_chunk`` is told the chunk's info
    and the error), or one message record that does not parse or whose time is not its index
    entry's (``on_bad_record``: the chunk's info, the entry and the error; the chunk's other
    records are found by their own index entries and read). Either may raise to stop; without
    them the error is raised, as rosbags' own reader does. The messages read are those
    rosbags reads, in its order: its loop, with the errors caught.
    """
    import heapq
    from io import BytesIO

    from rosbags.rosbag1 import reader as r1

    class TolerantReader(base):  # type: ignore[misc]
        """rosbags' ROS 1 reader that skips the chunks and records it cannot read."""

        on_bad_chunk: Callable[[Any, Exception], None] | None = None
        on_bad_record: Callable[[Any, Any, Exception], None] | None = None
        current_chunk: tuple[int, BytesIO]  # rosbags': the chunk read last, decompressed

        def messages(
            self,
            connections: Collection[Any] = (),
            start: int | None = None,
            stop: int | None = None,
        ) -> Iterator[tuple[Any, int, bytes]]:
            self._check_open()
            if not connections:
                connections = self.connections
            connmap = {x.id: x for x in self.connections}
            infos = {info.pos: info for info in self.chunk_infos}
            bad: set[int] = set()
            indexes = [self.indexes[x.id] for x in connections]
            record = self._record
            for entry in heapq.merge(*indexes):
                if start is not None and entry.time < start:
                    continue
                if stop is not None and entry.time >= stop:
                    return
                pos = entry.chunk_pos
                if self.current_chunk[0] == pos:  # most messages: the chunk read last
                    buf = self.current_chunk[1]
                elif pos in bad:
                    continue
                else:
                    try:
                        buf = self._chunk(pos)
                    except Exception as err:
                        if self.on_bad_chunk is None:
                            raise
                        bad.add(pos)
                        self.current_chunk = (-1, BytesIO())
                        self.on_bad_chunk(infos[pos], err)
                        continue
                try:
                    conn, data = record(buf, entry, connmap)
                except Exception as err:
                    if self.on_bad_record is None:
                        raise
                    self.on_bad_record(infos[entry.chunk_pos], entry, err)
                    continue
                yield conn, entry.time, data

        def _chunk(self, pos: int) -> BytesIO:
            """The decompressed chunk at ``pos``, kept as the current one."""
            assert self.bio is not None
            self.current_chunk[1].close()
            chunk = self.chunks[pos]
            self.bio.seek(chunk.datapos)
            raw = chunk.decompressor(r1.read_bytes(self.bio, chunk.datasize))
            buf = BytesIO(raw)
            self.current_chunk = (pos, buf)
            return buf

        @staticmethod
        def _record(buf: BytesIO, entry: Any, connmap: dict[int, Any]) -> tuple[Any, bytes]:
            """The connection and data of the message record ``entry`` points at in ``buf``."""
            buf.seek(entry.offset)
            while True:
                header = r1.Header.read(buf)
                have = header.get_uint8("op")
                if have != r1.RecordType.CONNECTION:
                    break
                buf.seek(r1.read_uint32(buf), os.SEEK_CUR)
            if have != r1.RecordType.MSGDATA:
                raise r1.ReaderError("Expected to find message data.")
            data = r1.read_bytes(buf, r1.read_uint32(buf))
            if header.get_time("time") != entry.time:
                raise r1.ReaderError("a message record's time is not its index entry's")
            return connmap[header.get_uint32("conn")], data

    return TolerantReader
