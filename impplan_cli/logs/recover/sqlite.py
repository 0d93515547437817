"""ROS 2 sqlite3 storage files cut short: the recorder killed, or the disk full.

sqlite refuses a database file shorter than its header says (``database disk image is
malformed``), even to list its tables. :func:`cut_short` tells such a file from its first
100 bytes and its size; :func:`salvage` then reads what is there, never writing into it,
and writes a new storage file (in a scratch folder) that rosbags and the fast path read as
a whole one:

- sqlite reads the file through a read-only view of its whole pages only, with the
  header's page count made to match them (a page past them is then an error, never a
  page of zeros): the schema and the small tables (``topics``, ``message_definitions``,
  ``schema``, ``metadata``) are copied as they are (but for the ``metadata`` row where the
  cut took it: written when the bag closes, its overflow pages lie at the file's end), then
  the ``messages`` rows in rowid order (the order they were recorded in) until the first
  page that is not there;
- where that page is an interior page, the leaves below it are whole but out of sqlite's
  reach: :func:`impplan_cli.logs.recover.sqlite_pages.continuation` finds them, so that
  what is read is the longest run of rows the whole pages hold;
- the indexes are made anew over the rows read.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from impplan_cli.logs.recover import count_text
from impplan_cli.logs.recover.sqlite_pages import (
    HEADER,
    MAGIC,
    Geometry,
    Pages,
    continuation,
    geometry,
    rows_of,
)

_MESSAGE_COLUMNS = ["id", "topic_id", "timestamp", "data"]
_ROWS_PER_INSERT = 4096


def cut_short(path: Path) -> str | None:
    """Why the sqlite3 storage file at ``path`` is not whole, or None where it looks whole
    (or is no sqlite file at all: then sqlite's own error says so)."""
    try:
        with path.open("rb") as f:
            head = f.read(HEADER)
    except OSError:
        return None
    if len(head) < HEADER and (MAGIC.startswith(head) or head.startswith(MAGIC)):
        return f"{path.name} is cut short inside its header ({len(head)} bytes)"
    geo = geometry(path)
    if geo is None or not geo.cut:
        return None
    return f"{path.name} is cut short ({share(geo)})"


def _query(path: Path, sql: str) -> int | None:
    """One integer sqlite answers about the file at ``path`` (read-only, immutable), or None
    where it cannot (then rosbags, reading it, says why)."""
    import apsw

    try:
        db = apsw.Connection(
            f"{path.resolve().as_uri()}?immutable=1",
            flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI,
        )
        try:
            ((value,),) = db.execute(sql)
        finally:
            db.close()
    except (apsw.Error, ValueError):
        return None
    return int(value or 0)


def rowid_span(path: Path) -> int | None:
    """``max(id) - min(id) + 1`` of the ``messages`` table (its row count where none were
    deleted): two index look-ups."""
    return _query(
        path,
        "SELECT (SELECT max(id) FROM messages) - (SELECT min(id) FROM messages) + 1",
    )


def row_count(path: Path) -> int | None:
    """The rows of the ``messages`` table (sqlite scans its smallest index)."""
    return _query(path, "SELECT count(*) FROM messages")


def share(geo: Geometry) -> str:
    """``truncated at 70 % of its 11 718 656 bytes``: how much of the file is there."""
    if geo.expected:
        pct = min(round(100 * geo.size / geo.expected), 99 if geo.size < geo.expected else 100)
        return f"truncated at {pct} % of its {count_text(geo.expected)} bytes"
    return f"cut short at byte {count_text(geo.size)}"


def salvage(src: Path, dst: Path) -> str:
    """Write at ``dst`` a sqlite3 storage file holding what the cut file ``src`` holds: its
    schema and small tables, and the longest run of its messages (in recording order) that
    its whole pages hold.

    Returns:
        What was there, e.g. ``w.db3 truncated at 70 % of its 11 718 656 bytes``.

    Raises:
        ValueError: What cannot be read (the header, the schema, the topics), in words.
    """
    import apsw

    geo = geometry(src)
    if geo is None or geo.whole == 0:
        raise ValueError(f"{src.name} is cut short inside its header or first page")
    name = f"impplan-whole-pages-{id(geo):x}"
    vfs = _whole_pages_vfs(name, geo)
    try:
        db = apsw.Connection(
            f"{src.resolve().as_uri()}?immutable=1",
            flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI,
            vfs=name,
        )
        try:
            _copy(db, src, dst, geo)
        finally:
            db.close()
    except apsw.Error as err:
        what = str(err).split(":")[-1].strip()
        raise ValueError(f"{src.name}'s schema or topics cannot be read ({what})") from None
    finally:
        vfs.unregister()
    return f"{src.name} {share(geo)}"


def _copy(db: Any, src: Path, dst: Path, geo: Geometry) -> None:
    """Copy ``db`` (the cut file) to a new database at ``dst``.

    Raises:
        ValueError: No ``messages`` table of rosbag2's columns.
    """
    import apsw

    cols = [str(r[1]) for r in db.execute("PRAGMA table_info(messages)")]
    if cols != _MESSAGE_COLUMNS:
        raise ValueError(f"{src.name} has no messages table of rosbag2's columns ({cols})")
    schema = [
        (str(kind), str(name), str(sql), int(root or 0))
        for kind, name, sql, root in db.execute(
            "SELECT type, name, sql, rootpage FROM sqlite_master WHERE sql IS NOT NULL "
            "AND name NOT LIKE 'sqlite%' ORDER BY rowid"
        )
    ]
    small = {
        name: _small_rows(db, name)
        for kind, name, _, _ in schema
        if kind == "table" and name != "messages"
    }
    ((encoding,),) = db.execute("PRAGMA encoding")
    out = apsw.Connection(str(dst))
    try:
        out.execute(f"PRAGMA page_size={geo.page_size}")
        out.execute(f"PRAGMA encoding='{encoding}'")
        out.execute("PRAGMA journal_mode=OFF")
        out.execute("BEGIN")
        for kind, _, sql, _ in schema:
            if kind == "table":
                out.execute(sql)
        for name, values in small.items():
            if values:
                marks = ",".join("?" for _ in values[0])
                out.executemany(f'INSERT INTO "{name}" VALUES ({marks})', values)
        insert = "INSERT INTO messages (id, topic_id, timestamp, data) VALUES (?, ?, ?, ?)"
        read = _Rows(db)
        for block in _blocks(iter(read)):
            out.executemany(insert, block)
        if read.stopped:  # a page not in the file: the rows that follow, from the pages
            root = next(r for kind, name, _, r in schema if name == "messages")
            with src.open("rb") as f:
                pages = Pages(f, geo)
                plan = continuation(pages, root, read.last)
                for block in _blocks(rows_of(pages, plan, read.last)):
                    out.executemany(insert, block)
        for kind, _, sql, _ in schema:
            if kind != "table":
                out.execute(sql)
        out.execute("COMMIT")
    finally:
        out.close()


def _small_rows(db: Any, name: str) -> list[Any]:
    """The rows of a small table; none of rosbag2's ``metadata`` table where its row is not
    in the file (written when the bag closes, a row longer than a page spills onto overflow
    pages at the file's end, the first a cut takes; nothing reads it: metadata.yaml, or the
    one made from the storage files, says the same)."""
    import apsw

    try:
        return list(db.execute(f'SELECT * FROM "{name}"'))
    except apsw.CorruptError:
        if name != "metadata":
            raise
        return []


class _Rows:
    """The ``messages`` rows sqlite reads in rowid order, until a page is not there."""

    def __init__(self, db: Any) -> None:
        self._db = db
        self.last = 0
        """The last rowid read (0 for none)."""
        self.stopped = False
        """Whether sqlite stopped at a page that is not in the file."""

    def __iter__(self) -> Iterator[tuple[int, int, int, bytes]]:
        import apsw

        query = "SELECT id, topic_id, timestamp, data FROM messages ORDER BY id"
        try:
            cursor = self._db.execute(query)  # (apsw takes the first step here)
        except apsw.CorruptError:
            self.stopped = True
            return
        while True:
            try:
                row = next(cursor)
            except StopIteration:
                return
            except apsw.CorruptError:
                self.stopped = True
                return
            self.last = int(row[0])
            yield row


def _blocks(rows: Iterator[Any]) -> Iterator[list[Any]]:
    while block := list(itertools.islice(rows, _ROWS_PER_INSERT)):
        yield block


def _whole_pages_vfs(name: str, geo: Geometry) -> Any:
    """A read-only sqlite VFS named ``name`` that shows a database file as its ``geo.whole``
    whole pages, the header's page count set to match (registered; unregister it)."""
    import apsw

    end = geo.whole * geo.page_size

    class WholePagesFile(apsw.VFSFile):
        def xFileSize(self) -> int:
            return end

        def xRead(self, amount: int, offset: int) -> bytes:
            if offset >= end:
                return b""  # (a short read: sqlite sees zeros, and the page count bars it)
            data = bytes(super().xRead(min(amount, end - offset), offset))
            if offset <= 28 and offset + len(data) >= 32:
                at = 28 - offset
                data = data[:at] + geo.whole.to_bytes(4, "big") + data[at + 4 :]
            return data

    class WholePagesVFS(apsw.VFS):
        def __init__(self) -> None:
            super().__init__(name, "")

        def xOpen(self, filename: Any, flags: list[int]) -> Any:
            if flags[0] & ~(
                apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI | apsw.SQLITE_OPEN_MAIN_DB
            ):
                raise apsw.CantOpenError("read-only")
            return WholePagesFile("", filename, flags)

    return WholePagesVFS()
