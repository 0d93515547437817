"""``impplan errors --start/--end`` on logs with unusable samples outside the window.

The oracle is the same log with those samples repaired: every number must be the same,
on the fast path and the library path, as long as the unusable samples lie beyond the
ones the window's interpolation and differences read.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.errors import compute_errors
from impplan_cli.errors import SignalError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.writers import LogWriter
from impplan_cli.signals import fastpath
from impplan_cli.signals.screen import MARGIN_STAMPS
from tests.logbuilder import trajectory

STEP = 2_500_000  # ns, 400 Hz
N = 200
START, END = 80, 120  # the window, in measured samples
NAMES = {LogFormat.MCAP: "w.mcap", LogFormat.ROS1: "w.bag", LogFormat.ROS2_SQLITE3: "w"}


def _write(path: Path, fmt: LogFormat, bad: dict[str, tuple[int, str]]) -> Path:
    """Measured and reference PoseStamped only (both twists derived); the reference is
    stamped half a period later (interpolated and slerped). ``bad``: stream -> (row, what)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    traj = trajectory(N, seed=5)
    streams = {
        "meas": (traj.t_ns, traj.p_meas.copy(), traj.q_meas.copy()),
        "ref": (traj.t_ns + STEP // 2, traj.p_ref.copy(), traj.q_ref.copy()),
    }
    for name, (row, what) in bad.items():
        _, p, q = streams[name]
        if what == "nan":
            p[row, 1] = np.nan
        else:
            q[row] = 0.0
    with LogWriter(path, fmt) as log:
        topics = {
            "meas": log.add_topic("/state/pose", "geometry_msgs/msg/PoseStamped"),
            "ref": log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped"),
        }
        for i in range(N):
            for name, (t_ns, p, q) in streams.items():
                t = int(t_ns[i])
                log.write(topics[name], t, log.pose_stamped(t, "odom", p[i], q[i]))
    return path


def _window() -> tuple[float, float]:
    return START * STEP / 1e9, END * STEP / 1e9


def _run(path: Path, library: bool, monkeypatch: pytest.MonkeyPatch) -> dict[str, object]:
    with monkeypatch.context() as m:
        if library:
            m.setattr(fastpath, "extract_fast", lambda *a, **k: {})
        start, end = _window()
        result = compute_errors(path, start_s=start, end_s=end)
    out = result.to_json()
    # the whole series, not only their maxima
    out["series"] = (result.data.x.tolist(), result.data.xdot.tolist())
    signals = out.pop("signals")
    out.pop("log")
    assert isinstance(signals, dict)
    out["skipped"] = {
        k: v.get("skipped_outside_window", 0) for k, v in signals.items() if isinstance(v, dict)
    }
    return out


@pytest.mark.parametrize("fmt", list(NAMES))
@pytest.mark.parametrize("library", [False, True], ids=["fast", "library"])
def test_unusable_samples_far_outside_the_window_change_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: LogFormat, library: bool
) -> None:
    clean = _run(_write(tmp_path / "clean" / NAMES[fmt], fmt, {}), library, monkeypatch)
    bad = {"meas": (10, "nan"), "ref": (180, "zero")}
    got = _run(_write(tmp_path / "bad" / NAMES[fmt], fmt, bad), library, monkeypatch)
    skipped = got.pop("skipped")
    clean.pop("skipped")
    assert got == clean
    assert {k: n for k, n in skipped.items() if n} == {"measured.pose": 1, "reference.pose": 1}
    # without a window the whole log is checked
    with pytest.raises(SignalError, match=r"NaN or inf in the measured\.pose signal"):
        compute_errors(tmp_path / "bad" / NAMES[fmt])


# Rows of a bad sample relative to the window's edges: inside, at the edge, in the
# margin and just beyond it. The measured pose's rows are the time base's samples; the
# reference's row i is stamped half a period after measured row i.
EDGES = [
    ("meas", START), ("meas", START - 1), ("meas", START - MARGIN_STAMPS),
    ("meas", START - MARGIN_STAMPS - 1), ("meas", END + MARGIN_STAMPS),
    ("meas", END + MARGIN_STAMPS + 1), ("ref", START - 1), ("ref", START - MARGIN_STAMPS),
    ("ref", START - MARGIN_STAMPS - 1), ("ref", END - 1), ("ref", END),
    ("ref", END + MARGIN_STAMPS - 1), ("ref", END + MARGIN_STAMPS),
]  # fmt: skip


