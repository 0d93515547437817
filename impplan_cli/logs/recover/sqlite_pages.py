"""Pages of a sqlite database file read one by one: what :mod:`.sqlite` needs of a file cut
short where sqlite itself stops.

sqlite reads a table's b-tree from its root; where an interior page lies beyond the cut,
every leaf below it is out of sqlite's reach although the leaves themselves are whole.
:func:`continuation` finds the rows that follow those sqlite read: the tree walked from its
root (each page once), then the table leaf pages no surviving interior page reaches, taken
by the shape of their rows (``messages``: the id as the rowid's alias, two integers, a
blob), the free list's pages left out. Its work is bounded by the file's page count, and
each overflow chain by its row's size.

Page layout: https://www.sqlite.org/fileformat2.html (b-tree pages, cells, overflow pages,
records, the free list).
"""

from __future__ import annotations

import bisect
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

HEADER = 100
"""Bytes of the database header at the start of page 1."""
MAGIC = b"SQLite format 3\x00"
_TABLE_LEAF, _TABLE_INTERIOR = 0x0D, 0x05


class BadPage(Exception):
    """A page or a cell that does not parse."""


@dataclass(frozen=True)
class Geometry:
    """What a database file's header and size say.

    Attributes:
        page_size: Bytes per page.
        usable: Bytes per page less the reserved bytes at its end.
        whole: Pages wholly in the file.
        size: The file's size, bytes.
        expected: Bytes the header says the file holds, None where its count is not valid.
    """

    page_size: int
    usable: int
    whole: int
    size: int
    expected: int | None

    @property
    def cut(self) -> bool:
        """Whether the file is shorter than its header says, or ends inside a page."""
        return self.size % self.page_size != 0 or (
            self.expected is not None and self.size < self.expected
        )


