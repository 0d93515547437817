"""Many MCAP messages of one fixed size written at once.

mcap's :class:`~mcap.writer.Writer` builds a Python object, a message-index tuple and a
few ``struct.pack`` calls per message: about 20 us, or half a minute for an hour of 400 Hz
gains. :class:`BulkWriter` is that writer with one more method, :meth:`BulkWriter.add_fixed`,
which lays out the message records of a whole chunk with numpy and hands them to the
writer's own chunk builder; chunks, compression, CRCs, message indexes, statistics and the
summary stay mcap's. The file holds the same records, in the same chunks, as one message
at a time would give (tested against :meth:`~mcap.writer.Writer.add_message`).

This reaches into the writer's chunk builder and statistics (private attributes of
``mcap.writer.Writer``, at the version the project's lock pins); the tests fail if they
move.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer
from numpy.typing import NDArray

_HEADER = 2 + 4 + 8 + 8
"""Bytes of a message record's fields before its data: channel, sequence, two times."""


class _ArrayIndex(MessageIndex):
    """A message index whose entries are numpy arrays, written in one piece."""

    def __init__(self, channel_id: int) -> None:
        super().__init__(channel_id=channel_id, records=[])
        self.parts: list[NDArray[np.uint64]] = []

    def write(self, stream: RecordBuilder) -> None:
        entries = np.concatenate(self.parts) if self.parts else np.empty(0, dtype="<u8")
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(entries.size * 8)
        stream.write(entries.astype("<u8", copy=False).tobytes())
        stream.finish_record()  # type: ignore[no-untyped-call]


class BulkWriter(Writer):
    """:class:`mcap.writer.Writer` with :meth:`add_fixed` for many messages at once."""

    def add_fixed(
        self, channel_id: int, log_time: NDArray[np.int64], data: NDArray[np.uint8]
    ) -> None:
        """Add ``len(log_time)`` messages on ``channel_id``: message ``i`` at log (and
        publish) time ``log_time[i]`` ns, with the bytes ``data[i]`` (an (N, size) array).

        A channel is written either with this method or with ``add_message``, not both.
        """
        log_time = np.ascontiguousarray(log_time, dtype=np.int64)
        data = np.ascontiguousarray(data, dtype=np.uint8)
        if data.ndim != 2 or len(data) != len(log_time):
            raise ValueError("data must be (N, size) with one row per log time")
        builder: Any = self._Writer__chunk_builder  # type: ignore[attr-defined]
        if builder is None:
            raise ValueError("add_fixed needs a chunked writer")
        record = np.dtype(
            [
                ("opcode", "u1"),
                ("length", "<u8"),
                ("channel", "<u2"),
                ("sequence", "<u4"),
                ("log_time", "<u8"),
                ("publish_time", "<u8"),
                ("data", "u1", (data.shape[1],)),
            ]
        )
        chunk_size = int(self._Writer__chunk_size)  # type: ignore[attr-defined]
        start = 0
        while start < len(log_time):
            # As add_message does: messages go into a chunk until it exceeds the chunk size.
            room = max(chunk_size - builder.count, 0)
            stop = min(start + room // record.itemsize + 1, len(log_time))
            self._add_to_chunk(builder, channel_id, record, log_time[start:stop], data[start:stop])
            self._Writer__maybe_finalize_chunk()  # type: ignore[attr-defined]
            start = stop

    def _add_to_chunk(
        self,
        builder: Any,
        channel_id: int,
        record: np.dtype[Any],
        times: NDArray[np.int64],
        data: NDArray[np.uint8],
    ) -> None:
        records = np.empty(len(times), dtype=record)
        records["opcode"] = int(Opcode.MESSAGE)
        records["length"] = _HEADER + data.shape[1]
        records["channel"] = channel_id
        records["sequence"] = 0
        records["log_time"] = times
        records["publish_time"] = times
        records["data"] = data
        offsets = builder.count + np.arange(len(times), dtype=np.uint64) * record.itemsize
        index = builder.message_indices.get(channel_id)
        if index is None:
            index = builder.message_indices[channel_id] = _ArrayIndex(channel_id)
        if not isinstance(index, _ArrayIndex):
            raise ValueError("a channel written with add_message cannot take add_fixed")
        entries = np.empty((len(times), 2), dtype="<u8")
        entries[:, 0] = times
        entries[:, 1] = offsets
        index.parts.append(entries.reshape(-1))
        builder.record_writer.write(records.tobytes())
        low, high = int(times.min()), int(times.max())
        if builder.num_messages == 0:
            builder.message_start_time = low
        else:
            builder.message_start_time = min(builder.message_start_time, low)
        builder.message_end_time = max(builder.message_end_time, high)
        builder.num_messages += len(times)
        stats: Any = self._Writer__statistics  # type: ignore[attr-defined]
        if stats.message_count == 0:
            stats.message_start_time = low
        else:
            stats.message_start_time = min(stats.message_start_time, low)
        stats.message_end_time = max(stats.message_end_time, high)
        stats.channel_message_counts[channel_id] += len(times)
        stats.message_count += len(times)
