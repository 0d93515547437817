"""Input files and option values that once broke the tool: each is now one clear line and
exit 2, and the outputs of a command that fails are none of them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from impplan_cli.naming import AXES
from tests.clirun import run_cli

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs"
SIX = "0.02,0.02,0.01,0.02,0.01,0.02"
PLAN = [
    "plan",
    "--x0-max",
    SIX,
    "--xdot0-max",
    "0.2,0.1,0.1,0.4,0.1,0.1",
    "--inertia",
    "30,30,30,0.6,1.6,1.8",
    "--b",
    "0.04,0.04,0.04,0.5,0.5,0.5",
]


def _exit2(args: list[str], capsys: pytest.CaptureFixture[str], match: str) -> str:
    code, _, err = run_cli(args, capsys)
    assert code == 2, err
    assert err.startswith("Error: "), err
    assert len(err.strip().splitlines()) == 1, err
    assert match in err, err
    return err


@pytest.mark.slow
def test_deeply_nested_yaml_and_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    deep = "[" * 50_000
    (tmp_path / "b.yaml").write_text(deep)
    _exit2([*PLAN[:7], "--bounds", str(tmp_path / "b.yaml"), "--duration", "1"], capsys, "deeply")
    for name in ("errors", "identified"):
        (tmp_path / f"{name}.json").write_text(deep)
    _exit2(["plan", *PLAN[5:], "--errors", str(tmp_path / "errors.json")], capsys, "deeply")
    (tmp_path / "s.json").write_text(deep)
    _exit2(
        ["replay", str(SAMPLES / "push-ros2-mcap"), "--schedule", str(tmp_path / "s.json")],
        capsys,
        "nested too deeply",
    )
    (tmp_path / "check.json").write_text(deep)
    _exit2(["check", str(tmp_path / "check.json")], capsys, "nested too deeply")


def test_npz_meta_nested_too_deeply(tmp_path: Path) -> None:
    import numpy as np

    from impplan_cli.errors import ConfigError
    from impplan_cli.files.schedule_read import read_schedule

    path = tmp_path / "s.npz"
    six = np.zeros((1, 6))
    np.savez(path, meta=np.array("[" * 50_000), t=np.zeros(1), m=six, b=six, k=six, d=six)
    with pytest.raises(ConfigError, match="'meta' must be a JSON object"):
        read_schedule(path)


def test_trials_csv_rows(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ident = str(SAMPLES / "identify.mcap")
    table = tmp_path / "t.csv"
    table.write_text("axis,start,end,k\nx,0.4,2.0,800,9\n")
    _exit2(["identify", ident, "--trials", str(table)], capsys, "more cells than the header")
    table.write_text("axis,start,end,k\nx,0.4,2.0," + "8" * 2_000_000 + "\n")
    _exit2(["identify", ident, "--trials", str(table)], capsys, "not valid CSV")


def test_a_5001_digit_ts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "s.json"
    path.write_text('{"ts": ' + "1" * 5001 + ', "t": [0], "axes": {}}')
    _exit2(["replay", str(SAMPLES / "push-ros2-mcap"), "--schedule", str(path)], capsys, "digits")


@pytest.mark.parametrize(
    ("step", "match"),
    [
        ({"log": "x.mcap", "percentile": "abc"}, "a finite number for 'percentile'"),
        ({"log": "x.mcap", "percentile": [1]}, "a finite number for 'percentile'"),
        ({"log": "x.mcap", "start": "x"}, "a finite number for 'start'"),
        ({"log": 5}, "a path (text) for 'log'"),
    ],
)
def test_check_file_options_of_the_wrong_type(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], step: dict[str, object], match: str
) -> None:
    path = tmp_path / "check.json"
    path.write_text(json.dumps({"chain": {"errors": step}}))
    _exit2(["check", str(path)], capsys, match)


@pytest.mark.parametrize("command", ["errors", "replay"])
def test_start_beyond_any_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    extra = ["--schedule", str(tmp_path / "none.json")] if command == "replay" else []
    _exit2(
        [command, str(SAMPLES / "walk-rough.mcap"), *extra, "--start", "1e308"],
        capsys,
        "beyond any log's length",
    )


def test_plan_values_out_of_range(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _exit2([*PLAN, "--duration", "1e9"], capsys, "TiB")
    _exit2([*PLAN, "--zeta", "1e300"], capsys, "--zeta must be a damping ratio")
    bounds = tmp_path / "b.yaml"
    bounds.write_text("- {t: 0.0, b: [0.04, 0.04, 0.04, 0.5, 0.5, 0.5]}\n")
    args = [*PLAN[:7], "--bounds", str(bounds), "--duration", "1e6"]
    _exit2(args, capsys, "too long to plan in memory")


def test_a_device_as_a_text_input(capsys: pytest.CaptureFixture[str]) -> None:
    _exit2([*PLAN, "--limits", "/dev/zero"], capsys, "larger than a text input may be")


def test_plan_outputs_all_or_none(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("")
    out = tmp_path / "ok.json"
    _exit2([*PLAN, "-o", str(out), "--plot", str(blocker / "p.png")], capsys, "cannot write")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_simulate_outputs_all_or_none(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("")
    args = ["simulate", "walk-rough", "-o", str(tmp_path / "w.mcap"), "--duration", "0.2"]
    _exit2([*args, "--truth-json", str(blocker / "t.json")], capsys, "cannot write")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_identify_mass_out_of_range_and_twice(capsys: pytest.CaptureFixture[str]) -> None:
    ident = str(SAMPLES / "identify.mcap")
    _exit2(["identify", ident, "--mass", "1e-300"], capsys, "outside a robot's range")
    _exit2(["identify", ident, "--mass", "x=1,x=2"], capsys, "gives an axis twice")


@pytest.mark.parametrize("tag", ["impplan-schedule/99", 1])
def test_schedule_of_another_format(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], tag: object
) -> None:
    good = tmp_path / "s.json"
    code, _, err = run_cli([*PLAN, "-o", str(good)], capsys)
    assert code == 0, err
    doc = json.loads(good.read_text())
    doc["format"] = tag
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    _exit2(
        ["replay", str(SAMPLES / "push-ros2-mcap"), "--schedule", str(bad)],
        capsys,
        "format is not one this impplan reads",
    )


@pytest.mark.parametrize("t", [[[0.0], [0.0025]], [[0.0], [0.0025, 0.005]], [{"a": 1}]])
def test_schedule_times_nested_or_ragged(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], t: object
) -> None:
    axes = {a: {"m": [30.0], "b": [0.04], "d": [230.0], "k": [440.0]} for a in AXES}
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"ts": 0.0025, "t": t, "axes": axes}))
    err = _exit2(
        ["replay", str(SAMPLES / "walk-rough.mcap"), "--schedule", str(path)],
        capsys,
        "t must be a list of numbers",
    )
    assert str(path) in err


@pytest.mark.parametrize(
    ("option", "value", "said"),
    [
        ("--x0-max", "1e308,0.02,0.01,0.02,0.01,0.02", "x0_max of --x0-max on x"),
        ("--xdot0-max", "0.2,1e200,0.1,0.4,0.1,0.1", "xdot0_max of --xdot0-max on y"),
        ("--inertia", "30,30,30,0.6,1.6,5e-324", "m of --inertia on yaw"),
        ("--b", "0.04,0.04,1e-160,0.5,0.5,0.5", "b of --b on z"),
    ],
)
def test_plan_values_no_plan_takes(
    capsys: pytest.CaptureFixture[str], option: str, value: str, said: str
) -> None:
    args = list(PLAN)
    args[args.index(option) + 1] = value
    err = _exit2(args, capsys, said)
    assert "outside the range a plan takes" in err
    assert "give " in err


def test_plan_files_with_values_no_plan_takes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    errors = tmp_path / "errors.json"
    errors.write_text(json.dumps({"x0_max": [1e308] * 6, "xdot0_max": [0.1] * 6}))
    _exit2(["plan", "--errors", str(errors), *PLAN[5:]], capsys, f"x0_max of {errors} on x")
    ident = tmp_path / "identified.json"
    ident.write_text(json.dumps({"axes": {"z": {"d_intrinsic": 1e308}}}))
    _exit2([*PLAN, "--identified", str(ident)], capsys, f"d_intrinsic of {ident} on z")
    for diagonal in (1e-308, 1e308):
        lam = tmp_path / "lam.json"
        lam.write_text(
            json.dumps([[diagonal if i == j else 0.0 for j in range(6)] for i in range(6)])
        )
        err = _exit2([*PLAN[:5], "--inertia-matrix", str(lam), *PLAN[7:]], capsys, str(lam))
        assert "entry [x, x] of the inertia matrix is outside the range a plan takes" in err


@pytest.mark.parametrize("duration", ["1e308", "1e9"])
def test_simulate_a_duration_no_memory_holds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], duration: str
) -> None:
    out = tmp_path / "w.mcap"
    args = ["simulate", "walk-rough", "-o", str(out), "--duration", duration]
    err = _exit2(args, capsys, "duration_s must be at most 125000 s at 400 Hz")
    assert "--duration" in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["errors", str(SAMPLES / "walk-rough.mcap"), "-o", ""], "'-o' / '--output'"),
        (["identify", str(SAMPLES / "identify.mcap"), "--plot", ""], "'--plot'"),
        ([*PLAN, "-o", ""], "'-o' / '--output'"),
        ([*PLAN, "--ros-params", ""], "'--ros-params'"),
        ([*PLAN, "--profile", ""], "'--profile'"),
        (["replay", str(SAMPLES / "walk-rough.mcap"), "--schedule", "x.json", "-o", ""], "'-o'"),
        (["replay", "", "--schedule", "x.json"], "'LOG...'"),
        (["report", ""], "'[SUMMARY]'"),
        (["errors", str(SAMPLES / "walk-rough.mcap"), "--cache", ""], "'--cache'"),
    ],
)
def test_an_empty_path_is_refused(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    args: list[str],
    option: str,
) -> None:
    """An empty path (an unset shell variable) was taken for no option: nothing was written,
    without a word, or (report) an internal error."""
    monkeypatch.chdir(tmp_path)
    err = _exit2(args, capsys, "an empty path; give a file name, or leave the option out")
    assert option in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("node", ["", "a b: c\n", "node\x00"])
def test_ros_node_that_names_no_node(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], node: str
) -> None:
    params = tmp_path / "gains.yaml"
    err = _exit2([*PLAN, "--ros-params", str(params), "--ros-node", node], capsys, "--ros-node")
    assert "is not a ROS 2 node name" in err
    assert not params.exists()


def test_ros_node_names_and_patterns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import yaml

    for node in ("/**", "/robot/impedance_controller", "/*/impedance", "controller"):
        params = tmp_path / "gains.yaml"
        args = [*PLAN, "--ros-params", str(params), "--ros-node", node, "--force"]
        code, _, err = run_cli(args, capsys)
        assert code == 0, err
        assert list(yaml.safe_load(params.read_text())) == [node]


def test_check_file_compare_gains_named_with_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A replay step's unknown 'compare' is refused before any step runs, naming the file
    (it was found after the errors, identify and plan steps had run, without the file)."""
    path = tmp_path / "check.json"
    log = str(SAMPLES / "walk-rough.mcap")
    chain = {"plan": {"b": [0.04] * 6}, "replay": [{"log": log, "compare": ["low", "hihg"]}]}
    path.write_text(json.dumps({"chain": {"errors": {"log": log}, **chain}}))
    err = _exit2(["check", str(path), "--jobs", "1"], capsys, f"{path}: the check's replay step")
    assert "(hihg); did you mean 'high'?" in err


