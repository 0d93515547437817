"""Bad option values: one line on stderr naming the option, exit code 2, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from impplan_cli.logs.formats import LogFormat
from tests.clirun import run_cli as run
from tests.logbuilder import trajectory, write_walk_log

B = "0.04,0.04,0.04,0.5,0.5,0.5"


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_walk_log(
        tmp_path_factory.mktemp("w") / "walk.mcap", trajectory(200), LogFormat.MCAP
    )


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["--start", "nan"], "'--start': 'nan' is not a finite number"),
        (["--end", "inf"], "'--end': 'inf' is not a finite number"),
        (["--percentile", "nan"], "'--percentile'"),
        (["--plot", "{tmp}/e.txt"], "names no figure format"),
        (["--plot", "{tmp}/.png"], "names no figure format"),
        (["--frame", "foo"], "'--frame'"),
        (["--signal", "measured.twist=/odom@nonsense"], "must be body or world"),
    ],
)
def test_errors_options(
    walk: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], said: str
) -> None:
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    code, out, err = run(["errors", str(walk), *args], capsys)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1
    assert said in err
    assert list(tmp_path.iterdir()) == []


def test_plan_options_are_checked_before_anything_is_written(
    walk: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    errors = tmp_path / "errors.json"
    code, out, _ = run(["errors", str(walk), "--json"], capsys)
    assert code == 0
    errors.write_text(out)
    base = ["plan", "--errors", str(errors), "--inertia-log", str(walk), "--b", B]
    schedule = tmp_path / "s.json"
    for extra, said in [
        (["--plot", str(tmp_path / "p.txt")], "names no figure format"),
        (["--mdot-window", "-1"], "--mdot-window must be >= 0 s"),
        (["--mdot-window", "nan"], "not a finite number"),
        (["--ts", "inf"], "not a finite number"),
    ]:
        code, _, err = run([*base, "-o", str(schedule), *extra], capsys)
        assert code == 2, err
        assert err.count("\n") == 1
        assert said in err
        assert not schedule.exists()


def test_plan_errors_given_a_log_points_to_walk_log(
    walk: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run(
        ["plan", "--errors", str(walk), "--inertia-log", str(walk), "--b", B], capsys
    )
    assert code == 2
    assert "--errors takes the JSON that `impplan errors` writes, not a log" in err
    assert "--walk-log" in err
    values = ["--x0-max", B, "--xdot0-max", B, "--inertia", "30,30,30,1,1,1"]
    code, _, err = run(["plan", *values, "--b", "0.04,-1,0.04,0.5,0.5,0.5"], capsys)
    assert code == 2
    assert "b must be > 0 on y (-1)" in err


def test_replay_number_lists_must_be_finite(
    walk: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from impplan_cli.api.replay import parse_contact
    from impplan_cli.errors import ConfigError

    schedule = tmp_path / "s.json"
    schedule.write_text("{}")
    compare = ",".join(["nan"] + ["1"] * 11)
    code, _, err = run(
        ["replay", str(walk), "--schedule", str(schedule), "--compare", compare], capsys
    )
    assert code == 2
    assert err.count("\n") == 1
    assert "finite" in err
    for text in ("z,nan,5", "z,-0.02,inf", "z,inf,5"):
        with pytest.raises(ConfigError, match="finite"):
            parse_contact(text)
    assert parse_contact("z,-0.02,20000").stiffness == 20000


def test_identify_refuses_a_log_given_twice(walk: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(["identify", str(walk), str(walk)], capsys)
    assert code == 2
    assert "given twice" in err


@pytest.mark.parametrize(
    ("tolerance", "said"),
    [
        ({"tolerance": {"rel": "x"}}, "'tolerance.rel' must be a finite number >= 0"),
        ({"tolerance": {"abs": -1}}, "'tolerance.abs' must be a finite number >= 0"),
        ({"tolerances": {"errors.*": {"abs": "q"}}}, "'tolerances.errors.*.abs'"),
        ({"tolerances": {"errors.*": {"absolute": 1}}}, "must be a mapping with abs and/or rel"),
    ],
)
def test_check_file_tolerances_are_validated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], tolerance: dict[str, object], said: str
) -> None:
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"chain": {}, **tolerance}))
    code, _, err = run(["check", str(path)], capsys)
    assert code == 2
    assert said in err


def test_check_update_on_yaml_is_refused_up_front(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("chain: {errors: {log: missing.mcap}}\n")  # the chain would fail if run
    code, _, err = run(["check", str(path), "--update"], capsys)
    assert code == 2
    assert "--update rewrites JSON check files only" in err


def test_replay_end_before_start(
    walk: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    schedule = tmp_path / "s.json"
    schedule.write_text("{}")
    args = ["replay", str(walk), "--schedule", str(schedule), "--start", "3", "--end", "2"]
    code, _, err = run(args, capsys)
    assert code == 2
    assert "--end must be after --start" in err


def test_trials_table_without_rows_for_the_axes_says_so(
    walk: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    table = tmp_path / "t.csv"
    table.write_text("axis,start,end,k\ny,0.1,0.4,100\n")
    code, _, err = run(["identify", str(walk), "--axes", "x", "--trials", str(table)], capsys)
    assert code == 2
    assert f"the trials table {table} has no rows for axes x" in err


def test_replay_window_shorter_than_the_filter(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from impplan_cli.api.simulate import simulate

    log = tmp_path / "push.mcap"
    simulate("push", log, duration_s=20.0)
    plan = ["plan", "--x0-max", "0.02,0.02,0.01,0.02,0.01,0.03", "--xdot0-max"]
    plan += ["0.2,0.2,0.1,0.4,0.2,0.2", "--inertia-log", str(log), "--b", B]
    code, _, err = run([*plan, "-o", str(tmp_path / "s.json")], capsys)
    assert code == 0, err
    replay = ["replay", str(log), "--schedule", str(tmp_path / "s.json")]
    code, _, err = run([*replay, "--start", "0.5", "--end", "0.51"], capsys)
    assert code == 2
    assert "the window holds 5 samples, fewer than the --window of 21" in err
    code, _, err = run([*replay, "--window", "4"], capsys)
    assert code == 2
    assert "--window must be odd and >= 5" in err


def test_identify_sees_a_bag_given_twice_by_another_name(
    capsys: pytest.CaptureFixture[str],
) -> None:
    bag = Path(__file__).resolve().parents[2] / "sample_logs" / "walk-rough-ros2-mcap"
    code, _, err = run(["identify", str(bag), str(bag / "metadata.yaml")], capsys)
    assert code == 2
    assert "given twice" in err


@pytest.mark.parametrize(
    ("signal", "frame"),
    [
        ("measured.twist=/odom", "body"),
        ("measured.twist=/odom:twist.twist", "body"),
        ("measured.twist=/odom:twist.twist@body", "body"),
        ("measured.twist=/odom@world", "world"),
        ("measured.twist=/odom:twist.twist@world", "world"),
    ],
)
def test_odometry_twist_is_body_frame_unless_told(
    walk: Path, capsys: pytest.CaptureFixture[str], signal: str, frame: str
) -> None:
    code, out, _ = run(["errors", str(walk), "--signal", signal, "--json"], capsys)
    assert code == 0
    got = json.loads(out)
    assert got["signals"]["measured.twist"]["frame"] == frame
    code, out, _ = run(["errors", str(walk), "--json"], capsys)  # detected: body
    detected = json.loads(out)
    same = got["xdot0_max"] == detected["xdot0_max"]
    assert same is (frame == "body")


def test_bare_command_prints_its_help(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run([], capsys)
    assert code == 0
    assert out.startswith("Usage: impplan")
    assert err == ""


def test_infinite_disturbance_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["plan", "--x0-max", "1e400,1,1,1,1,1", "--xdot0-max", "1,1,1,1,1,1"]
    code, _, err = run([*args, "--inertia", "30,30,30,1,1,1", "--b", B], capsys)
    assert code == 2
    assert "x0_max must be finite on x (inf)" in err
