"""ROS 2 sqlite3 storage in bulk: the rows of the wanted topics, many rows per fetch.

The database is opened read-only and immutable (no ``-wal``/``-shm`` files are
touched or created) with apsw, the sqlite binding rosbags uses.

Order: rosbags asks for ``... ORDER BY timestamp``. When sqlite answers that by
scanning the timestamp index (``EXPLAIN QUERY PLAN`` says so, with no temporary
sort), ties come out in rowid order, so the order is exactly ``(timestamp, id)``.
Then the table is read in rowid order (a plain scan, cheaper than following the
index) and the fast path's final stable sort by log time gives that same order.
Each batch is one aggregate row over a range of rowids: the blobs concatenated
by ``group_concat``, and each row's id, timestamp, length and topic as text
(checked: ids increasing, lengths adding up). Python then touches a few objects
per 65536 rows instead of four per row. Otherwise the rows are fetched one by
one with rosbags' own statement, in its order.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from impplan_cli.logs.fast.batch import Batch, GiveUp, IntArray, TopicPart, prefetch

ROWS_PER_BATCH = 1 << 16

_QUERY = (
    "SELECT topics.id,messages.timestamp,messages.data "
    "FROM messages JOIN topics ON messages.topic_id=topics.id "
    "WHERE topics.id IN ({marks}) ORDER BY timestamp"
)


def sqlite_batches(path: Path, topic_ids: Mapping[int, str], *, major: int = 0) -> Iterator[Batch]:
    """Batches of the rows of ``topic_ids`` (database topic id -> topic) in query order.

    Raises:
        GiveUp: The database cannot be opened or queried.
    """
    import apsw

    uri = f"{Path(path).resolve().as_uri()}?immutable=1"
    try:
        db = apsw.Connection(uri, flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI)
    except apsw.Error:
        raise GiveUp from None
    try:
        ids = tuple(topic_ids)
        query = _QUERY.format(marks=",".join("?" for _ in ids))
        try:
            if _index_ordered(db, query, ids):
                yield from _aggregated(db, topic_ids, major)
                return
            cursor = db.execute(query, ids)
        except apsw.Error:
            raise GiveUp from None
        while True:
            try:
                rows = list(itertools.islice(cursor, ROWS_PER_BATCH))
            except apsw.Error:
                raise GiveUp from None
            if not rows:
                break
            yield _batch(rows, topic_ids, major)
    finally:
        db.close()


_AGGREGATE = (
    "SELECT count(*), CAST(group_concat(data, '') AS BLOB), group_concat(id), "
    "group_concat(timestamp), group_concat(length(data)), group_concat(topic_id) "
    "FROM messages WHERE topic_id IN ({marks}) AND id >= ? AND id < ?"
)


def _index_ordered(db: Any, query: str, ids: tuple[int, ...]) -> bool:
    """Whether sqlite answers rosbags' query by a timestamp index scan (ties in rowid order)."""
    if [row[0] for row in db.execute("PRAGMA encoding")] != ["UTF-8"]:
        return False  # group_concat would transcode the blobs
    plan = [str(row[-1]) for row in db.execute("EXPLAIN QUERY PLAN " + query, ids)]
    if any("TEMP B-TREE" in step for step in plan):
        return False
    index = {str(row[1]) for row in db.execute("PRAGMA index_list(messages)")}
    scans = [step for step in plan if step.startswith(("SCAN messages", "SEARCH messages"))]
    if len(scans) != 1 or " USING INDEX " not in scans[0]:
        return False
    name = scans[0].split(" USING INDEX ", 1)[1].split()[0]
    if name not in index:
        return False
    columns = [str(row[2]) for row in db.execute(f"PRAGMA index_info({name})")]
    return columns == ["timestamp"]


def _aggregated(db: Any, topic_ids: Mapping[int, str], major: int) -> Iterator[Batch]:
    """Rows in rowid order, one aggregate row per range of ``ROWS_PER_BATCH`` rowids."""
    ids = tuple(topic_ids)
    statement = _AGGREGATE.format(marks=",".join("?" for _ in ids))
    ((low, high),) = db.execute("SELECT min(id), max(id) FROM messages")
    if low is None:
        return

    def load(lo: int) -> tuple[int, Any]:
        # apsw releases the GIL while sqlite works: the next range is read meanwhile
        ((*row,),) = db.execute(statement, (*ids, lo, lo + ROWS_PER_BATCH))
        return lo, row

    for lo, (count, blob, rowid, stamps, lengths, tids) in prefetch(
        range(int(low), int(high) + 1, ROWS_PER_BATCH), load
    ):
        if not count:
            continue
        rowids, log_ns, length, tid = (
            _integers(text, count) for text in (rowid, stamps, lengths, tids)
        )
        if (
            not isinstance(blob, bytes)
            or int(length.sum()) != len(blob)
            or np.any(rowids[1:] <= rowids[:-1])
            or rowids[0] < lo
            or rowids[-1] >= lo + ROWS_PER_BATCH
        ):
            raise GiveUp
        start = np.cumsum(length) - length
        buf = np.frombuffer(blob, dtype=np.uint8)
        yield Batch(buf, _split(tid, log_ns, start, length, topic_ids), major)


