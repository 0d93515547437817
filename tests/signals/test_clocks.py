"""Signals on two clocks: header stamps beside receive times, and header stamps on a
simulation's clock. The notes are the same on the fast and the library path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.errors import compute_errors
from impplan_cli.errors import SignalError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.writers import LogWriter
from impplan_cli.signals import fastpath
from impplan_cli.signals.profile import Profile
from tests.clirun import run_cli as run
from tests.logbuilder import trajectory

LATENCY_NS = 50_000_000


@pytest.fixture(params=["fast", "library"])
def path_kind(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    if request.param == "library":
        monkeypatch.setattr(fastpath, "extract_fast", lambda *args, **kwargs: {})
    return str(request.param)


def write(path: Path, *, meas_offset: int, ref_offset: int | None, zero_at: int = -1) -> Path:
    """Measured and reference PoseStamped; their stamps are the receive time plus an offset
    (ns), or zero for ``None`` (and the measured pose's ``zero_at``-th)."""
    traj = trajectory(800)
    with LogWriter(path, LogFormat.MCAP) as log:
        meas = log.add_topic("/state/pose", "geometry_msgs/msg/PoseStamped")
        ref = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        for i, t in enumerate(traj.t_ns.tolist()):
            m_stamp = 0 if i == zero_at else t + meas_offset
            log.write(meas, t, log.pose_stamped(m_stamp, "odom", traj.p_meas[i], traj.q_meas[i]))
            stamp = 0 if ref_offset is None else t + ref_offset
            log.write(ref, t, log.pose_stamped(stamp, "odom", traj.p_ref[i], traj.q_ref[i]))
    return path


def test_stamps_beside_receive_times_are_noted(tmp_path: Path, path_kind: str) -> None:
    log = write(tmp_path / "mixed.mcap", meas_offset=-LATENCY_NS, ref_offset=None)
    result = compute_errors(log)
    (note,) = [w for w in result.warnings if "receive times" in w]
    assert note.startswith(
        "reference.pose on /base_ref/pose takes the receive times (all of its samples have no "
        "header stamp), while measured.pose on /state/pose takes header stamps 0.05 s before them"
    )
    assert "that latency shows as tracking error (use --time log" in note
    assert result.to_json()["signals"]["clock"] == [note]
    # On receive times only, the note goes, and the errors are the trajectory's own.
    on_receive = compute_errors(log, profile=Profile(time="log"))
    assert not [w for w in on_receive.warnings if "receive times" in w]
    same = compute_errors(write(tmp_path / "same.mcap", meas_offset=0, ref_offset=0))
    assert np.array_equal(on_receive.x0_max, same.x0_max)
    assert not [w for w in same.warnings if "receive times" in w]
    assert "clock" not in same.to_json()["signals"]


def test_both_stamped_a_latency_apart_is_not_noted(tmp_path: Path, path_kind: str) -> None:
    log = write(tmp_path / "both.mcap", meas_offset=-LATENCY_NS, ref_offset=-LATENCY_NS)
    assert not [w for w in compute_errors(log).warnings if "clock" in w or "receive" in w]


def test_a_simulation_clock(tmp_path: Path, path_kind: str) -> None:
    sim = -1_700_000_000_000_000_000 + 100_000_000_000  # stamps near 100 s
    log = write(tmp_path / "sim.mcap", meas_offset=sim, ref_offset=sim)
    (note,) = [w for w in compute_errors(log).warnings if "simulation clock" in w]
    assert "the header stamps of measured.pose on /state/pose are 1699999900 s before" in note
    with pytest.raises(SignalError, match="the tracking signals are on two clocks"):
        compute_errors(write(tmp_path / "simmixed.mcap", meas_offset=sim, ref_offset=None))


def test_time_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    log = write(tmp_path / "mixed.mcap", meas_offset=-LATENCY_NS, ref_offset=None)
    code, out, err = run(["errors", str(log), "--json"], capsys)
    assert code == 0
    assert json.loads(out)["signals"]["time"] == "header"
    code, out, err = run(["errors", str(log), "--time", "log", "--json"], capsys)
    assert code == 0, err
    js = json.loads(out)
    assert js["signals"]["time"] == "log"
    assert "clock" not in js["signals"]
    # --time overrides a profile's time, and keeps its entries.
    profile = tmp_path / "p.yaml"
    profile.write_text("measured:\n  pose: {topic: /state/pose}\ntime: header\n")
    code, out, err = run(
        ["errors", str(log), "--profile", str(profile), "--time", "log", "--json"], capsys
    )
    assert code == 0, err
    js = json.loads(out)
    assert js["signals"]["time"] == "log"
    assert js["signals"]["measured.pose"]["derived"] == "profile"
    code, _, err = run(["errors", str(log), "--time", "wall"], capsys)
    assert code == 2
    assert "'wall' is not one of 'header', 'log'" in err


def test_one_message_without_a_stamp_is_named_as_the_cause(tmp_path: Path, path_kind: str) -> None:
    log = write(
        tmp_path / "zero.mcap", meas_offset=-LATENCY_NS, ref_offset=-LATENCY_NS, zero_at=100
    )
    with pytest.raises(SignalError) as err:
        compute_errors(log)
    text = str(err.value)
    assert "timestamps go backwards on /state/pose (1 of its messages have no header stamp" in text
    assert "t = 0.250000 s then 0.202500 s" in text  # s from the log's first message
    assert "--time log" in text


def test_a_few_messages_without_a_stamp_do_not_change_a_signals_clock(
    tmp_path: Path, path_kind: str
) -> None:
    log = write(tmp_path / "one.mcap", meas_offset=-2_000_000, ref_offset=-2_000_000, zero_at=7)
    assert not [w for w in compute_errors(log).warnings if "receive times" in w]
