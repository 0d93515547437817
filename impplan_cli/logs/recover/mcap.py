"""MCAP files without a summary or footer, cut mid-record, or with chunks whose CRC fails.

:func:`scan_mcap` reads the data section record by record, as ``mcap recover`` does, but
in memory and writing nothing: every chunk whose record is whole and whose CRC holds is
kept, with its schemas, channels and messages counted; the message index records that
follow a chunk are kept where they cover all its channels. From these it builds the
summary (chunk indexes, statistics) the file would have had, so that the library reader
and the fast path read the recovered file as they read a whole one.

:class:`TolerantReader` is mcap's seeking reader whose message iteration skips a chunk
that does not decompress or whose CRC fails (told to a callback, which may raise instead),
where mcap's would stop the whole read.
"""

from __future__ import annotations

import io
import os
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import IO, Any

from mcap.data_stream import ReadDataStream
from mcap.reader import SeekingReader
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    Message,
    MessageIndex,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import breakup_chunk
from mcap.summary import Summary

from impplan_cli.logs.recover import Recovery, count_text, seconds

_MAGIC = b"\x89MCAP0\r\n"
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _MESSAGE_INDEX = 1, 2, 3, 4, 5, 6, 7
_METADATA, _DATA_END = 0x0C, 0x0F
_MAX_RECORD = 4 << 30
"""Bytes of one record beyond which it is taken for garbage (mcap's own limit)."""


@dataclass
class Scan:
    """What a scan of an MCAP file found.

    Attributes:
        summary: The summary rebuilt from the records read.
        loose: Messages outside chunks: (record offset, message).
        metadata: The metadata records.
        bad: Chunks skipped: (record offset, message start time, end time), ns.
        stop: Where the scan stopped on a record cut short or malformed, else None.
        end: Where the last whole record of the data section ends.
        closed: Whether the file ends with a footer.
        chunk_counts: Per chunk kept (by record offset), its messages per channel.
    """

    summary: Summary = field(default_factory=Summary)
    loose: list[tuple[int, Message]] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    bad: list[tuple[int, int, int]] = field(default_factory=list)
    stop: int | None = None
    end: int = 0
    closed: bool = False
    chunk_counts: dict[int, dict[int, int]] = field(default_factory=dict)


def scan_mcap(stream: IO[bytes]) -> Scan:
    """Scan the MCAP file open as ``stream`` from its start (see the module's docstring).

    Raises:
        ValueError: Not an MCAP file.
    """
    size = os.fstat(stream.fileno()).st_size
    stream.seek(0)
    if stream.read(len(_MAGIC)) != _MAGIC:
        raise ValueError("not an MCAP file (no magic)")
    scan = Scan()
    counts: dict[int, int] = {}
    times: list[int] = []
    at = len(_MAGIC)
    last_chunk: ChunkIndex | None = None
    channels_of: dict[int, set[int]] = {}
    while at < size:
        stream.seek(at)
        head = stream.read(9)
        if len(head) < 9:
            scan.stop = at
            break
        op, length = struct.unpack("<BQ", head)
        if length > _MAX_RECORD or at + 9 + length > size:
            scan.stop = at
            break
        body = ReadDataStream(io.BytesIO(stream.read(length)))
        try:
            if op == _CHUNK:
                last_chunk = _chunk(at, length, Chunk.read(body), scan, counts, times, channels_of)
            elif op == _MESSAGE_INDEX and last_chunk is not None:
                _message_index(at, length, MessageIndex.read(body), last_chunk)
            else:
                last_chunk = None
                if op == _SCHEMA:
                    schema = Schema.read(body)
                    scan.summary.schemas.setdefault(schema.id, schema)
                elif op == _CHANNEL:
                    channel = Channel.read(body)
                    scan.summary.channels.setdefault(channel.id, channel)
                elif op == _MESSAGE:
                    message = Message.read(body, length)
                    scan.loose.append((at, message))
                    counts[message.channel_id] = counts.get(message.channel_id, 0) + 1
                    times.append(message.log_time)
                elif op == _METADATA:
                    scan.metadata.append(Metadata.read(body))
                elif op in (_DATA_END, _FOOTER):
                    scan.closed = op == _FOOTER or _has_footer(stream, size)
                    break
        except Exception:  # a record whose fields do not parse: the data stops here
            scan.stop = at
            break
        at += 9 + length
    scan.end = at
    _finish(scan, counts, times, channels_of)
    return scan


