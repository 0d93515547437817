"""A coupled schedule's matrices survive JSON, NPZ and MCAP, and CSV refuses it in one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.plan import plan
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.errors import ConfigError
from impplan_cli.files.schedule_read import read_schedule
from impplan_cli.files.schedule_write import write_ros_params, write_schedule
from tests.core.coupled.example import FREE, X0, XDOT0, B, base_inertia


@pytest.fixture(scope="module")
def coupled() -> Schedule:
    return plan(
        inertia_matrix=base_inertia(), b=B, duration=0.01, limits=FREE, x0_max=X0, xdot0_max=XDOT0
    ).schedule


def _same(a: Schedule, b: Schedule) -> None:
    assert a.matrices is not None
    assert b.matrices is not None
    assert sorted(a.matrices) == sorted(b.matrices) == ["D", "K", "Lambda"]
    for name, _arr in a.matrices.items():
        assert np.array_equal(np.asarray(b.matrix(name)), np.asarray(a.matrix(name))), name
    for name in ("t", "m", "b", "d", "k", "peak", "limit", "feasible"):
        assert np.array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name))), name


@pytest.mark.parametrize("suffix", [".json", ".npz", ".mcap"])
def test_round_trip(tmp_path: Path, coupled: Schedule, suffix: str) -> None:
    path = write_schedule(coupled, tmp_path / f"s{suffix}")
    back = read_schedule(path)
    _same(coupled, back)
    assert back.matrix("K").shape == (len(coupled), 6, 6)


def test_per_axis_schedule_has_no_matrices(tmp_path: Path) -> None:
    s = plan(inertia=[30, 30, 30, 1, 1, 1], b=B, x0_max=X0, xdot0_max=XDOT0).schedule
    assert read_schedule(write_schedule(s, tmp_path / "s.json")).matrices is None
    assert read_schedule(write_schedule(s, tmp_path / "s.npz")).matrices is None


def test_csv_and_ros_params_refuse_a_coupled_schedule(tmp_path: Path, coupled: Schedule) -> None:
    with pytest.raises(
        ConfigError, match=r"CSV holds per-axis schedules; write \.json, \.npz or \.mcap"
    ):
        write_schedule(coupled, tmp_path / "s.csv")
    assert not (tmp_path / "s.csv").exists()
    with pytest.raises(ConfigError, match="per-axis gains"):
        write_ros_params(coupled, tmp_path / "p.yaml")


def test_bad_matrices_are_named(tmp_path: Path, coupled: Schedule) -> None:
    import json

    path = write_schedule(coupled, tmp_path / "s.json")
    data = json.loads(path.read_text())
    data["matrices"]["K"] = [[[1.0] * 6] * 5]
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=r"matrices.K must be \(5, 6, 6\) or \(1, 6, 6\)"):
        read_schedule(path)


def test_mcap_holds_the_gains_matrix_topic(tmp_path: Path, coupled: Schedule) -> None:
    from mcap.reader import make_reader

    path = write_schedule(coupled, tmp_path / "s.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: c.id for c in summary.channels.values()}
        count = summary.statistics.channel_message_counts[topics["/impedance/gains_matrix"]]
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert count == len(coupled)
    assert meta["impplan_schedule"]["matrix_layout"].startswith("K then D")