@pytest.mark.parametrize(
    ("content", "said"),
    [
        (b"", "not valid JSON (the file is empty)"),
        (b'{"x0_max": [0.1, 0.2', "not valid JSON (line 1 column 21: Expecting ',' delimiter)"),
        (b"\x80abc", "cannot read the file (not UTF-8 text); byte 0 is not UTF-8"),
        (b"[1, 2]", "an errors file must be a mapping (a list)"),
        (b"null", "an errors file must be a mapping (empty or null)"),
    ],
)
def test_a_hand_written_json_input_says_what_is_wrong(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes, said: str
) -> None:
    path = tmp_path / "errors.json"
    path.write_bytes(content)
    err = _exit2(["plan", "--errors", str(path), *PLAN[5:]], capsys, said)
    assert err.startswith(f"Error: {path}: ")
    assert path.read_bytes() == content


def test_a_json_input_with_a_byte_order_mark_is_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "errors.json"
    text = json.dumps({"x0_max": [0.02] * 6, "xdot0_max": [0.1] * 6})
    path.write_bytes("\ufeff".encode() + text.encode())
    code, _, err = run_cli(["plan", "--errors", str(path), *PLAN[5:]], capsys)
    assert code == 0, err


def test_schedule_with_a_negative_intrinsic_damping(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    axes = {a: {"m": [30.0], "b": [0.04], "d": [230.0], "k": [440.0]} for a in AXES}
    path = tmp_path / "s.json"
    doc = {"ts": 0.0025, "t": [0.0], "axes": axes, "d_intrinsic": [0, 0, -5, 0, 0, 0]}
    path.write_text(json.dumps(doc))
    _exit2(
        ["replay", str(SAMPLES / "walk-rough.mcap"), "--schedule", str(path)],
        capsys,
        f"{path}: the schedule's d_intrinsic on z must be >= 0 (-5)",
    )


@pytest.mark.parametrize(
    ("config", "said"),
    [
        ("walk-rough: {rate_hz: 1.0e-300}", "rate_hz must be a rate whose period is a whole"),
        ("walk-rough: {walk: {gait_frequency_hz: 1000}}", "at most half of rate_hz (400 Hz)"),
        ("walk-rough: {walk: {gait_frequency_hz: 1.0e-300}}", "gait_frequency_hz must be at least"),
        ("walk-rough: {touchdown: {duration_s: 1.0e+308}}", "duration_s must be at most 125000"),
        ("identify: {ramp_s: 1.0e+308}", "identify.ramp_s must be at most 125000"),
        ("walk-rough: {initial_error: {x: [1.0e+308, 0, 0, 0, 0, 0]}}", "x must be at most 1e+09"),
        ("walk-rough: {noise: {position_m: 1.0e+308}}", "position_m must be at most 1e+09"),
        ("identify: {repetitions: 1000000000000}", "identify.repetitions must be at most 50,000"),
    ],
)
def test_simulate_config_values_out_of_range(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], config: str, said: str
) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(config + "\n")
    out = tmp_path / "w.mcap"
    scenario = config.split(":")[0]
    args = ["simulate", scenario, "-o", str(out), "--duration", "0.2", "--config", str(path)]
    err = _exit2(args, capsys, said)
    assert err.startswith(f"Error: {path}: {scenario}.")
    assert not out.exists()