@pytest.mark.parametrize(("stream", "row"), EDGES)
@pytest.mark.parametrize("what", ["nan", "zero"])
def test_a_bad_sample_near_the_window_is_refused_or_changes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, stream: str, row: int, what: str
) -> None:
    """Refused exactly when it is among the checked samples; else the clean log's numbers."""
    fmt = LogFormat.MCAP
    clean = _run(_write(tmp_path / "clean.mcap", fmt, {}), False, monkeypatch)
    clean.pop("skipped")
    path = _write(tmp_path / "bad.mcap", fmt, {stream: (row, what)})
    # checked: MARGIN_STAMPS stamps beyond the first and last inside the window; the
    # reference's row i is stamped at i + 1/2, so its last one inside is END - 1
    first = START - MARGIN_STAMPS
    last = END + MARGIN_STAMPS - (1 if stream == "ref" else 0)
    checked = first <= row <= last
    for library in (False, True):
        if checked:
            with pytest.raises(SignalError, match=r"(measured|reference)\.pose"):
                _run(path, library, monkeypatch)
        else:
            got = _run(path, library, monkeypatch)
            got.pop("skipped")
            assert got == clean


def test_command_line_notes_the_skipped_samples(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from impplan_cli.cli import main

    path = _write(tmp_path / "bad.mcap", LogFormat.MCAP, {"meas": (10, "nan")})
    start, end = _window()

    def run(*args: str) -> tuple[object, str, str]:
        with pytest.raises(SystemExit) as exc:
            main(["errors", str(path), *args])
        out = capsys.readouterr()
        return exc.value.code, out.out, out.err

    code, out, err = run()
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1
    assert "NaN or inf in the measured.pose signal" in err
    assert "--start/--end" in err
    code, out, err = run("--start", str(start), "--end", str(end))
    assert code == 0
    assert "skipped in measured.pose: 1 samples" in " ".join(err.split())
    code, out, _ = run("--start", str(start), "--end", str(end), "--json")
    assert code == 0
    signals = json.loads(out)["signals"]
    assert signals["measured.pose"]["skipped_outside_window"] == 1
    assert "skipped_outside_window" not in signals["reference.pose"]


@pytest.mark.parametrize("library", [False, True], ids=["fast", "library"])
def test_held_signals_count_their_skipped_samples_alike(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, library: bool
) -> None:
    """Gains read by hold (runs of equal values kept once on the fast path) with a run of NaN
    far outside the window: the same values in the window and the same count either way."""
    from impplan_cli.signals.load import load_tracking

    path = _write(tmp_path / "g.mcap", LogFormat.MCAP, {})
    with LogWriter(tmp_path / "gains.mcap", LogFormat.MCAP) as log:
        topics = {
            "/state/pose": log.add_topic("/state/pose", "geometry_msgs/msg/PoseStamped"),
            "/base_ref/pose": log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped"),
            "/impedance/gains": log.add_topic("/impedance/gains", "std_msgs/msg/Float64MultiArray"),
        }
        from impplan_cli.logs.reader import open_log

        with open_log(path) as src:
            for msg in src.messages(["/state/pose", "/base_ref/pose"]):
                log.write_raw(topics[msg.topic], msg.t_ns, msg.data)
        t0 = int(trajectory(N, seed=5).t_ns[0])
        for i in range(N):
            gains = np.full(12, 100.0 + i // 10)
            if 10 <= i < 30:
                gains[:] = np.nan
            log.write(topics["/impedance/gains"], t0 + i * STEP, log.float64_array(gains))
    with monkeypatch.context() as m:
        if library:
            m.setattr(fastpath, "extract_fast", lambda *a, **k: {})
        start, end = _window()
        data = load_tracking(
            tmp_path / "gains.mcap", start_s=start, end_s=end, extras=("gains",), held=("gains",)
        )
    assert data.source["gains"]["skipped_outside_window"] == 20
    assert data.gains is not None
    np.testing.assert_array_equal(
        data.gains.hold(data.t)[:, 0], 100.0 + np.arange(START, END + 1) // 10
    )
