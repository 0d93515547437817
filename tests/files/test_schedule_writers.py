"""The streaming schedule writers give the same files as one value (or message) at a time:
JSON and CSV byte for byte, MCAP record for record; each opens in its standard reader."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.files import schedule_text
from impplan_cli.files.schedule_text import float_texts
from impplan_cli.files.schedule_write import write_schedule
from impplan_cli.logs.mcap_bulk import BulkWriter
from tests.files import schedule_oracle as oracle
from tests.files.test_schedule import planned


def odd(schedule: Schedule) -> Schedule:
    """Values a writer might format differently: -0.0, inf, NaN, subnormals, huge, tiny."""
    d = schedule.d.copy()
    d[3, 0] = -0.0
    d[4, 0] = 5e-324
    d[5, 1] = 1.2345678901234567e300
    d[6, 2] = 1e-7
    peak = schedule.peak.copy() if schedule.peak is not None else None
    if peak is not None:
        peak[7, 3] = math.inf
        peak[8, 4] = math.nan
    return dataclasses.replace(schedule, d=d, peak=peak)


SCHEDULES = {
    "varying": lambda: planned(1500),
    "constant": lambda: planned(1),
    "odd": lambda: odd(planned(300, d_intrinsic=False)),
}


@pytest.fixture(params=[5, 8192], ids=["small-blocks", "default-blocks"])
def blocks(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> int:
    """Blocks of 5 rows put block edges inside every run of the test schedules."""
    monkeypatch.setattr(schedule_text, "BLOCK_ROWS", request.param)
    return int(request.param)


@pytest.mark.parametrize("name", SCHEDULES)
def test_json_and_csv_match_the_value_by_value_writers(
    tmp_path: Path, blocks: int, name: str
) -> None:
    schedule = SCHEDULES[name]()
    for suffix, text_of in [("json", oracle.schedule_json_text), ("csv", oracle.schedule_csv_text)]:
        path = write_schedule(schedule, tmp_path / f"s.{suffix}")
        assert path.read_text(encoding="utf-8") == text_of(schedule), suffix


def test_json_loads_and_csv_parses(tmp_path: Path) -> None:
    schedule = planned(1500)
    doc = json.loads(write_schedule(schedule, tmp_path / "s.json").read_text())
    np.testing.assert_array_equal(doc["t"], schedule.t)
    np.testing.assert_array_equal(doc["axes"]["roll"]["d"], schedule.d[:, 3])
    with write_schedule(schedule, tmp_path / "s.csv").open(newline="") as f:
        rows = list(csv.reader(line for line in f if not line.startswith("#")))
    header, body = rows[0], np.array(rows[1:])
    assert len(body) == len(schedule.t)
    np.testing.assert_array_equal(body[:, header.index("k_pitch")].astype(float), schedule.k[:, 4])
    np.testing.assert_array_equal(body[:, header.index("t")].astype(float), schedule.t)


def messages(path: Path) -> dict[str, list[tuple[int, int, int, bytes]]]:
    """Each topic's messages in the order of the file (the writers may interleave topics
    differently within a chunk; each topic's order is its time order)."""
    out: dict[str, list[tuple[int, int, int, bytes]]] = {}
    with path.open("rb") as f:
        reader = make_reader(f)
        for _, c, m in reader.iter_messages(log_time_order=False):
            out.setdefault(c.topic, []).append((m.log_time, m.publish_time, m.sequence, m.data))
    return out


@pytest.mark.parametrize("name", SCHEDULES)
def test_mcap_matches_message_by_message(tmp_path: Path, name: str) -> None:
    schedule = SCHEDULES[name]()
    new = write_schedule(schedule, tmp_path / "new.mcap")
    old = oracle.write_schedule_mcap(schedule, tmp_path / "old.mcap")
    assert messages(new) == messages(old)
    with new.open("rb") as f:  # in time order, as Foxglove and PlotJuggler read it
        times = [m.log_time for _, _, m in make_reader(f).iter_messages(log_time_order=True)]
    assert times == sorted(times)
    with new.open("rb") as f, old.open("rb") as g:
        metadata = [[(r.name, r.metadata) for r in make_reader(h).iter_metadata()] for h in (f, g)]
    assert metadata[0] == metadata[1]


@pytest.mark.parametrize(("size", "chunk_size"), [(20, 1024), (132, 1 << 20), (7, 1)])
def test_bulk_writer_equals_add_message(tmp_path: Path, size: int, chunk_size: int) -> None:
    """Many messages at once on one channel, single ones on another between them."""
    rng = np.random.default_rng(size)
    times = np.sort(rng.integers(0, 10**12, 900)).astype(np.int64)
    data = rng.integers(0, 256, (900, size), dtype=np.uint8)
    paths = []
    for cls in (Writer, BulkWriter):
        path = tmp_path / f"{cls.__name__}.mcap"
        with path.open("wb") as stream:
            writer = cls(stream, chunk_size=chunk_size)
            writer.start(profile="", library="test")
            schema = writer.register_schema("s", "", b"")
            bulk = writer.register_channel("/bulk", "", schema)
            single = writer.register_channel("/single", "", schema)
            for start in range(0, 900, 300):
                part = slice(start, start + 300)
                if isinstance(writer, BulkWriter):
                    writer.add_fixed(bulk, times[part], data[part])
                else:
                    for t, row in zip(times[part].tolist(), data[part], strict=True):
                        writer.add_message(bulk, log_time=t, data=row.tobytes(), publish_time=t)
                t = int(times[min(start + 299, 899)])
                writer.add_message(single, log_time=t, data=b"x" * start, publish_time=t)
            writer.finish()
        paths.append(path)
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert sum(map(len, messages(paths[1]).values())) == 903


def test_float_texts_are_reprs() -> None:
    values = np.array([0.1, 0.1, -0.0, 0.0, 1e16, 1e-5, np.inf, -np.inf, np.nan, 0.1, 2.5])
    assert float_texts(values).tolist() == [repr(v) for v in values.tolist()]
    assert float_texts(values, "null").tolist() == [
        repr(v) if math.isfinite(v) else "null" for v in values.tolist()
    ]
    runs = np.repeat([1.5, -0.0, 0.0, 3.0], 50)
    assert float_texts(runs).tolist() == [repr(v) for v in runs.tolist()]
