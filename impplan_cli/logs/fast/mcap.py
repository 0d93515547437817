"""MCAP chunks in bulk: bare MCAP files and the storage files of ROS 2 mcap bags.

The summary's chunk indexes say where each chunk and its message indexes are;
a chunk is read with its message indexes in one go, decompressed (zstd, lz4 or
none), and the message records of the wanted channels are located through the
message indexes and checked (opcode, channel) with numpy. Log times come from
the records themselves, as the libraries read them.

Order: mcap's reader and rosbags' mcap storage both yield messages by log time,
ties by chunk offset and then by position in the chunk; messages are collected
in file order, so a stable sort by log time at the end reproduces that order.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator, Mapping
from typing import Any, BinaryIO

import numpy as np

from impplan_cli.logs.fast.batch import (
    BATCH_BYTES,
    Batch,
    GiveUp,
    IntArray,
    TopicPart,
    U8Array,
    gather_fields,
    prefetch,
)

try:  # the same CRC-32 as zlib's, about three times as fast
    from isal.isal_zlib import crc32
except ImportError:  # pragma: no cover - isal is a dependency; zlib gives the same numbers
    from zlib import crc32

_CHUNK = 0x06
_MESSAGE = 0x05
_MESSAGE_INDEX = 0x07
_READ_BYTES = 16 << 20
_MAX_GAP = 1 << 20


def summary_of(stream: BinaryIO) -> Any:
    """The summary of the MCAP file open as ``stream``, or None."""
    from mcap.reader import make_reader

    return make_reader(stream).get_summary()


def mcap_batches(
    stream: BinaryIO,
    summary: Any,
    channels: Mapping[int, str],
    *,
    check_crc: bool,
    major: int = 0,
) -> Iterator[Batch]:
    """Batches of the messages of ``channels`` (channel id -> topic) in file order.

    Args:
        stream: The MCAP file.
        summary: Its summary (mcap's ``Summary``).
        channels: The wanted channels and their topics.
        check_crc: Verify the chunks' CRCs (rosbags does; mcap's reader does not by default).
        major: Order key of the file in a split bag.

    Raises:
        GiveUp: No chunk indexes, chunks without message indexes, an unknown
            compression, a record that is not where the index says, or message
            counts that differ from the summary's statistics.
    """
    stats = summary.statistics
    if stats is None or not summary.chunk_indexes:
        raise GiveUp
    wanted = set(channels)
    chunks = []
    for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if not ci.message_index_offsets:
            raise GiveUp  # which channels it holds is unknown without scanning it
        if wanted & set(ci.message_index_offsets):
            if ci.compression not in ("", "zstd", "lz4"):
                raise GiveUp
            chunks.append(ci)
    found = dict.fromkeys(channels, 0)

    def load(group: list[Any]) -> tuple[bytes, U8Array, list[tuple[Any, int, U8Array]]]:
        base = group[0].chunk_start_offset
        last = group[-1]
        size = last.chunk_start_offset + last.chunk_length + last.message_index_length - base
        stream.seek(base)
        raw = stream.read(size)
        if len(raw) != size:
            raise GiveUp
        block = np.frombuffer(raw, dtype=np.uint8)
        out = []
        for ci in group:
            at = ci.chunk_start_offset - base
            out.append((ci, at, _records(raw, block, ci, at, check_crc)))
        return raw, block, out

    pending = _Pending(major)
    for raw, block, loaded in prefetch(_groups(chunks), load):
        in_place = all(np.may_share_memory(records, block) for _, _, records in loaded)
        if in_place and pending.size:
            yield pending.take()
        for ci, at, records in loaded:
            positions, counts = _chunk_messages(raw, ci, at, channels)
            for cid, n in counts.items():
                found[cid] += n
            if in_place:  # uncompressed: the records are where they were read, use them there
                start = (
                    records.__array_interface__["data"][0] - block.__array_interface__["data"][0]
                )
                pending.add(records, positions, within=(block, start))
            else:
                pending.add(records, positions)
                if pending.size >= BATCH_BYTES:
                    yield pending.take()
        if in_place and pending.size:
            yield pending.take()
    if pending.size:
        yield pending.take()
    counts = stats.channel_message_counts
    if any(found[cid] != int(counts.get(cid, 0)) for cid in channels):
        raise GiveUp


def _groups(chunks: list[Any]) -> Iterator[list[Any]]:
    """Runs of chunks close together in the file, read with one call each."""
    group: list[Any] = []
    for ci in chunks:
        if group:
            first, prev = group[0], group[-1]
            prev_end = prev.chunk_start_offset + prev.chunk_length + prev.message_index_length
            if (
                ci.chunk_start_offset - prev_end > _MAX_GAP
                or ci.chunk_start_offset - first.chunk_start_offset > _READ_BYTES
            ):
                yield group
                group = []
        group.append(ci)
    if group:
        yield group


def _records(raw: bytes, block: U8Array, ci: Any, at: int, check_crc: bool) -> U8Array:
    """The decompressed records of the chunk record at ``at`` in ``raw``."""
    try:
        op, _, _, _, usize, crc, clen = struct.unpack_from("<BQQQQII", raw, at)
        comp = raw[at + 41 : at + 41 + clen].decode()
        (rlen,) = struct.unpack_from("<Q", raw, at + 41 + clen)
    except (struct.error, UnicodeDecodeError):
        raise GiveUp from None
    data_at = at + 49 + clen
    if op != _CHUNK or comp != ci.compression or data_at + rlen > len(raw):
        raise GiveUp
    records = _decompress(raw, block, data_at, rlen, comp, usize)
    if check_crc and crc and crc32(records.data) != crc:
        raise GiveUp  # the library reports the checksum mismatch
    return records


def _chunk_messages(
    raw: bytes, ci: Any, at: int, channels: Mapping[int, str]
) -> tuple[dict[str, tuple[IntArray, IntArray]], dict[int, int]]:
    """Per topic, the record offsets of the chunk's messages in file order and their
    channels; and the count per channel."""
    by_topic: dict[str, list[tuple[IntArray, int]]] = {}
    counts: dict[int, int] = {}
    for cid, offset in ci.message_index_offsets.items():
        topic = channels.get(cid)
        if topic is None:
            continue
        pos = _message_index(raw, offset - ci.chunk_start_offset + at, cid)
        counts[cid] = len(pos)
        by_topic.setdefault(topic, []).append((pos, cid))
    out = {}
    for topic, entries in by_topic.items():
        pos = np.concatenate([p for p, _ in entries])
        cids = np.concatenate([np.full(len(p), cid, dtype=np.int64) for p, cid in entries])
        if len(entries) > 1 or (len(pos) > 1 and np.any(pos[1:] <= pos[:-1])):
            order = np.argsort(pos, kind="stable")
            pos, cids = pos[order], cids[order]
            if len(pos) > 1 and np.any(pos[1:] == pos[:-1]):
                raise GiveUp
        out[topic] = (pos, cids)
    return out, counts


class _Pending:
    """Chunks' records and their messages' offsets, gathered into one batch at a time.

    Locating and checking the message records once per batch (not per chunk)
    keeps the number of numpy calls low; each message keeps its own chunk's end
    as the bound its record must stay within.
    """

    def __init__(self, major: int) -> None:
        self.major = major
        self.pieces: list[U8Array] = []
        self.parts: dict[str, list[tuple[IntArray, IntArray, IntArray]]] = {}
        self.size = 0

    def add(
        self,
        records: U8Array,
        positions: Mapping[str, tuple[IntArray, IntArray]],
        *,
        within: tuple[U8Array, int] | None = None,
    ) -> None:
        """Add a chunk's records; ``within``: they lie at an offset in a block used whole."""
        if within is not None:
            block, offset = within
            if self.pieces and self.pieces[0] is not block:
                raise ValueError("chunks from another block")
            self.pieces = [block]
            self.size = len(block)
        else:
            offset = self.size
        end = offset + len(records)
        for topic, (pos, cids) in positions.items():
            if len(pos) and (pos.min() < 0 or pos.max() + 31 > len(records)):
                raise GiveUp
            limit = np.full(len(pos), end, dtype=np.int64)
            self.parts.setdefault(topic, []).append((pos + offset, cids, limit))
        if within is None:
            self.pieces.append(records)
            self.size = end

    def take(self) -> Batch:
        buf = self.pieces[0] if len(self.pieces) == 1 else np.concatenate(self.pieces)
        topics = {}
        for topic, parts in self.parts.items():
            pos, cids, limit = (np.concatenate(p) for p in zip(*parts, strict=True))
            topics[topic] = _messages(buf, pos, cids, limit)
        self.pieces, self.parts, self.size = [], {}, 0
        return Batch(buf, topics, self.major)