def _integers(text: Any, count: int) -> IntArray:
    """The comma-separated integers of a ``group_concat``, exactly ``count`` of them."""
    if not isinstance(text, str):
        raise GiveUp
    values = np.fromstring(text, dtype=np.int64, sep=",")
    if len(values) != count:
        raise GiveUp
    return values


def _split(
    tid: IntArray, log_ns: IntArray, start: IntArray, length: IntArray, topic_ids: Mapping[int, str]
) -> dict[str, TopicPart]:
    by_topic: dict[str, list[int]] = {}
    for i, topic in topic_ids.items():
        by_topic.setdefault(topic, []).append(i)
    out: dict[str, TopicPart] = {}
    for topic, its in by_topic.items():
        sel: IntArray = np.flatnonzero(np.isin(tid, its) if len(its) > 1 else tid == its[0])
        out[topic] = TopicPart(log_ns[sel], start[sel], length[sel])
    return out


def _batch(rows: list[tuple[int, int, bytes]], topic_ids: Mapping[int, str], major: int) -> Batch:
    tids, stamps, blobs = zip(*rows, strict=True)
    n = len(rows)
    try:
        buf = np.frombuffer(b"".join(blobs), dtype=np.uint8)
    except TypeError:
        raise GiveUp from None  # a NULL or text value where a blob belongs
    length = np.fromiter(map(len, blobs), dtype=np.int64, count=n)
    start = np.cumsum(length) - length
    log_ns = np.fromiter(stamps, dtype=np.int64, count=n)
    tid = np.fromiter(tids, dtype=np.int64, count=n)
    return Batch(buf, _split(tid, log_ns, start, length, topic_ids), major)


_COUNT_JOIN = " LEFT JOIN messages ON topics.id == messages.topic_id"


def countless_reader_class() -> type[Any]:
    """A subclass of rosbags' sqlite3 storage reader that skips counting every message.

    rosbags' storage ``_open`` lists the topics with ``count(messages.id)`` over a LEFT JOIN
    of the whole messages table (3 s for an hour at 400 Hz on four topics), while the bag
    reader above it takes every count from metadata.yaml and uses the storage's
    connections only for their ids, types and definitions. This subclass runs the same
    ``_open`` with that one query asking for the topics alone (counts 0). Any other query,
    or a rosbags whose query reads differently, runs unchanged.

    Use :func:`use_countless_storage` on a rosbags ``rosbag2.Reader`` before ``open()``.
    """
    from rosbags.rosbag2 import storage_sqlite3

    module: Any = storage_sqlite3  # its apsw is swapped for the length of one _open

    class CountlessSqlite3Reader(storage_sqlite3.Sqlite3Reader):
        """rosbags' sqlite3 storage reader without the per-topic message count."""

        def _open(self) -> None:
            real = module.apsw
            module.apsw = _Apsw(real)
            try:
                super()._open()
            finally:
                module.apsw = real

    return CountlessSqlite3Reader


def use_countless_storage(reader: Any) -> None:
    """Make a rosbags ``rosbag2.Reader`` of a bag directory open its sqlite3 files countless.

    Only a directory's reader takes its counts from metadata.yaml; a bare ``.db3`` file's
    counts are the storage's own, so it is left as it is.
    """
    directory: Any = getattr(reader, "storage", None)
    plugins = getattr(directory, "STORAGE_PLUGINS", None)
    if isinstance(plugins, Mapping) and "sqlite3" in plugins and hasattr(directory, "storages"):
        directory.STORAGE_PLUGINS = {**plugins, "sqlite3": countless_reader_class()}


class _Apsw:
    """apsw, with connections whose cursors drop the message count from the topic listing."""

    def __init__(self, real: Any) -> None:
        self._real = real

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)

    def Connection(self, *args: Any, **kwargs: Any) -> Any:
        return _Connection(self._real.Connection(*args, **kwargs))


class _Connection:
    def __init__(self, real: Any) -> None:
        self._real = real

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)

    def cursor(self) -> Any:
        return _Cursor(self._real.cursor())


class _Cursor:
    def __init__(self, real: Any) -> None:
        self._real = real

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)

    def execute(self, sql: str, *args: Any, **kwargs: Any) -> Any:
        if "count(messages.id)" in sql and _COUNT_JOIN in sql:
            sql = sql.replace("count(messages.id)", "0").replace(_COUNT_JOIN, "")
        return self._real.execute(sql, *args, **kwargs)
