"""ROS 2 sqlite3 storage files whose last records are still in their write-ahead log.

A recorder that writes in sqlite's WAL mode (rosbag2's ``resilient`` storage preset, and
any writer with ``PRAGMA journal_mode=WAL``) appends each transaction to ``NAME.db3-wal``
and moves it into ``NAME.db3`` only at a checkpoint, the last one when it closes. Killed
before that, it leaves the newest records in the ``-wal`` file alone, and a reader that opens
``NAME.db3`` read-only and immutable (as rosbags does) does not see them.
:func:`pending_wal` tells such a file; :func:`apply_wal` copies the pair into a scratch folder
and lets sqlite check the copy's log frame by frame (a frame cut short, or after the last
commit, is dropped, as sqlite's own recovery does) and move the committed ones into the
copy. The log's own files are only read.
"""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

from impplan_cli.logs.recover import count_text

WAL_HEADER = 32
"""Bytes of a WAL file's header; each frame has a 24-byte header and one page."""
_WAL_MAGIC = (0x377F0682, 0x377F0683)


def wal_of(path: Path) -> Path:
    """The write-ahead log beside the storage file at ``path``."""
    return path.with_name(f"{path.name}-wal")


def pending_wal(path: Path) -> str | None:
    """``NAME.db3-wal holds 812 pages not yet in NAME.db3`` where a write-ahead log with at
    least one whole frame lies beside ``path``, else None."""
    wal = wal_of(path)
    try:
        with wal.open("rb") as f:
            head = f.read(WAL_HEADER)
        size = wal.stat().st_size
    except OSError:
        return None
    if len(head) < WAL_HEADER:
        return None
    magic, _, page_size = struct.unpack(">III", head[:12])
    if magic not in _WAL_MAGIC or page_size < 512 or page_size & (page_size - 1):
        return None
    frames = (size - WAL_HEADER) // (24 + page_size)
    if frames == 0:
        return None
    return f"{wal.name} holds {count_text(frames)} pages not yet in {path.name}"


def apply_wal(src: Path, dst: Path) -> None:
    """Write at ``dst`` the storage file ``src`` with the committed transactions of its
    write-ahead log moved into it (``src`` and its log are only read).

    Raises:
        ValueError: sqlite cannot open the pair (its error, with the file's name).
    """
    import apsw

    shutil.copyfile(src, dst)
    shutil.copyfile(wal_of(src), wal_of(dst))
    try:
        db = apsw.Connection(str(dst))
        try:
            db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            db.execute("PRAGMA journal_mode=DELETE")
        finally:
            db.close()
    except apsw.Error as err:
        raise ValueError(f"{src.name} with its {wal_of(src).name}: {err}") from None
    for leftover in (wal_of(dst), dst.with_name(f"{dst.name}-shm")):
        leftover.unlink(missing_ok=True)