def _decompress(raw: bytes, block: U8Array, at: int, size: int, comp: str, usize: int) -> U8Array:
    if comp == "":
        if size != usize:
            raise GiveUp
        return block[at : at + size]
    data = memoryview(raw)[at : at + size]
    try:
        if comp == "zstd":
            import zstandard

            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        else:
            import lz4.frame  # type: ignore[import-untyped]

            out = lz4.frame.decompress(data)
    except Exception:  # a corrupt chunk: the library says so
        raise GiveUp from None
    if len(out) != usize:
        raise GiveUp
    return np.frombuffer(out, dtype=np.uint8)


def _message_index(raw: bytes, at: int, cid: int) -> IntArray:
    """Record offsets (in the chunk's records) from one message index record."""
    try:
        op, _, channel, size = struct.unpack_from("<BQHI", raw, at)
    except struct.error:
        raise GiveUp from None
    if op != _MESSAGE_INDEX or channel != cid or size % 16 or at + 15 + size > len(raw):
        raise GiveUp
    pairs = np.frombuffer(raw, dtype="<u8", count=size // 8, offset=at + 15).reshape(-1, 2)
    return pairs[:, 1].astype(np.int64)


def _messages(buf: U8Array, pos: IntArray, cids: IntArray, limit: IntArray) -> TopicPart:
    """Check the message records at ``pos`` (opcode, channel, length within ``limit``) and
    locate their payloads and log times."""
    opcode, rec_len, channel, log_ns = (
        column[:, 0]
        for column in gather_fields(
            buf, pos, [(0, "u1", 1), (1, "<u8", 1), (9, "<u2", 1), (15, "<i8", 1)]
        )
    )  # opcode, record length, channel, (sequence), log time
    if (
        np.any(opcode != _MESSAGE)
        or np.any(channel != cids)
        or np.any(rec_len < 22)
        or np.any(rec_len > len(buf))
    ):
        raise GiveUp
    length = rec_len.astype(np.int64) - 22
    start = pos + 31
    if np.any(start + length > limit):
        raise GiveUp
    return TopicPart(log_ns, start, length)
