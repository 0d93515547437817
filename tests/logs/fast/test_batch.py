"""Field gathering of the fast path: strided runs, irregular positions, and in-place output."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from impplan_cli.logs.fast import batch as fast_batch
from impplan_cli.logs.fast.batch import find_runs, gather_fields, run_ahead
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.reader import open_log
from impplan_cli.signals import fastpath
from tests.logbuilder import trajectory, write_walk_log

FIELDS = [(0, "<u4", 2), (8, "<f8", 3), (3, "u1", 5)]


def _expected(buf: np.ndarray, pos: np.ndarray) -> list[np.ndarray]:
    """Each field read message by message with ``np.frombuffer``."""
    out = []
    for off, dtype, count in FIELDS:
        size = np.dtype(dtype).itemsize * count
        rows = [np.frombuffer(buf[p + off : p + off + size].tobytes(), dtype) for p in pos]
        out.append(np.array(rows, dtype=dtype).reshape(len(pos), count))
    return out


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 300),
    stride=st.integers(32, 40) | st.integers(200, 208),  # side by side, or far apart
    jitter=st.booleans(),
    seed=st.integers(0, 2**16),
    into=st.booleans(),
)
def test_fields_match_a_message_by_message_read(
    n: int, stride: int, jitter: bool, seed: int, into: bool
) -> None:
    rng = np.random.default_rng(seed)
    pos = np.arange(n, dtype=np.int64) * stride + 3
    if jitter and n:
        pos += np.sort(rng.integers(0, 3, size=n))  # runs of changing stride, or irregular
    buf = rng.integers(0, 256, size=int(pos[-1]) + 64 if n else 8, dtype=np.uint8)
    out = [None, np.full((n, 3), np.nan), None] if into else []
    got = gather_fields(buf, pos, FIELDS, out=out)
    for g, w in zip(got, _expected(buf, pos), strict=True):
        assert g.dtype == w.dtype
        assert g.shape == w.shape
        assert g.tobytes() == w.tobytes()
    if into:
        assert got[1] is out[1]  # written in place


def test_near_fields_are_gathered_as_one_span_when_messages_lie_far_apart() -> None:
    assert fast_batch._spans([0, 8, 3], [8, 24, 5], 96) == [(0, 32, [0, 2, 1])]
    assert fast_batch._spans([0, 8, 3], [8, 24, 5], 0) == [(0, 8, [0]), (3, 8, [2]), (8, 32, [1])]
    assert fast_batch._spans([0, 200, 4], [8, 8, 0], 96) == [(0, 8, [0]), (200, 208, [1])]


def test_both_ways_of_gathering_are_exercised() -> None:
    regular = np.arange(300, dtype=np.int64) * 36
    assert find_runs(regular) == [(0, 300, 36)]  # one strided copy per field
    irregular = np.cumsum(np.random.default_rng(0).integers(33, 40, size=300))
    assert find_runs(irregular) is None  # byte-wise fancy indexing


@pytest.mark.parametrize("n", [100, 10])  # strided runs, and byte-wise gathering
@pytest.mark.parametrize(
    "dest",
    [
        lambda n: np.zeros((n, 6))[:, ::2],  # strided columns
        lambda n: np.zeros((n, 6))[:, :3],  # strided rows
        lambda n: np.zeros((n, 2)),  # too narrow
        lambda n: np.zeros((n, 3), np.float32),  # another type
    ],
)
def test_only_matching_contiguous_arrays_are_written_into(n: int, dest: Any) -> None:
    buf = np.zeros(4096, np.uint8)
    pos = np.arange(n, dtype=np.int64) * 40
    with pytest.raises(ValueError, match="C-contiguous"):
        gather_fields(buf, pos, FIELDS, out=[None, dest(n)])


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.ROS1, LogFormat.ROS2_SQLITE3])
def test_fixed_size_messages_are_decoded_into_the_output_columns(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: LogFormat
) -> None:
    """Messages of one size are copied once, from the batch straight into the columns."""
    monkeypatch.setattr(fast_batch, "BATCH_BYTES", 20_000)
    copies: list[int] = []
    append = fastpath._Column.append

    def counted(self: fastpath._Column, values: np.ndarray) -> None:
        if values.dtype.kind == "f":
            copies.append(len(values))
        append(self, values)

    monkeypatch.setattr(fastpath._Column, "append", counted)
    name = "walk.bag" if fmt is LogFormat.ROS1 else "walk"
    traj = trajectory(3000)
    path = write_walk_log(tmp_path / name, traj, fmt, measured="stamped", extra_topics=False)
    with open_log(path) as log:
        layouts = {t: fastpath.layout_for(log, t) for t in log.topics}
        read = fastpath.read_topics(log, {t: lay for t, lay in layouts.items() if lay})
    assert set(read) == set(log.topics)
    assert copies == []  # no float column was copied after decoding
    _, cols = read["/base_ref/pose"]
    assert cols.pose is not None
    assert np.array_equal(cols.pose[:, :3], traj.p_ref)


def test_run_ahead_yields_in_order_and_raises_where_due() -> None:
    import threading

    where: list[str] = []

    def source() -> Iterator[int]:
        for i in range(5):
            where.append(threading.current_thread().name)
            yield i
        raise fast_batch.GiveUp

    got: list[int] = []

    def consume() -> None:
        got.extend(run_ahead(source()))

    with pytest.raises(fast_batch.GiveUp):
        consume()
    assert got == [0, 1, 2, 3, 4]  # every item before the error, in order
    assert set(where) == {"impplan-read"}  # produced in the thread


def test_run_ahead_stops_and_closes_its_source_when_left_early() -> None:
    import threading

    closed = threading.Event()
    produced: list[int] = []

    def source() -> Iterator[int]:
        try:
            for i in range(1000):
                produced.append(i)
                yield i
        finally:
            closed.set()

    items = run_ahead(source(), depth=1)
    for item in items:
        if item == 2:
            break
    items.close()  # as when the loop's frame ends
    assert closed.is_set()
    assert len(produced) <= 5  # at most the waiting item and the one being made
    assert not any(t.name == "impplan-read" for t in threading.enumerate())


def test_a_failing_consumer_stops_the_thread(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import threading

    monkeypatch.setattr(fast_batch, "BATCH_BYTES", 5_000)
    path = write_walk_log(tmp_path / "w.bag", trajectory(2000), LogFormat.ROS1, extra_topics=False)

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("decoder bug")

    monkeypatch.setattr(fastpath, "decode", broken)
    with open_log(path) as log:
        layouts = {t: lay for t in log.topics if (lay := fastpath.layout_for(log, t))}
        with pytest.raises(RuntimeError, match="decoder bug"):
            fastpath.read_topics(log, layouts)
    assert not any(t.name == "impplan-read" for t in threading.enumerate())