def _has_footer(stream: IO[bytes], size: int) -> bool:
    stream.seek(max(size - 8, 0))
    return stream.read(8) == _MAGIC


def _chunk(
    at: int,
    length: int,
    chunk: Chunk,
    scan: Scan,
    counts: dict[int, int],
    times: list[int],
    channels_of: dict[int, set[int]],
) -> ChunkIndex | None:
    """Keep a whole chunk whose CRC holds; note one that is not."""
    try:
        records = breakup_chunk(chunk, validate_crc=True)
    except Exception:  # corrupt: decompression, CRC, or its records
        scan.bad.append((at, chunk.message_start_time, chunk.message_end_time))
        return None
    channels: set[int] = set()
    stamps = []
    per_channel = scan.chunk_counts.setdefault(at, {})
    for record in records:
        if isinstance(record, Message):
            channels.add(record.channel_id)
            per_channel[record.channel_id] = per_channel.get(record.channel_id, 0) + 1
            stamps.append(record.log_time)
            counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
        elif isinstance(record, Schema):
            scan.summary.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            scan.summary.channels.setdefault(record.id, record)
    times.extend(stamps)
    index = ChunkIndex(
        message_start_time=min(stamps) if stamps else chunk.message_start_time,
        message_end_time=max(stamps) if stamps else chunk.message_end_time,
        chunk_start_offset=at,
        chunk_length=9 + length,
        message_index_offsets={},
        message_index_length=0,
        compression=chunk.compression,
        compressed_size=len(chunk.data),
        uncompressed_size=chunk.uncompressed_size,
    )
    scan.summary.chunk_indexes.append(index)
    channels_of[at] = channels
    return index


def _message_index(at: int, length: int, record: MessageIndex, index: ChunkIndex) -> None:
    """A message index record right after its chunk (or after the chunk's other ones)."""
    end = index.chunk_start_offset + index.chunk_length + index.message_index_length
    if at == end:
        index.message_index_offsets[record.channel_id] = at
        index.message_index_length += 9 + length


def _finish(
    scan: Scan, counts: dict[int, int], times: list[int], channels_of: dict[int, set[int]]
) -> None:
    """Statistics; a chunk's message indexes kept only where they cover all its channels."""
    summary = scan.summary
    for index in summary.chunk_indexes:
        if not channels_of.get(index.chunk_start_offset, set()) <= set(index.message_index_offsets):
            index.message_index_offsets, index.message_index_length = {}, 0
    summary.statistics = Statistics(
        message_count=sum(counts.values()),
        schema_count=len(summary.schemas),
        channel_count=len(summary.channels),
        attachment_count=0,
        metadata_count=len(scan.metadata),
        chunk_count=len(summary.chunk_indexes),
        message_start_time=min(times) if times else 0,
        message_end_time=max(times) if times else 0,
        channel_message_counts={cid: n for cid, n in counts.items() if cid in summary.channels},
    )


def notes(scan: Scan) -> list[Recovery]:
    """What the scan recovered, as notes."""
    stats = scan.summary.statistics
    assert stats is not None
    t0, t1 = stats.message_start_time, stats.message_end_time
    total = stats.message_count
    read = f"read {count_text(total)} messages by scanning"
    if total:
        read += f", up to t = {seconds(t1, t0)}"
    if scan.stop is not None:
        kind, note = "truncated", f"truncated (cut short at byte {count_text(scan.stop)}): {read}"
    elif scan.closed:
        kind, note = "no-summary", f"no summary section: {read}"
    else:
        kind, note = "no-summary", f"not closed (no summary or footer): {read}"
    out = [Recovery(kind, note, messages=total)]
    out += [bad_chunk_note(at, lo, hi, t0) for at, lo, hi in scan.bad]
    return out