def geometry(path: Path) -> Geometry | None:
    """The header's page size and count against the file's size, or None where the file
    does not begin with a whole sqlite header."""
    with path.open("rb") as f:
        head = f.read(HEADER)
        size = f.seek(0, 2)
    if len(head) < HEADER or not head.startswith(MAGIC):
        return None
    (raw,) = struct.unpack_from(">H", head, 16)
    page_size = 65536 if raw == 1 else raw
    reserved = head[20]
    if page_size < 512 or page_size & (page_size - 1) or page_size - reserved < 480:
        return None
    counter, pages = struct.unpack_from(">II", head, 24)
    (valid_for,) = struct.unpack_from(">I", head, 92)
    expected = pages * page_size if pages and counter == valid_for else None
    return Geometry(page_size, page_size - reserved, size // page_size, size, expected)


class Pages:
    """The whole pages of a database file, read on demand (page numbers from 1)."""

    def __init__(self, f: Any, geo: Geometry) -> None:
        self._f = f
        self.geo = geo

    def __contains__(self, pgno: int) -> bool:
        return 1 <= pgno <= self.geo.whole

    def read(self, pgno: int) -> bytes:
        if pgno not in self:
            raise BadPage(pgno)
        self._f.seek((pgno - 1) * self.geo.page_size)
        return bytes(self._f.read(self.geo.page_size))


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    if i < len(buf) and buf[i] < 0x80:
        return buf[i], i + 1
    value = 0
    for k in range(8):
        if i + k >= len(buf):
            raise BadPage("varint")
        byte = buf[i + k]
        value = (value << 7) | (byte & 0x7F)
        if byte < 0x80:
            return value, i + k + 1
    if i + 8 >= len(buf):
        raise BadPage("varint")
    return (value << 8) | buf[i + 8], i + 9


def _cells(page: bytes, pgno: int) -> tuple[int, list[int], int]:
    """A b-tree page's type, its cells' offsets and (interior pages) its right-most child."""
    h = HEADER if pgno == 1 else 0
    if len(page) < h + 8:
        raise BadPage(pgno)
    kind = page[h]
    (n,) = struct.unpack_from(">H", page, h + 3)
    interior = kind in (0x02, 0x05)
    start = h + (12 if interior else 8)
    if kind not in (0x02, 0x05, 0x0A, 0x0D) or start + 2 * n > len(page):
        raise BadPage(pgno)
    right = struct.unpack_from(">I", page, h + 8)[0] if interior else 0
    offsets = list(struct.unpack_from(f">{n}H", page, start))
    if any(not start <= o < len(page) for o in offsets):
        raise BadPage(pgno)
    return kind, offsets, right


def _payload(pages: Pages, page: bytes, at: int, size: int) -> tuple[bytes, list[int]] | None:
    """A table leaf cell's payload of ``size`` bytes starting at ``at``, with its overflow
    pages; None where an overflow page is not in the file."""
    usable = pages.geo.usable
    most = usable - 35
    if size <= most:
        if at + size > usable:
            raise BadPage("cell")
        return page[at : at + size], []
    least = (usable - 12) * 32 // 255 - 23
    local = least + (size - least) % (usable - 4)
    if local > most:
        local = least
    if at + local + 4 > usable:
        raise BadPage("cell")
    parts = [page[at : at + local]]
    (nxt,) = struct.unpack_from(">I", page, at + local)
    chain: list[int] = []
    left = size - local
    while left > 0:  # as many pages as the size needs, never more
        if nxt not in pages:
            return None
        if nxt in chain:
            raise BadPage("overflow loop")
        chain.append(nxt)
        over = pages.read(nxt)
        (following,) = struct.unpack_from(">I", over, 0)
        take = min(left, usable - 4)
        parts.append(over[4 : 4 + take])
        left -= take
        nxt = following
    return b"".join(parts), chain


def _record(payload: bytes) -> list[Any]:
    """A record's values (integers, floats, bytes; text as bytes; None)."""
    hsize, i = _varint(payload, 0)
    if not 1 <= hsize <= len(payload):
        raise BadPage("record")
    types = []
    while i < hsize:
        t, i = _varint(payload, i)
        types.append(t)
    out: list[Any] = []
    at = hsize
    widths = {1: 1, 2: 2, 3: 3, 4: 4, 5: 6, 6: 8}
    for t in types:
        if t == 0:
            out.append(None)
        elif t in widths:
            w = widths[t]
            if at + w > len(payload):
                raise BadPage("record")
            out.append(int.from_bytes(payload[at : at + w], "big", signed=True))
            at += w
        elif t == 7:
            if at + 8 > len(payload):
                raise BadPage("record")
            out.append(struct.unpack_from(">d", payload, at)[0])
            at += 8
        elif t in (8, 9):
            out.append(t - 8)
        elif t >= 12:
            n = (t - 12) // 2
            if at + n > len(payload):
                raise BadPage("record")
            raw = bytes(payload[at : at + n])
            out.append(raw if t % 2 == 0 else raw.decode("utf-8", "replace"))
            at += n
        else:
            raise BadPage("record")
    return out


Row = tuple[int, int, int, bytes]
"""A message row: rowid, topic id, timestamp (ns), data."""

_INT_WIDTHS = {1: 1, 2: 2, 3: 3, 4: 4, 5: 6, 6: 8}


def _message(rowid: int, payload: bytes, pgno: int) -> Row:
    """A ``messages`` record (id NULL as the rowid's alias, two integers, a blob).

    Raises:
        BadPage: A record of another shape.
    """
    if len(payload) > 4 and payload[0] < 0x80 and payload[1] == 0:  # the usual header
        hsize, a, b = payload[0], payload[2], payload[3]
        blob, end = _varint(payload, 4)
        at = hsize
        if end == hsize and blob >= 12 and blob % 2 == 0:
            ints = []
            for t in (a, b):
                if t in _INT_WIDTHS:
                    w = _INT_WIDTHS[t]
                    ints.append(int.from_bytes(payload[at : at + w], "big", signed=True))
                    at += w
                elif t in (8, 9):
                    ints.append(t - 8)
                else:
                    raise BadPage(pgno)
            data = payload[at:]
            if len(data) != (blob - 12) // 2:
                raise BadPage(pgno)
            return rowid, ints[0], ints[1], bytes(data)
    values = _record(payload)
    if (
        len(values) != 4
        or values[0] is not None
        or not all(isinstance(v, int) for v in values[1:3])
        or not isinstance(values[3], bytes)
    ):
        raise BadPage(pgno)
    return rowid, values[1], values[2], values[3]


def leaf_rows(pages: Pages, pgno: int) -> Iterator[tuple[int, Row | None]]:
    """The rows of a table leaf page of the messages table: (rowid, row), the row None where
    one of its overflow pages is not in the file.

    Raises:
        BadPage: Not a leaf page of rows shaped as messages.
    """
    page = pages.read(pgno)
    kind, offsets, _ = _cells(page, pgno)
    if kind != _TABLE_LEAF:
        raise BadPage(pgno)
    for at in offsets:
        size, i = _varint(page, at)
        rowid, i = _varint(page, i)
        got = _payload(pages, page, i, size)
        if got is None:
            yield rowid, None
            continue
        yield rowid, _message(rowid, got[0], pgno)


@dataclass
class _Walk:
    """What a walk of a table b-tree found."""

    leaves: list[tuple[int, int, int | None]]
    """Leaf pages reached, in key order, with their rowid ranges (low, high]."""
    holes: list[tuple[int, int | None]]
    """Rowid ranges (low, high], high None for no bound, below a page not in the file."""
    pages: set[int]
    """Every page of the tree reached (interior and leaf)."""


def _walk(pages: Pages, root: int) -> _Walk:
    """The table b-tree rooted at ``root``, walked depth first in key order; each page once."""
    walk = _Walk([], [], set())
    stack: list[tuple[int, int, int | None]] = [(root, -(2**63) - 1, None)]
    while stack:
        pgno, low, high = stack.pop()
        if pgno not in pages or pgno in walk.pages:
            walk.holes.append((low, high))
            continue
        walk.pages.add(pgno)
        try:
            page = pages.read(pgno)
            kind, offsets, right = _cells(page, pgno)
        except BadPage:
            walk.holes.append((low, high))
            continue
        if kind == _TABLE_LEAF:
            walk.leaves.append((pgno, low, high))
            continue
        if kind != _TABLE_INTERIOR:
            walk.holes.append((low, high))
            continue
        children: list[tuple[int, int, int | None]] = []
        lo = low
        try:
            for at in offsets:
                (child,) = struct.unpack_from(">I", page, at)
                key, _ = _varint(page, at + 4)
                children.append((child, lo, key))
                lo = key
        except (BadPage, struct.error):
            walk.holes.append((low, high))
            continue
        children.append((right, lo, high))
        stack.extend(reversed(children))
    return walk


def _freelist(pages: Pages, head: bytes) -> set[int] | None:
    """The free pages, or None where the free list cannot be read whole."""
    trunk, count = struct.unpack_from(">II", head, 32)
    if count == 0:
        return set()
    free: set[int] = set()
    while trunk and len(free) < count:
        if trunk not in pages or trunk in free:
            return None
        free.add(trunk)
        page = pages.read(trunk)
        nxt, n = struct.unpack_from(">II", page, 0)
        if 8 + 4 * n > len(page):
            return None
        free.update(struct.unpack_from(f">{n}I", page, 8))
        trunk = nxt
    return free if len(free) >= count else None


class Holes:
    """Rowid ranges (low, high] below pages not in the file, merged, for bisection."""

    def __init__(self, holes: list[tuple[int, int | None]]) -> None:
        top = 2**63
        merged: list[list[int]] = []
        for low, high in sorted((lo, top if hi is None else hi) for lo, hi in holes):
            if merged and low <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], high)
            else:
                merged.append([low, high])
        self._lows = [m[0] for m in merged]
        self._highs = [m[1] for m in merged]

    def __bool__(self) -> bool:
        return bool(self._lows)

    def lost(self, first: int, last: int) -> bool:
        """Whether a rowid from ``first`` to ``last`` lies in a hole (False when empty)."""
        if first > last:
            return False
        k = bisect.bisect_left(self._highs, first)  # the first hole ending at or after it
        return k < len(self._lows) and self._lows[k] < last