def test_simulate_identify_trials_longer_than_any_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without --duration the log is as long as its trials: 108 of 100 001 s would not fit."""
    path = tmp_path / "c.yaml"
    path.write_text("identify: {free_s: 100000}\n")
    out = tmp_path / "i.mcap"
    err = _exit2(
        ["simulate", "identify", "-o", str(out), "--config", str(path)],
        capsys,
        "identify.trials must be at most 125000 s in all (50,000,000 samples) ('108 of 100001 s')",
    )
    assert "or a --duration" in err
    assert not out.exists()


def test_force_does_not_replace_a_named_pipe_or_a_device(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--force replaces a previous output, never a device or a pipe: run as root, a schedule
    written with -o /dev/null --force replaced the device with a file."""
    import os
    import stat

    from impplan_cli.errors import ConfigError
    from impplan_cli.outputs import check_outputs

    pipe = tmp_path / "out.json"
    os.mkfifo(pipe)
    _exit2([*PLAN, "-o", str(pipe), "--force"], capsys, "the output is a named pipe, not a file")
    assert stat.S_ISFIFO(os.lstat(pipe).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]
    with pytest.raises(ConfigError, match="the output is a character device, not a file"):
        check_outputs("/dev/null", force=True)  # refused before anything is written


def _laughs() -> str:
    """Nine levels of nine aliases: a few hundred bytes of YAML that expand to 9**9 texts."""
    items = ['&a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    items += [f"&a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]
    return "[" + ", ".join(items) + "]"


@pytest.mark.parametrize(
    ("name", "text", "args"),
    [
        ("limits.yaml", "l_d: {}\n", [*PLAN, "--limits", "{}"]),
        ("bounds.yaml", "- {{t: 0, b: {}}}\n", [*PLAN[:7], "--bounds", "{}", "--duration", "1"]),
        ("profile.yaml", "measured: {{pose: {}}}\n", ["errors", "LOG", "--profile", "{}"]),
        ("config.yaml", "walk-rough:\n  robot:\n    m: {}\n", ["simulate", "walk-rough"]),
    ],
)
def test_yaml_aliases_that_expand_to_billions(
    tmp_path: Path, name: str, text: str, args: list[str]
) -> None:
    """Refused as read: a message showing the value, or a copy, expanded it without end (a
    kilobyte file held a command for minutes and gigabytes). A subprocess with a time limit:
    without the check the command does not end."""
    import subprocess
    import sys

    path = tmp_path / name
    path.write_text(text.format(_laughs()))
    args = [
        a.replace("{}", str(path)).replace("LOG", str(SAMPLES / "walk-rough.mcap")) for a in args
    ]
    if args[0] == "simulate":
        args += ["-o", str(tmp_path / "w.mcap"), "--config", str(path)]
    run = subprocess.run(
        [sys.executable, "-m", "impplan_cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert run.returncode == 2, run.stderr
    assert f"{path}: " in run.stderr
    assert "its aliases expand to more than 10,000,000 values" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr


def test_a_yaml_alias_that_holds_itself(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "limits.yaml"
    path.write_text("l_d: &a [1, *a]\n")
    _exit2([*PLAN, "--limits", str(path)], capsys, "not valid YAML (an alias refers to itself)")


def test_a_huge_value_is_shortened_in_the_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The message showed all 100 000 numbers: one line of 400 kB."""
    path = tmp_path / "errors.json"
    path.write_text(json.dumps({"x0_max": [0.1] * 100_000, "xdot0_max": [0.1] * 6}))
    err = _exit2(["plan", "--errors", str(path), *PLAN[5:]], capsys, "needs 6 values, got 100000")
    assert "... (399,999 characters in all)" in err
    assert len(err) < 1000