def bad_chunk_note(
    at: int, lo_ns: int, hi_ns: int, t0_ns: int, why: str = "its CRC or compression fails"
) -> Recovery:
    """The note on a chunk skipped, with the span of log time it held."""
    span = (round((lo_ns - t0_ns) / 1e9, 6), round((hi_ns - t0_ns) / 1e9, 6))
    return Recovery(
        "corrupt-chunk",
        f"corrupt chunk at byte {count_text(at)} skipped ({why}): the "
        f"messages between t = {seconds(lo_ns, t0_ns)} and {seconds(hi_ns, t0_ns)} in it are lost",
        lost_s=span,
    )


class TolerantReader(SeekingReader):
    """mcap's seeking reader, given a summary or reading the file's own, whose message
    iteration skips chunks that cannot be read and tells ``on_bad_chunk``.

    Args:
        stream: The MCAP file.
        on_bad_chunk: Called with the chunk's index and the error; may raise to stop.
        scan: A scan of the file (:func:`scan_mcap`) to read instead of its summary.
    """

    def __init__(
        self,
        stream: IO[bytes],
        *,
        on_bad_chunk: Callable[[ChunkIndex, Exception], None],
        scan: Scan | None = None,
    ) -> None:
        stream.seek(0)
        super().__init__(stream, validate_crcs=True)
        self._on_bad_chunk = on_bad_chunk
        self._scan = scan
        if scan is not None:
            self._summary = scan.summary

    def iter_metadata(self) -> Iterator[Metadata]:
        if self._scan is not None:
            return iter(self._scan.metadata)
        return super().iter_metadata()

    def iter_messages(  # type: ignore[override]
        self,
        topics: Iterable[str] | None = None,
        *,
        starting_at: int | None = None,
        ending_before: int | None = None,
    ) -> Iterator[tuple[Schema | None, Channel, Message]]:
        from mcap._message_queue import make_message_queue
        from mcap.reader import _chunks_matching_topics

        summary = self.get_summary()
        loose = self._scan.loose if self._scan is not None else []
        if summary is None or (not summary.chunk_indexes and self._scan is None):
            yield from super().iter_messages(
                topics, starting_at=starting_at, ending_before=ending_before
            )
            return
        wanted = None if topics is None else set(topics)

        def keep(message: Message) -> tuple[Schema | None, Channel] | None:
            channel = summary.channels.get(message.channel_id)
            if channel is None or (wanted is not None and channel.topic not in wanted):
                return None
            if starting_at is not None and message.log_time < starting_at:
                return None
            if ending_before is not None and message.log_time >= ending_before:
                return None
            return summary.schemas.get(channel.schema_id), channel

        queue = make_message_queue(log_time_order=True, reverse=False)
        for index in _chunks_matching_topics(summary, wanted, starting_at, ending_before):
            queue.push(index)
        for at, message in loose:
            if (found := keep(message)) is not None:
                queue.push(((found[0], found[1], message), at, 0))
        while queue:
            item = queue.pop()
            if not isinstance(item, ChunkIndex):
                yield item[0]
                continue
            try:
                self._stream.seek(item.chunk_start_offset + 9)
                records = breakup_chunk(Chunk.read(ReadDataStream(self._stream)), validate_crc=True)
            except Exception as err:  # a chunk that cannot be read: skipped, told
                self._on_bad_chunk(item, err)
                continue
            for position, record in enumerate(records):
                if isinstance(record, Message) and (found := keep(record)) is not None:
                    queue.push(((found[0], found[1], record), item.chunk_start_offset, position))


def summary_or_none(reader: Any) -> Summary | None:
    """The file's own summary, or None where it has none usable (no footer, no statistics)."""
    try:
        summary = reader.get_summary()
    except Exception:  # no footer, a footer pointing nowhere: cut short or never closed
        return None
    if summary is None or summary.statistics is None:
        return None
    return summary  # type: ignore[no-any-return]
