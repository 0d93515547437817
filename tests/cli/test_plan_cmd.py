"""``impplan plan`` end to end: options, outputs, logs as inputs, bad inputs exit 2."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from impplan_cli.cli import cli, main
from impplan_cli.files.schedule_read import read_schedule
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.reader import open_log
from impplan_cli.logs.writers import LogWriter
from impplan_cli.naming import AXES
from tests.logbuilder import trajectory

X0 = "0.0218,0.0160,0.0057,0.0192,0.0097,0.0301"
XDOT0 = "0.1729,0.1240,0.0635,0.4331,0.2396,0.1633"
B = "0.04,0.04,0.04,0.5235987755982988,0.5235987755982988,0.5235987755982988"
M = "30,30,30,1.2,2.5,2.8"
PAPER = ["--x0-max", X0, "--xdot0-max", XDOT0]


def run(args: list[str]) -> dict[str, object]:
    result = CliRunner().invoke(cli, ["plan", *args, "--json"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)  # type: ignore[no-any-return]


def test_help_has_an_example() -> None:
    result = CliRunner().invoke(cli, ["plan", "--help"])
    assert result.exit_code == 0
    assert "Example: impplan plan" in result.output
    for option in ("--errors", "--walk-log", "--inertia-log", "--bounds", "--limits", "--zeta"):
        assert option in result.output


def test_paper_numbers_constant_gains(tmp_path: Path) -> None:
    doc = run([*PAPER, "--inertia", M, "--b", B])
    x = doc["axes"]["x"]  # type: ignore[index]
    assert x["d"] == [230.0, 230.0]
    assert x["d_star"]["linear"][0] == pytest.approx(209.69, abs=0.005)
    assert x["d_star"]["exact"][0] == pytest.approx(167.23, abs=0.005)
    assert x["limits"] == {"l_d": 1.0}
    assert doc["samples"] == 1
    assert doc["constant"] is True
    assert doc["feasible"] is True
    lin = run([*PAPER, "--inertia", M, "--b", B, "--constraint", "linear"])
    assert lin["constraint"] == "linear"
    held = run([*PAPER, "--inertia", M, "--b", B, "--duration", "1"])
    assert held["samples"] == 401
    assert held["constant"] is True


def test_table_output_and_files(tmp_path: Path) -> None:
    out, plot, params = tmp_path / "s.csv", tmp_path / "p.png", tmp_path / "gains.yaml"
    args = ["plan", *PAPER, "--inertia", M, "--b", B, "-o", str(out)]
    result = CliRunner().invoke(cli, [*args, "--plot", str(plot), "--ros-params", str(params)])
    assert result.exit_code == 0, result.output
    assert "exact constraint" in result.stdout
    assert "d* linear" in result.stdout
    assert read_schedule(out).d[0, 0] == 230.0
    assert plot.stat().st_size > 10_000
    assert "ros__parameters" in params.read_text()
    again = CliRunner().invoke(cli, args)
    assert again.exit_code != 0  # exists, no --force
    assert CliRunner().invoke(cli, [*args, "--force"]).exit_code == 0


def test_bounds_table_with_duration(tmp_path: Path) -> None:
    table = tmp_path / "bounds.yaml"
    table.write_text(
        "- {t: 0, b: [0.06, 0.055, 0.05, 0.5236, 0.5236, 0.5236]}\n"
        "- {t: 1, b: [0.025, 0.04, 0.04, 0.5236, 0.5236, 0.5236]}\n"
        "- {t: 2, b: [0.06, 0.055, 0.05, 0.5236, 0.5236, 0.5236]}\n"
    )
    out = tmp_path / "s.json"
    doc = run([*PAPER, "--inertia", M, "--bounds", str(table), "--duration", "3", "-o", str(out)])
    assert doc["samples"] == 1201
    sched = read_schedule(out)
    assert sched.t[-1] == pytest.approx(3.0)
    x = doc["axes"]["x"]  # type: ignore[index]
    assert x["limits"]["rate"] > 0  # the decrease at t = 2 s is slowed down
    i = int(np.searchsorted(sched.t, 1.5))
    assert sched.d[i, 0] > 230.0


def test_errors_and_identified_files(tmp_path: Path) -> None:
    errors = tmp_path / "errors.json"
    errors.write_text(
        json.dumps(
            {
                "x0_max": [float(v) for v in X0.split(",")],
                "xdot0_max": [float(v) for v in XDOT0.split(",")],
            }
        )
    )
    ident = tmp_path / "identify.json"
    ident.write_text(json.dumps({"axes": {"x": {"d_intrinsic": 50.4885, "m": 30.0}}}))
    out = tmp_path / "s.json"
    doc = run(
        [
            *("--errors", str(errors), "--inertia", M, "--b", B),
            "--identified",
            str(ident),
            "-o",
            str(out),
        ]
    )
    x = doc["axes"]["x"]  # type: ignore[index]
    assert x["d"][0] == pytest.approx(230.0 - 50.4885)
    assert x["d_total"][0] == 230.0
    saved = json.loads(out.read_text())
    assert saved["axes"]["x"]["d_total"] == [230.0]
    assert saved["d_intrinsic"]["x"] == 50.4885


def test_zeta_and_limits_file(tmp_path: Path) -> None:
    limits = tmp_path / "limits.yaml"
    limits.write_text("l_d: [0, 0, 0, 0, 0, 0]\nl_k: [0, 0, 0, 0, 0, 0]\n")
    doc = run([*PAPER, "--inertia", M, "--b", B, "--limits", str(limits), "--zeta", "0.7"])
    x = doc["axes"]["x"]  # type: ignore[index]
    assert x["limits"] == {"none": 1.0}
    d = x["d"][0]
    assert x["k"][0] == pytest.approx(d * d / (4 * 30 * 0.49))
    assert x["peak_over_b_max"] == pytest.approx(1.0, rel=1e-9)


def write_robot_log(path: Path, *, seconds: float = 4.0, rate: float = 100.0) -> Path:
    """A walking log with an inertia signal and bounds events (the simulator's topics)."""
    traj = trajectory(int(seconds * rate), rate_hz=rate, seed=7)
    from scipy.spatial.transform import Rotation

    with LogWriter(path, LogFormat.MCAP) as log:
        odom = log.add_topic("/odom", "nav_msgs/msg/Odometry")
        rpose = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        rtwist = log.add_topic("/base_ref/twist", "geometry_msgs/msg/TwistStamped")
        inertia = log.add_topic("/impedance/inertia", "std_msgs/msg/Float64MultiArray")
        event = log.add_topic("/experiment/event", "std_msgs/msg/String")
        rot = Rotation.from_quat(traj.q_meas)
        v_body = rot.apply(traj.v_meas, inverse=True)
        w_body = rot.apply(traj.w_meas, inverse=True)
        t0 = int(traj.t_ns[0])
        for i, t in enumerate(traj.t_ns.tolist()):
            p, q = traj.p_meas[i], traj.q_meas[i]
            log.write(odom, t, log.odometry(t, "odom", "base", p, q, v_body[i], w_body[i]))
            log.write(rpose, t, log.pose_stamped(t, "odom", traj.p_ref[i], traj.q_ref[i]))
            log.write(rtwist, t, log.twist_stamped(t, "odom", traj.v_ref[i], traj.w_ref[i]))
            s = (t - t0) / 1e9
            m = [30 + 3 * math.sin(s), 30.0, 30.0, 1.2, 2.5, 2.8]
            log.write(inertia, t, log.float64_array(m))
            if i in (0, len(traj.t_ns) // 2):
                b = [0.04] * 3 + [0.5236] * 3 if i == 0 else [0.025] * 3 + [0.5236] * 3
                log.write(event, t, log.string(json.dumps({"event": "bounds", "b": b})))
    return path


def test_logs_as_inputs(tmp_path: Path) -> None:
    log = write_robot_log(tmp_path / "robot.mcap")
    out = tmp_path / "s.mcap"
    doc = run(["--walk-log", str(log), "--inertia-log", str(log), "-o", str(out)])
    assert doc["samples"] == 1 + round((4.0 - 0.01) / 0.0025)
    inputs = doc["inputs"]
    assert inputs["bounds"]["events"] == str(log)  # type: ignore[index]
    assert len(inputs["bounds"]["table"]) == 2  # type: ignore[index]
    assert inputs["disturbance"] == {  # type: ignore[index]
        "walk_log": str(log),
        "frame": "world",
        "window": [0.0, 3.99],
        "warnings": [],
    }
    x = doc["axes"]["x"]  # type: ignore[index]
    assert x["d"][1] > x["d"][0]
    with open_log(out) as sched_log, open_log(log) as src:
        first = next(iter(sched_log.messages(["/impedance/gains"])))
        assert first.t_ns == src.start_ns
    # The bounds given as a log, and a schedule shorter than the log.
    doc = run(
        ["--walk-log", str(log), "--inertia-log", str(log), "--bounds", str(log), "--duration", "2"]
    )
    assert doc["samples"] == 801


def bad_case(tmp_path: Path, name: str) -> list[str]:
    log = tmp_path / "robot.mcap"
    table = tmp_path / "bounds.yaml"
    cases: dict[str, list[str]] = {
        "b<=0": [*PAPER, "--inertia", M, "--b", "0.04,0.04,0.04,0.5,0.5,0"],
        "m<=0": [*PAPER, "--inertia", "30,30,-30,1,1,1", "--b", B],
        "l>u": [*PAPER, "--inertia", M, "--b", B, "--limits", str(tmp_path / "lim.yaml")],
        "ts<=0": [*PAPER, "--inertia", M, "--b", B, "--ts", "0"],
        "order": [*PAPER, "--inertia", M, "--bounds", str(table), "--duration", "3"],
        "longer": ["--walk-log", str(log), "--inertia-log", str(log), "--duration", "60"],
        "five": [*PAPER, "--inertia", "30,30,30,1,1", "--b", B],
        "five-b": [*PAPER, "--inertia", M, "--b", "0.04,0.04,0.04,0.5,0.5"],
        "no-b": [*PAPER, "--inertia", M],
        "format": [*PAPER, "--inertia", M, "--b", B, "-o", str(tmp_path / "s.txt")],
        "length": [*PAPER, "--inertia", M, "--bounds", str(tmp_path / "ok.yaml")],
        "no-disturbance": ["--inertia", M, "--b", B],
        "ros-varying": [
            *PAPER,
            "--inertia-log",
            str(log),
            "--ros-params",
            str(tmp_path / "r.yaml"),
        ],
    }
    return ["plan", *cases[name]]


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("b<=0", "b must be > 0"),
        ("m<=0", "m must be > 0"),
        ("l>u", "l_d > u_d on axis x"),
        ("ts<=0", "--ts must be > 0"),
        ("order", "bounds rows out of time order"),
        ("longer", "longer than the inertia log"),
        ("five", "--inertia needs 6 values, got 5"),
        ("five-b", "--b needs 6 values, got 5"),
        ("no-b", "no bounds given"),
        ("format", "unknown schedule format"),
        ("length", "nothing sets the schedule's length"),
        ("no-disturbance", "no disturbances given"),
        ("ros-varying", "needs constant gains"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, message: str
) -> None:
    write_robot_log(tmp_path / "robot.mcap", seconds=1.0)
    (tmp_path / "lim.yaml").write_text("l_d: [500, 230, 230, 19, 36, 38]\n")
    (tmp_path / "bounds.yaml").write_text(
        "- {t: 2, b: [1, 1, 1, 1, 1, 1]}\n- {t: 1, b: [1, 1, 1, 1, 1, 1]}\n"
    )
    (tmp_path / "ok.yaml").write_text(
        "- {t: 0, b: [1, 1, 1, 1, 1, 1]}\n- {t: 1, b: [0.5, 1, 1, 1, 1, 1]}\n"
    )
    with pytest.raises(SystemExit) as exc:
        main(bad_case(tmp_path, name))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("Error: ")
    assert message in lines[0]


def test_large_text_schedule_suggests_npz(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import impplan_cli.cli.plan_cmd as plan_cmd

    args = ["plan", *PAPER, "--inertia", M, "--b", B, "--duration", "2"]
    small = CliRunner().invoke(cli, [*args, "-o", str(tmp_path / "small.json")])
    assert small.exit_code == 0, small.output
    assert ".npz" not in small.stderr
    monkeypatch.setattr(plan_cmd, "LARGE_TEXT_BYTES", 1000)
    big = CliRunner().invoke(cli, [*args, "-o", str(tmp_path / "big.csv"), "--json"])
    assert big.exit_code == 0, big.output
    assert "`-o NAME.npz` writes the same plan in binary" in " ".join(big.stderr.split())
    json.loads(big.stdout)  # the note stays off stdout
    npz = CliRunner().invoke(cli, [*args, "-o", str(tmp_path / "plan.npz")])
    assert npz.exit_code == 0, npz.output
    assert "of text" not in npz.stderr
    assert read_schedule(tmp_path / "plan.npz").d.shape == (801, 6)


def test_inertia_log_needs_no_poses(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An inertia log is read for its inertia (and events) alone."""
    path = tmp_path / "inertia.mcap"
    t0 = 1_700_000_000_000_000_000
    with LogWriter(path, LogFormat.MCAP) as log:
        topic = log.add_topic("/impedance/inertia", "std_msgs/msg/Float64MultiArray")
        for i in range(5):  # 0 .. 1 s
            m = [30.0 + i, 30.0, 30.0, 1.2, 2.5, 2.8]
            log.write(topic, t0 + i * 250_000_000, log.float64_array(np.array(m)))
    doc = run([*PAPER, "--inertia-log", str(path), "--b", B])
    assert doc["inputs"]["inertia"]["messages"] == 5  # type: ignore[index]
    assert doc["samples"] == 401  # 1 s at 2.5 ms
    # without an inertia signal, that is what is said
    empty = tmp_path / "empty.mcap"
    with LogWriter(empty, LogFormat.MCAP) as log:
        other = log.add_topic("/other", "std_msgs/msg/String")
        log.write(other, t0, log.string("x"))
    with pytest.raises(SystemExit) as exc:
        main(["plan", *PAPER, "--inertia-log", str(empty), "--b", B])
    assert exc.value.code == 2
    assert "the log has no inertia signal" in capsys.readouterr().err


def test_warnings_of_the_errors_file_are_passed_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    errors = tmp_path / "errors.json"
    warning = "the window holds 3 samples over 0.005 s: ..."
    x0 = dict(zip(AXES, map(float, X0.split(",")), strict=True))
    xd = dict(zip(AXES, map(float, XDOT0.split(",")), strict=True))
    errors.write_text(json.dumps({"x0_max": x0, "xdot0_max": xd, "warnings": [warning]}))
    with pytest.raises(SystemExit) as exc:
        main(["plan", "--errors", str(errors), "--inertia", M, "--b", B])
    assert exc.value.code == 0
    assert "warning on x0_max/xdot0_max: the window holds 3 samples" in capsys.readouterr().err
    doc = run(["--errors", str(errors), "--inertia", M, "--b", B])
    assert doc["inputs"]["disturbance"]["warnings"] == [warning]  # type: ignore[index]


def test_ranges_in_the_table_show_infinite_ends() -> None:
    from impplan_cli.cli.plan_cmd import _range

    inf = float("inf")
    assert _range([112.3, inf]) == "112.3-inf"
    assert _range([inf, inf]) == "inf"
    assert _range([1.0, 1.0 + 1e-12]) == "1"
    assert _range([1.0, 2.0]) == "1-2"


def test_table_says_the_intrinsic_damping_was_subtracted(tmp_path: Path) -> None:
    ident = tmp_path / "identify.json"
    ident.write_text(json.dumps({"axes": {"x": {"d_intrinsic": 50.4885, "m": 30.0}}}))
    args = ["plan", *PAPER, "--inertia", M, "--b", B, "--identified", str(ident)]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    text = " ".join(result.output.split())
    assert "minus d_intrinsic 50.49 0 0 0 0 0" in text
    plain = CliRunner().invoke(cli, ["plan", *PAPER, "--inertia", M, "--b", B])
    assert "d_intrinsic" not in plain.output


def test_what_the_schedule_leaves_out_is_warned_about(tmp_path: Path) -> None:
    table = tmp_path / "bounds.yaml"
    table.write_text(f"- {{t: 0.0, b: [{B}]}}\n- {{t: 5.0, b: [{B}]}}\n")
    doc = run([*PAPER, "--inertia", M, "--bounds", str(table), "--duration", "3"])
    assert doc["inputs"]["warnings"] == [  # type: ignore[index]
        "1 row(s) of the bounds table start after the schedule's end (t = 5 s > 3 s) "
        "and are not used"
    ]
    table.write_text(
        "- {t: 5.0, b: [0.03, 0.04, 0.04, 0.5, 0.5, 0.5]}\n- {t: 8.0, b: [" + B + "]}\n"
    )
    out = tmp_path / "s.json"
    doc = run([*PAPER, "--inertia", M, "--bounds", str(table), "--duration", "3", "-o", str(out)])
    assert doc["inputs"]["warnings"] == [  # type: ignore[index]
        "the bounds table starts after the schedule's end (t = 5 s > 3 s): its first row's b "
        "holds throughout, its 1 other row(s) are not used"
    ]
    assert set(json.loads(out.read_text())["axes"]["x"]["b"]) == {0.03}  # it does hold
    doc = run([*PAPER, "--inertia", M, "--b", B, "--duration", "1", "--ts", "2"])
    assert doc["samples"] == 1
    (warning,) = doc["inputs"]["warnings"]  # type: ignore[index]
    assert warning.startswith("--duration 1 s is not a multiple of ts = 2 s")
    doc = run([*PAPER, "--inertia", M, "--b", B, "--duration", "1", "--ts", "0.25"])
    assert "warnings" not in doc["inputs"]  # type: ignore[operator]


def _bound_change_bounds(tmp_path: Path) -> Path:
    bounds = tmp_path / "bounds.yaml"  # tightened on x below x0_max from 1 s to 2 s
    tight = B.replace("0.04", "0.01", 1)
    bounds.write_text(
        f"- {{t: 0.0, b: [{B}]}}\n- {{t: 1.0, b: [{tight}]}}\n- {{t: 2.0, b: [{B}]}}\n"
    )
    return bounds


def test_infeasible_samples_are_said_with_their_share_spans_and_remedy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["plan", *PAPER, "--inertia", M, "--bounds", str(_bound_change_bounds(tmp_path))]
    args += ["--duration", "3"]
    code = _main([*args, "--json"], capsys)
    out, err = capsys.readouterr()
    assert code == 0
    warning = json.loads(out)["warnings"][-1]
    assert warning == (
        "b cannot be guaranteed within the limits (the paper's Remark 2) on x on 33.3 % of the "
        "samples (1.000-1.998 s): b (0.01 m) is at or below x0_max (0.0218 m): raise b above it"
    )
    assert _main([*args, "--fail-on", "infeasible"], capsys) == 1
    out, err = capsys.readouterr()
    assert "33.3 % of the samples (1.000-1.998 s)" in err
    assert err.strip().splitlines()[-1].startswith("Error: the plan is infeasible (b cannot be")
    # Raising u_d is what a bound above x0_max but too tight for the damping limit needs.
    code = _main(
        ["plan", *PAPER, "--inertia", M, "--b", B.replace("0.04", "0.023", 1), "--json"], capsys
    )
    out, _ = capsys.readouterr()
    warning = json.loads(out)["warnings"][-1]
    assert "on x on 100 % of the samples (always): b of at least " in warning
    assert "or raise u_d to " in warning
    assert _main(["plan", *PAPER, "--inertia", M, "--b", B, "--fail-on", "infeasible"], capsys) == 0


def _main(args: list[str], capsys: pytest.CaptureFixture[str]) -> int:
    try:
        main(args)
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


@pytest.mark.parametrize("columns", [80, 120])
def test_the_table_fits_the_terminal_without_losing_a_number(
    columns: int, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("COLUMNS", str(columns))
    args = ["plan", *PAPER, "--inertia", M, "--b", B, "--duration", "1"]
    assert _main(args, capsys) == 0
    out, _ = capsys.readouterr()
    assert max(len(line) for line in out.splitlines()) <= columns
    assert "…" not in out
    summary = json.loads(CliRunner().invoke(cli, [*args, "--json"]).stdout)
    for axis in AXES:
        assert f"{summary['axes'][axis]['peak_over_b_max']:.3f}" in out
        lo = summary["axes"][axis]["d"][0]
        assert f"{lo:.4g}" in out
