"""ROS 2 sqlite3 storage in bulk: the rows of the wanted topics, blobs joined per batch.

The database is opened read-only and immutable (no ``-wal``/``-shm`` files are
touched or created) with apsw, the sqlite binding rosbags uses, and queried with
the same statement as rosbags' storage reader, so ties in ``ORDER BY timestamp``
come out in the same order. sqlite itself is the limit here: the rows are
fetched in batches and their blobs joined into one buffer per batch.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np

from impplan_cli.io.fast_batch import Batch, GiveUp, IntArray, TopicPart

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
    topics: dict[str, TopicPart] = {}
    by_topic: dict[str, list[int]] = {}
    for i, topic in topic_ids.items():
        by_topic.setdefault(topic, []).append(i)
    for topic, its in by_topic.items():
        mask = np.isin(tid, its) if len(its) > 1 else tid == its[0]
        sel: IntArray = np.flatnonzero(mask)
        topics[topic] = TopicPart(log_ns[sel], start[sel], length[sel])
    return Batch(buf, topics, major)
