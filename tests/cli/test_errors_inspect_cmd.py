"""``impplan inspect`` and ``impplan errors`` as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from impplan_cli.cli import cli
from impplan_cli.logs.formats import LogFormat
from tests.clirun import run_cli as run_main
from tests.logbuilder import trajectory, write_walk_log


@pytest.fixture
def walk_log(tmp_path: Path) -> Path:
    return write_walk_log(tmp_path / "walk.mcap", trajectory(400), LogFormat.MCAP)


def test_errors_json(walk_log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_main(["errors", str(walk_log), "--json"], capsys)
    assert code == 0
    js = json.loads(out)
    traj = trajectory(400)
    assert js["axes"] == ["x", "y", "z", "roll", "pitch", "yaw"]
    assert js["x0_max"]["yaw"] == pytest.approx(np.abs(traj.x[:, 5]).max(), abs=1e-12)
    assert js["xdot0_max"]["x"] == pytest.approx(np.abs(traj.xdot[:, 0]).max(), abs=1e-12)
    assert set(js["t_peak"]) == {"x0_max", "xdot0_max"}
    assert js["samples"] == 400
    assert js["window"][0] == 0.0
    assert js["signals"]["measured.pose"]["topic"] == "/odom"


def test_errors_output_file(
    walk_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_file = tmp_path / "errors.json"
    code, printed, _ = run_main(["errors", str(walk_log), "--json"], capsys)
    assert code == 0
    code, table, err = run_main(["errors", str(walk_log), "-o", str(out_file)], capsys)
    assert code == 0
    assert "x0_max" in table
    assert f"result written to {out_file}" in err
    assert json.loads(out_file.read_text()) == json.loads(printed)
    before = out_file.read_bytes()
    code, _, err = run_main(["errors", str(walk_log), "-o", str(out_file)], capsys)
    assert code == 2
    assert "exists" in err
    assert out_file.read_bytes() == before
    code, _, err = run_main(["errors", str(walk_log), "-o", str(walk_log), "--force"], capsys)
    assert code == 2
    assert walk_log.stat().st_size > 0
    code, _, err = run_main(
        ["errors", str(walk_log), "-o", str(out_file), "--plot", str(out_file) + "/x.png"], capsys
    )
    assert code == 2
    assert "overlap" in err


@pytest.mark.slow
def test_errors_table_and_plot(walk_log: Path, tmp_path: Path) -> None:
    plot = tmp_path / "errors.png"
    result = CliRunner().invoke(cli, ["errors", str(walk_log), "--plot", str(plot)])
    assert result.exit_code == 0, result.output
    assert "x0_max" in result.output
    assert "pitch" in result.output
    assert plot.stat().st_size > 10_000
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # An existing output is not overwritten without --force, and nothing else is written.
    before = plot.stat().st_mtime_ns
    again = CliRunner().invoke(cli, ["errors", str(walk_log), "--plot", str(plot)])
    assert again.exit_code != 0
    assert plot.stat().st_mtime_ns == before
    forced = CliRunner().invoke(cli, ["errors", str(walk_log), "--plot", str(plot), "--force"])
    assert forced.exit_code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["errors.png", "walk.mcap"]


def test_errors_window_and_percentile(walk_log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_main(
        [
            "errors",
            str(walk_log),
            "--start",
            "0.25",
            "--end",
            "0.5",
            "--percentile",
            "90",
            "--json",
        ],
        capsys,
    )
    assert code == 0
    js = json.loads(out)
    traj = trajectory(400)
    t = np.arange(400) / 400
    sel = (t >= 0.25) & (t <= 0.5)
    assert js["samples"] == int(sel.sum())
    expected = np.percentile(np.abs(traj.x[sel, 1]), 90)
    assert js["x0_max"]["y"] == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["errors", "/no/such/log.mcap"], "no such file or directory"),
        (["errors", "{readme}"], "not a log impplan reads"),
        (["errors", "{log}", "--start", "100", "--end", "200"], "empty window"),
        (["errors", "{log}", "--percentile", "0"], "--percentile must be in"),
        (["errors", "{log}", "--signal", "measured.pose=/absent"], "topic not in log (/absent)"),
        (["errors", "{log}", "--profile", "{missing}"], "no such file"),
        (["inspect", "{empty}"], "log has no messages"),
    ],
)
def test_bad_input_is_one_line_exit_2(
    args: list[str],
    message: str,
    walk_log: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from impplan_cli.logs.writers import LogWriter

    readme = tmp_path / "README.md"
    readme.write_text("# not a log\n")
    empty = tmp_path / "empty.mcap"
    with LogWriter(empty, LogFormat.MCAP) as w:
        w.add_topic("/odom", "nav_msgs/msg/Odometry")
    subs = {
        "{log}": str(walk_log),
        "{readme}": str(readme),
        "{empty}": str(empty),
        "{missing}": str(tmp_path / "nope.yaml"),
    }
    code, out, err = run_main([subs.get(a, a) for a in args], capsys)
    assert code == 2
    assert err.count("\n") == 1, err
    assert err.startswith("Error: ")
    assert message in err
    assert "Traceback" not in err
    assert out == ""


def test_debug_shows_traceback(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_main(["--debug", "errors", "/no/such/log.mcap"], capsys)
    assert code == 2
    assert "Traceback" in err
    assert err.strip().endswith("check the path")


def test_inspect_table_and_json(walk_log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = CliRunner().invoke(cli, ["inspect", str(walk_log)])
    assert result.exit_code == 0
    for word in ("/odom", "nav_msgs/Odometry", "400.0", "measured.pose", "reference.twist"):
        assert word in result.output
    detected = result.output.split("signals detected without a profile:")[1].splitlines()
    assert "  measured.pose    /odom" in detected
    assert "  measured.twist   /odom (body frame)" in detected
    assert "  reference.pose   /base_ref/pose" in detected
    code, out, _ = run_main(["inspect", str(walk_log), "--json"], capsys)
    assert code == 0
    js = json.loads(out)
    assert js["format"] == "mcap"
    assert js["message_count"] == 400 * 3 + 4
    assert {t["name"] for t in js["topics"]} == {
        "/odom",
        "/base_ref/pose",
        "/base_ref/twist",
        "/diagnostics_text",
    }
    assert js["detected_profile"]["measured.twist"]["frame"] == "body"


def test_every_command_has_help_with_an_example() -> None:
    from impplan_cli.cli import COMMANDS, LazyGroup

    group = cli
    assert isinstance(group, LazyGroup)
    for name in group.list_commands(None):  # type: ignore[arg-type]
        assert name in COMMANDS
        result = CliRunner().invoke(cli, [name, "--help"])
        assert result.exit_code == 0, name
        assert "Example:" in result.output, name


@pytest.mark.parametrize("which", ["built", "sample"])
def test_errors_do_not_load_the_compiled_loops(which: str, walk_log: Path) -> None:
    """Importing numba and loading a first loop would add ~0.9 s to `impplan errors`, and
    Dask's distributed ~0.8 s: one log is read in this process, with neither."""
    log = walk_log if which == "built" else Path("sample_logs/walk-rough.mcap")  # body twist
    code = (
        "import sys; from impplan_cli.cli import main;"
        f"sys.argv = ['impplan', 'errors', {str(log)!r}, '--json'];"
        "exec('try:\\n main()\\nexcept SystemExit as e:\\n assert not e.code, e.code');"
        "print('numba' in sys.modules, 'distributed' in sys.modules, file=sys.stderr)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stderr.strip().splitlines()[-1] == "False False"


def test_repeated_stamps_that_differ_are_noted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from impplan_cli.logs.writers import LogWriter

    traj = trajectory(100, seed=4)
    path = tmp_path / "twice.mcap"
    with LogWriter(path, LogFormat.MCAP) as log:
        meas = log.add_topic("/state/pose", "geometry_msgs/msg/PoseStamped")
        ref = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        for i in range(100):
            t = int(traj.t_ns[i])
            log.write(meas, t, log.pose_stamped(t, "odom", traj.p_meas[i], traj.q_meas[i]))
            if i in (30, 60):  # a second, different measurement for the same instant
                shifted = traj.p_meas[i] + 0.01
                log.write(meas, t, log.pose_stamped(t, "odom", shifted, traj.q_meas[i]))
            log.write(ref, t, log.pose_stamped(t, "odom", traj.p_ref[i], traj.q_ref[i]))
    code, out, err = run_main(["errors", str(path), "--json"], capsys)
    assert code == 0, err
    js = json.loads(out)
    assert js["signals"]["measured.pose"]["repeated_stamps"] == 2
    text = (
        "repeated stamps in measured.pose: 2 samples share their stamp with the next one and "
        "differ from it; the last of each was used"
    )
    assert js["warnings"][-1] == text  # after the short window's
    code, _, err = run_main(["errors", str(path)], capsys)
    assert code == 0
    assert [line for line in err.splitlines() if "repeated" in line] == [f"warning: {text}"]
    # plan passes the warning on from the walking log.
    schedule = tmp_path / "s.json"
    code, _, err = run_main(
        [
            "plan",
            "--walk-log",
            str(path),
            "--inertia",
            "30,30,30,1,1,1",
            "--b",
            "0.1,0.1,0.1,0.5,0.5,0.5",
            "-o",
            str(schedule),
        ],
        capsys,
    )
    assert code == 0, err
    assert f"warning on x0_max/xdot0_max: {text}" in err
    assert text in json.loads(schedule.read_text())["inputs"]["disturbance"]["warnings"]
