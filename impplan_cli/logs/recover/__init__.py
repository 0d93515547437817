"""Reading logs that are not whole: a recorder killed, a battery gone, a file cut short.

Each container is scanned record by record, in memory, the way its own repair tool would
rebuild it, and nothing is ever written into the log: ROS 1 bags without an index or cut
anywhere (:mod:`.ros1`, as ``rosbag reindex``), MCAP files without a summary or cut
mid-record, and chunks whose CRC fails (:mod:`.mcap`, as ``mcap recover``), ROS 2 bag folders
without a ``metadata.yaml`` or whose metadata disagrees with their storage files
(:mod:`.ros2`), and their sqlite3 storage files cut short (:mod:`.sqlite`, read page by page;
the rows read are copied to a scratch folder) or left with their newest records in a
write-ahead log (:mod:`.sqlite_wal`). What was recovered is told by a
:class:`Recovery`.

May import: :mod:`impplan_cli.errors`, :mod:`impplan_cli.logs.formats`; the libraries
(rosbags, mcap).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from impplan_cli.errors import ImpplanError

NS = 1_000_000_000


@dataclass(frozen=True)
class Recovery:
    """What was read of a log that was not whole.

    Attributes:
        kind: ``not-indexed`` (a ROS 1 bag never closed), ``truncated`` (cut mid-record),
            ``no-summary`` (an MCAP file never closed), ``corrupt-chunk`` (a chunk skipped),
            ``corrupt-record`` (messages of a ROS 1 chunk skipped, the others read),
            ``no-metadata`` or ``metadata-mismatch`` (a ROS 2 bag folder read from its files),
            ``wal`` (sqlite3 storage whose newest records were still in its ``-wal`` file).
        note: The one-line warning, e.g. ``not indexed: read 2 278 messages by scanning``.
        messages: Messages the log holds as read (all topics), None where not counted.
        lost_s: For a skipped chunk, the span of log time it held (s from the log's first
            message), where known.
    """

    kind: str
    note: str
    messages: int | None = None
    lost_s: tuple[float, float] | None = None

    def to_json(self) -> dict[str, Any]:
        """The entry of the JSON outputs' ``recovered`` lists (without the log's path)."""
        return {
            "kind": self.kind,
            "note": self.note,
            "messages": self.messages,
            "lost": None if self.lost_s is None else list(self.lost_s),
        }


def count_text(n: int) -> str:
    """``2278`` as ``2 278``: counts in notes grouped by thousands."""
    return f"{n:,}".replace(",", " ")


def seconds(t_ns: int, t0_ns: int) -> str:
    """A log time as ``28.1 s`` from the log's first message."""
    return f"{(t_ns - t0_ns) / NS:.1f} s"


def tell_not_whole(err: ImpplanError, path: str | Path, recovered: Sequence[Recovery]) -> None:
    """Add to ``err`` that the log at ``path`` was not read whole, with the notes of
    ``recovered`` its message does not give already: what was lost may be why it failed
    (trials, a signal or samples cut off)."""
    notes = [r.note for r in recovered if r.note not in err.message]
    if notes:
        err.add_context(f"what was read of {Path(path).name}: {'; '.join(notes)}")


def header_cut(path: Path, magic: bytes, ros1: bool) -> int | None:
    """The file's size if it ends inside its first record (the MCAP header, or the ROS 1
    bag header: nothing of it can be read), else None. ``magic`` is the format's."""
    import struct

    try:
        with path.open("rb") as f:
            head = f.read(len(magic) + (1 << 16))
            size = path.stat().st_size
    except OSError:
        return None
    if not head.startswith(magic):
        return None
    at = len(magic)
    if ros1:  # header length, header, data length, data
        if size < at + 4:
            return size
        (hlen,) = struct.unpack_from("<I", head, at)
        if size < at + 8 + hlen:
            return size
        if at + 8 + hlen <= len(head):
            (dlen,) = struct.unpack_from("<I", head, at + 4 + hlen)
            return size if size < at + 8 + hlen + dlen else None
        return None
    if size < at + 9:  # opcode and length, then the header record's content
        return size
    (length,) = struct.unpack_from("<Q", head, at + 1)
    return size if size < at + 9 + length else None