@dataclass
class _Span:
    """The rows a leaf page holds: its first and last rowid, and its first row with an
    overflow page not in the file (None where all are whole)."""

    pgno: int
    first: int
    last: int
    bad: int | None


def _span(pages: Pages, pgno: int) -> _Span | None:
    rowids, bad = [], None
    for rowid, row in leaf_rows(pages, pgno):
        rowids.append(rowid)
        if row is None and bad is None:
            bad = rowid
    if not rowids or rowids != sorted(rowids):
        return None
    return _Span(pgno, rowids[0], rowids[-1], bad)


@dataclass
class Continuation:
    """Where the rows that follow those sqlite read lie.

    Attributes:
        pages: Leaf pages in rowid order, with the last rowid to take of each.
        orphans: How many of them no surviving interior page reaches.
    """

    pages: list[tuple[int, int]] = field(default_factory=list)
    orphans: int = 0


def continuation(pages: Pages, root: int, after: int) -> Continuation:
    """The leaf pages of the table rooted at ``root`` holding the rows after rowid
    ``after`` (the last one sqlite read; 0 for none), as far as the whole pages hold them
    without a gap where a page is missing, and up to the first row an overflow page of
    which is missing."""
    walk = _walk(pages, root)
    lost = list(walk.holes)
    spans: list[tuple[_Span, bool]] = []
    for pgno, low, high in walk.leaves:
        if high is None or high > after:
            got = _safe_span(pages, pgno)
            if got is None:
                lost.append((low, high))  # (a leaf that does not parse: its rows are lost)
            else:
                spans.append((got, False))
    holes = Holes(lost)
    out = Continuation()
    if not holes.lost(after + 1, after + 1):
        return out  # (sqlite stopped at a row cut short: no page can hold what follows)
    reached = {s.pgno for s, _ in spans}
    free = _freelist(pages, pages.read(1))
    if free is not None:  # (stale pages of a free list not known: no orphans)
        for pgno in range(1, pages.geo.whole + 1):
            if pgno in walk.pages or pgno in free or pgno in reached:
                continue
            page = pages.read(pgno)
            if page[HEADER if pgno == 1 else 0] != _TABLE_LEAF:
                continue
            got = _safe_span(pages, pgno)
            if got is not None and holes.lost(got.first, got.first) and got.last > after:
                spans.append((got, True))
    previous = after
    for span, orphan in sorted(spans, key=lambda s: s[0].first):
        if span.last <= previous:
            continue
        if span.first <= previous or holes.lost(previous + 1, span.first - 1):
            break  # (overlapping pages, or rows lost between)
        last = span.last if span.bad is None else span.bad - 1
        if last >= span.first:
            out.pages.append((span.pgno, last))
            out.orphans += orphan
        if span.bad is not None:
            break
        previous = span.last
    return out


def _safe_span(pages: Pages, pgno: int) -> _Span | None:
    try:
        return _span(pages, pgno)
    except (BadPage, struct.error):
        return None


def rows_of(pages: Pages, plan: Continuation, after: int) -> Iterator[Row]:
    """The rows of ``plan``'s pages, in rowid order (each page read again, one at a time)."""
    for pgno, last in plan.pages:
        for rowid, row in leaf_rows(pages, pgno):
            if after < rowid <= last and row is not None:
                yield row
