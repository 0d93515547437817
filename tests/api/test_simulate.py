"""``simulate``: logs in every format, their contents, their truth, and analytic checks."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from impplan_cli.api.errors import compute_errors
from impplan_cli.api.simulate import TOPICS, infer_format, simulate, write_log
from impplan_cli.core.simulation.registry import build
from impplan_cli.core.simulation.scenarios import SCENARIOS
from impplan_cli.errors import ConfigError, OutputExistsError
from impplan_cli.files.scenario_config import scenario_config
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.reader import open_log
from impplan_cli.naming import AXES
from impplan_cli.signals.load import load_tracking

QUIET = {"defaults": {"noise": {"enabled": False}}}
NAMES = {
    LogFormat.MCAP: "log.mcap",
    LogFormat.ROS1: "log.bag",
    LogFormat.ROS2_SQLITE3: "bag",
    LogFormat.ROS2_MCAP: "bag",
}


def raw(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    with open_log(path) as log:
        out: dict[str, list[tuple[int, bytes]]] = {t: [] for t in log.topics}
        for msg in log.messages():
            out[msg.topic].append((msg.t_ns, msg.data))
    return out


@pytest.mark.parametrize("fmt", list(LogFormat))
def test_every_format_holds_the_topics_and_the_truth(tmp_path: Path, fmt: LogFormat) -> None:
    path = tmp_path / NAMES[fmt]
    result = simulate("walk-rough", path, fmt=fmt, duration_s=2.0, compression=None)
    assert result.format is fmt
    assert result.samples == 801
    with open_log(path) as log:
        assert log.format is fmt
        topics = {name: (info.msgtype, info.count) for name, info in log.topics.items()}
        for role, (topic, msgtype) in TOPICS.items():
            count = {"truth": 1, "event": 0}.get(role, 801)
            if count:
                assert topics[topic] == (msgtype, count)
        stamps = [m.t_ns for m in log.messages(["/odom"])]
        first = next(iter(log.messages(["/odom"])))
        odom = log.decode("/odom", first.data)
        truth_msg = next(iter(log.messages(["/impplan_truth"])))
        truth = json.loads(log.decode("/impplan_truth", truth_msg.data).data)
        metadata = log.metadata
    assert np.array_equal(np.diff(stamps), np.full(800, 2_500_000))
    assert stamps[0] == 1_700_000_000_000_000_000 == truth_msg.t_ns
    assert odom.header.frame_id == "odom"
    assert odom.child_frame_id == "base_link"
    assert odom.header.stamp.sec == 1_700_000_000
    assert truth == result.truth
    assert truth["scenario"] == "walk-rough"
    assert truth["d_intrinsic"][:3] == [50.4885, 64.4859, 75.6533]
    if fmt is LogFormat.MCAP:
        assert json.loads(metadata["impplan_truth"]["json"]) == truth
    elif fmt is not LogFormat.ROS1:
        meta = yaml.safe_load((path / "metadata.yaml").read_text())
        custom = meta["rosbag2_bagfile_information"]["custom_data"]
        assert json.loads(custom["impplan_truth.json"]) == truth


@pytest.mark.parametrize("name", SCENARIOS)
def test_truth_equals_what_impplan_errors_extracts(tmp_path: Path, name: str) -> None:
    path = tmp_path / f"{name}.mcap"
    duration = 20.0 if name == "push" else 8.0
    result = simulate(name, path, overrides=QUIET, duration_s=duration)
    errors = compute_errors(path)
    assert errors.maxima.samples == result.samples
    assert np.allclose(errors.x0_max, result.truth["x0_max"], rtol=1e-9, atol=1e-12)
    assert np.allclose(errors.xdot0_max, result.truth["xdot0_max"], rtol=1e-9, atol=1e-12)


def test_logged_error_of_the_critically_damped_release_is_eq6(tmp_path: Path) -> None:
    m, k = 30.0, 1000.0
    d = 2 * math.sqrt(k * m)
    over = {
        **QUIET,
        "identify": {
            "stiffness": [k],
            "repetitions": 1,
            "displacements": {"x": [0.035], "y": [0.02], "z": [0.15]},
            "robot": {"d_intrinsic": [d, d, d, 0, 0, 0]},
        },
    }
    path = tmp_path / "identify.bag"
    simulate("identify", path, overrides=over)
    data = load_tracking(path)
    starts = [e for e in data.events if e.data and e.data.get("event") == "trial_start"]
    ends = [e for e in data.events if e.data and e.data.get("event") == "trial_end"]
    assert [e.data["axis"] for e in starts if e.data] == ["x", "y", "z"]
    for start, end in zip(starts, ends, strict=True):
        assert start.data is not None
        axis = AXES.index(start.data["axis"])
        x0 = start.data["x0"]
        inside = (data.t >= start.t - 1e-9) & (data.t <= end.t + 1e-9)
        t = data.t[inside] - start.t
        expect = (x0 + x0 * d / (2 * m) * t) * np.exp(-d * t / (2 * m))
        assert np.max(np.abs(data.x[inside, axis] - expect)) < 1e-9
        xdot = (-x0 * d * d / (4 * m * m) * t) * np.exp(-d * t / (2 * m))
        assert np.max(np.abs(data.xdot[inside, axis] - xdot)) < 1e-9


def test_logged_identification_trials_are_the_underdamped_free_response(tmp_path: Path) -> None:
    over = {**QUIET, "identify": {"repetitions": 1, "free_s": 2.0}}
    path = tmp_path / "identify"
    simulate("identify", path, overrides=over, duration_s=30.0)
    data = load_tracking(path)
    assert data.truth is not None
    m = np.array(data.truth["m"])
    d_int = np.array(data.truth["d_intrinsic"])
    assert data.gains is not None
    starts = [e for e in data.events if e.data and e.data.get("event") == "trial_start"]
    assert len(starts) == 10
    for start in starts:
        assert start.data is not None
        axis, k, x0 = AXES.index(start.data["axis"]), start.data["k"], start.data["x0"]
        gains = data.gains.hold(np.array([start.t]))[0]
        assert gains[axis] == k
        assert gains[6:9].tolist() == [0.0, 0.0, 0.0]
        inside = (data.t >= start.t - 1e-9) & (data.t <= start.t + 2.0 + 1e-9)
        t = data.t[inside] - start.t
        a = d_int[axis] / (2 * m[axis])
        w = math.sqrt(k / m[axis] - a * a)
        expect = np.exp(-a * t) * (x0 * np.cos(w * t) + a * x0 / w * np.sin(w * t))
        assert np.max(np.abs(data.x[inside, axis] - expect)) < 1e-9


def test_events_and_schedules_are_in_the_log(tmp_path: Path) -> None:
    path = tmp_path / "bounds.mcap"
    schedule = [
        {"t_s": 0.0, "b": [0.06, 0.055, 0.05, 0.5, 0.5, 0.5]},
        {"t_s": 1.5, "b": [0.02, 0.02, 0.02, *[math.pi / 6] * 3]},
    ]
    simulate(
        "bound-change", path, duration_s=3.0, overrides={"bound-change": {"schedule": schedule}}
    )
    data = load_tracking(path)
    bounds = [(round(e.t, 6), e.data) for e in data.events]
    assert [t for t, _ in bounds] == [0.0, 1.5]
    assert bounds[1][1] == {"event": "bounds", "b": [0.02, 0.02, 0.02, *[math.pi / 6] * 3]}
    crawl = tmp_path / "crawl.mcap"
    simulate(
        "crawl", crawl, duration_s=4.0, overrides={"crawl": {"walking_s": 1.0, "transition_s": 2.0}}
    )
    data = load_tracking(crawl)
    assert [e.data for e in data.events] == [
        {"event": "phase", "name": n} for n in ("walking", "transition", "crawling")
    ]
    assert data.inertia is not None
    assert data.inertia.values[0].tolist() == [30.0, 30.0, 30.0, 0.6, 1.6, 1.8]
    assert data.inertia.values[-1].tolist() == pytest.approx([45.0, 34.0, 27.0, 0.5, 2.1, 2.2])


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.ROS1, LogFormat.ROS2_SQLITE3])
def test_bulk_and_library_serialisation_write_the_same_messages(
    tmp_path: Path, fmt: LogFormat
) -> None:
    data = build("identify", scenario_config("identify", duration_s=5.0))
    fast, slow = tmp_path / f"fast{fmt.value}", tmp_path / f"slow{fmt.value}"
    write_log(data, fast, fmt, fast=True)
    write_log(data, slow, fmt, fast=False)
    assert raw(fast) == raw(slow)


def test_outputs_are_not_overwritten_without_force(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    path.write_bytes(b"keep")
    with pytest.raises(OutputExistsError):
        simulate("walk-rough", path, duration_s=1.0)
    assert path.read_bytes() == b"keep"
    truth = tmp_path / "t.json"
    truth.write_text("keep")
    with pytest.raises(OutputExistsError):
        simulate("walk-rough", tmp_path / "b.mcap", duration_s=1.0, truth_json=truth)
    assert not (tmp_path / "b.mcap").exists()
    result = simulate("walk-rough", path, duration_s=1.0, truth_json=truth, force=True)
    assert json.loads(truth.read_text()) == result.truth
    assert path.read_bytes()[:8] == b"\x89MCAP0\r\n"
    bag = tmp_path / "bag"
    simulate("walk-rough", bag, duration_s=1.0)
    with pytest.raises(OutputExistsError):
        simulate("walk-rough", bag, duration_s=1.0)
    simulate("walk-rough", bag, duration_s=2.0, force=True)
    with open_log(bag) as log:
        assert log.topics["/odom"].count == 801


def test_a_failed_run_leaves_nothing_behind(tmp_path: Path) -> None:
    with pytest.raises(ConfigError):
        simulate("walk-rough", tmp_path / "a.mcap", duration_s=-1.0)
    assert list(tmp_path.iterdir()) == []


def test_format_and_compression_checks() -> None:
    assert infer_format("a.mcap") is LogFormat.MCAP
    assert infer_format("a.bag") is LogFormat.ROS1
    assert infer_format("bagdir") is LogFormat.ROS2_SQLITE3
    assert infer_format("walk_2024.01.05") is LogFormat.ROS2_SQLITE3  # a dated folder
    with pytest.raises(ConfigError, match="a ROS 2 bag is a folder, and this names a file"):
        infer_format("c6.db3")
    for path, fmt in (("c6.db3", "ros2-sqlite3"), ("w.mcap", "ros2-mcap"), ("w.bag", "ros2-mcap")):
        with pytest.raises(ConfigError, match="a ROS 2 bag is a folder"):
            infer_format(path, fmt)
    assert infer_format("bagdir", "ros2-mcap") is LogFormat.ROS2_MCAP
    with pytest.raises(ConfigError, match="unknown log format"):
        infer_format("a", "hdf5")
    with pytest.raises(ConfigError, match="ros1 logs cannot be compressed with zstd"):
        simulate("walk-rough", "x.bag", compression="zstd")


def test_to_json_summarises_without_the_config(tmp_path: Path) -> None:
    result = simulate("push", tmp_path / "p.mcap", duration_s=20.0, seed=4)
    out: dict[str, Any] = result.to_json()
    json.dumps(out, allow_nan=False)
    assert out["seed"] == 4
    assert out["format"] == "mcap"
    assert "config" not in out["truth"]
    assert out["messages"]["/odom"] == 8001
    assert out["messages"]["/experiment/event"] == 6
    assert [c["label"] for c in out["truth"]["contacts"]] == [
        "low_impedance obstacle 1",
        "high_impedance obstacle 1",
    ]
