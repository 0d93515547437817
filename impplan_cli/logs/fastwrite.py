"""Serialise many fixed-layout messages at once, byte for byte as rosbags does.

Messages such as ``nav_msgs/Odometry`` with fixed frame names, ``PoseStamped``,
``TwistStamped`` and ``Float64MultiArray`` of a fixed length have a layout that does not
depend on their values: the same bytes everywhere except the time stamp and the float64
fields. :class:`FixedLayout` learns that layout from one message serialised by rosbags
(through :class:`~impplan_cli.logs.writers.LogWriter`), whose fields hold sentinel values, and
then fills the fields of thousands of messages with numpy. Each layout checks itself
against rosbags on random values when it is built; where that fails (or a sentinel cannot
be located), :func:`probe` returns None and the caller serialises message by message.

Also here: :class:`CompressingLogWriter`, a :class:`LogWriter` that can compress ROS 2
bags with zstd (sqlite3: the whole file; mcap storage: each chunk).

CDR (ROS 2) and ROS 1 serialisation are both little endian, so one code path serves both.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.writers import Compression, LogWriter, McapProfile

Builder = Callable[[int, Sequence[float]], bytes]
"""``build(t_ns, values) -> bytes``: one message serialised by rosbags."""

_SENTINEL_SEC = 0x5A3C1E2F
_SENTINEL_NSEC = 0x2B1D3C4E  # < 1e9


@dataclass(frozen=True)
class FixedLayout:
    """Where the time stamp and the float64 fields sit in a message of fixed layout.

    Attributes:
        template: The bytes of one message.
        float_offsets: Byte offset of each float64 field, in the builder's value order.
        stamp_offset: Byte offset of the ``(sec, nanosec)`` pair, or None without a stamp.
    """

    template: bytes
    float_offsets: tuple[int, ...]
    stamp_offset: int | None

    @property
    def size(self) -> int:
        """Bytes per message."""
        return len(self.template)

    def _runs(self) -> list[tuple[int, int, int]]:
        """``(first field, count, byte offset)`` of each run of adjacent fields."""
        runs: list[tuple[int, int, int]] = []
        for j, off in enumerate(self.float_offsets):
            if runs and runs[-1][2] + 8 * runs[-1][1] == off:
                first, count, start = runs[-1]
                runs[-1] = (first, count + 1, start)
            else:
                runs.append((j, 1, off))
        return runs

    def pack(self, t_ns: NDArray[np.int64] | None, values: NDArray[np.float64]) -> bytes:
        """The messages for ``n`` stamps (ns) and value rows (n, fields), back to back."""
        values = np.asarray(values, dtype=np.float64)
        n = values.shape[0]
        if values.shape[1:] != (len(self.float_offsets),):
            raise ValueError(f"need {len(self.float_offsets)} values per message")
        buf = np.empty((n, self.size), dtype=np.uint8)
        buf[:] = np.frombuffer(self.template, dtype=np.uint8)
        fields = np.ascontiguousarray(values, dtype="<f8").view(np.uint8).reshape(n, -1)
        for first, count, off in self._runs():
            buf[:, off : off + 8 * count] = fields[:, 8 * first : 8 * (first + count)]
        if self.stamp_offset is not None:
            if t_ns is None:
                raise ValueError("this message type needs time stamps")
            sec, nsec = np.divmod(np.asarray(t_ns, dtype=np.int64), 1_000_000_000)
            stamp = np.empty((n, 2), dtype="<u4")
            stamp[:, 0] = sec.astype(np.uint32)
            stamp[:, 1] = nsec.astype(np.uint32)
            buf[:, self.stamp_offset : self.stamp_offset + 8] = stamp.view(np.uint8)
        return buf.tobytes()


def _find_once(haystack: bytes, needle: bytes) -> int | None:
    first = haystack.find(needle)
    if first < 0 or haystack.find(needle, first + 1) >= 0:
        return None
    return first


def probe(
    build: Builder, fields: int, *, stamped: bool = True, checks: int = 3
) -> FixedLayout | None:
    """Learn the layout of the messages ``build`` makes, or None if it is not fixed.

    Args:
        build: Serialises one message from a time stamp (ns) and ``fields`` float values.
        fields: Number of float64 values per message.
        stamped: Whether the message carries a header stamp.
        checks: Random messages compared byte for byte with ``build``.
    """
    rng = np.random.default_rng(20190404)
    sentinels = rng.uniform(1.0, 2.0, size=fields) * 10.0 ** rng.integers(-200, 200, size=fields)
    t_probe = _SENTINEL_SEC * 1_000_000_000 + _SENTINEL_NSEC
    template = build(t_probe, sentinels.tolist())
    offsets = []
    for value in sentinels:
        off = _find_once(template, np.float64(value).astype("<f8").tobytes())
        if off is None:
            return None
        offsets.append(off)
    stamp_offset = None
    if stamped:
        stamp = np.array([_SENTINEL_SEC, _SENTINEL_NSEC], dtype="<u4").tobytes()
        stamp_offset = _find_once(template, stamp)
        if stamp_offset is None:
            return None
    layout = FixedLayout(template, tuple(offsets), stamp_offset)
    t_check = rng.integers(0, 2**31 - 1, size=checks) * 1_000_000_000 + rng.integers(
        0, 1_000_000_000, size=checks
    )
    v_check = rng.normal(size=(checks, fields)) * 10.0 ** rng.integers(-5, 5, size=(checks, 1))
    packed = layout.pack(t_check, v_check)
    for i in range(checks):
        expect = build(int(t_check[i]), v_check[i].tolist())
        if packed[i * layout.size : (i + 1) * layout.size] != expect:
            return None
    return layout


def split(packed: bytes, size: int) -> list[bytes]:
    """Cut back-to-back messages of ``size`` bytes apart."""
    return [packed[i : i + size] for i in range(0, len(packed), size)]


class CompressingLogWriter(LogWriter):
    """A :class:`LogWriter` that also compresses ROS 2 bags when ``compression="zstd"``.

    sqlite3 storage is compressed as a whole file (``.db3.zstd``), mcap storage chunk by
    chunk; rosbags' reader opens both. Other formats behave as in :class:`LogWriter`.
    """

    def __init__(
        self,
        path: str | Path,
        fmt: LogFormat,
        *,
        mcap_profile: McapProfile = "ros2",
        compression: Compression | None = None,
        chunk_bytes: int | None = None,
    ) -> None:
        super().__init__(
            path, fmt, mcap_profile=mcap_profile, compression=compression, chunk_bytes=chunk_bytes
        )

    def open(self) -> None:
        """Create the output."""
        if self.format not in {LogFormat.ROS2_SQLITE3, LogFormat.ROS2_MCAP} or (
            self.compression in {None, "none"}
        ):
            super().open()
            return
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

        if self.compression != "zstd":
            from impplan_cli.errors import ConfigError

            raise ConfigError(
                "ROS 2 bags are compressed with zstd only",
                value=self.compression,
                hint="use --compression zstd or none",
            )
        mcap = self.format is LogFormat.ROS2_MCAP
        writer: Any = Writer(
            self.path,
            version=9,
            storage_plugin=StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3,
        )
        writer.set_compression(
            CompressionMode.STORAGE if mcap else CompressionMode.FILE, CompressionFormat.ZSTD
        )
        writer.open()
        self._writer = writer
