"""Inputs as people type them: units mistakes warned about, suffixes that contradict --format,
choices and names that suggest the closest one."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from impplan_cli.core.planning.plausible import errors_beyond_bounds, implausible
from tests.clirun import run_cli as run

X0 = "0.01,0.01,0.01,0.05,0.05,0.05"
XD = "0.1,0.1,0.1,0.3,0.3,0.3"
M = "30,30,30,0.6,1.6,1.8"


def plan(tmp_path: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, str, dict]:
    out = tmp_path / "s.json"
    args = ["plan", "--x0-max", X0, "--xdot0-max", XD, "-o", str(out), "--force", *extra]
    code, _, err = run(args, capsys)
    return code, err, json.loads(out.read_text()) if out.exists() else {}


def test_centimetres_and_degrees_are_warned_about(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err, schedule = plan(tmp_path, capsys, "--inertia", M, "--b", "4,4,4,30,30,30")
    assert code == 0  # a warning, not a refusal: the plan is written as asked
    assert "b above a plausible 0.5 m: x 4 m, y 4 m, z 4 m (centimetres given as metres?" in err
    assert "b above a plausible 1.571 rad: roll 30 rad, pitch 30 rad, yaw 30 rad" in err
    assert "degrees given as radians?" in err
    assert any("b above a plausible 0.5 m" in w for w in schedule["inputs"]["warnings"])


def test_plausible_values_give_no_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err, schedule = plan(
        tmp_path, capsys, "--inertia", M, "--b", "0.04,0.04,0.04,0.5,0.5,0.5"
    )
    assert code == 0
    assert "warning" not in err
    assert not any("plausible" in w for w in schedule["inputs"].get("warnings", []))


def test_an_inertia_in_grams_is_warned_about(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, err, _ = plan(
        tmp_path, capsys, "--inertia", "30000,30,30,0.6,1600,1.8", "--b", "0.04," * 5 + "0.5"
    )
    assert "m above a plausible 1000 kg: x 30000 kg (grams given as kilograms?" in err
    assert "m above a plausible 1000 kg m^2: pitch 1600 kg m^2" in err


def test_errors_ten_times_the_bound() -> None:
    b = np.array([0.04, 0.04, 0.04, 0.5, 0.5, 0.5])
    x0 = np.array([0.5, 0.01, 0.39, 0.0, 0.0, 6.0])
    warnings = errors_beyond_bounds(x0, b)
    assert len(warnings) == 2
    assert warnings[0].startswith("x0_max on x is 0.5 m, 12.5x its bound b 0.04 m")
    assert warnings[1].startswith("x0_max on yaw is 6 rad, 12x its bound b 0.5 rad")
    # over time the smallest bound is the one compared
    rows = np.vstack([b, b * 0.1])
    assert len(errors_beyond_bounds([0.05, 0, 0, 0, 0, 0], rows)) == 1
    # a ratio of many digits is told in three
    (huge,) = errors_beyond_bounds([1e160, 0, 0, 0, 0, 0], b)
    assert huge.startswith("x0_max on x is 1e+160 m, 2.5e+161x its bound b 0.04 m")


def test_limits_of_plausibility_are_the_largest_value_over_time() -> None:
    rows = np.full((3, 6), 0.04)
    assert implausible("b", rows) == []
    rows[1, 2] = 0.6
    (warning,) = implausible("b", rows)
    assert warning.startswith("b above a plausible 0.5 m: z 0.6 m")
    assert implausible("b", [0.5, 0.5, 0.5, np.pi / 2, np.pi / 2, np.pi / 2]) == []


@pytest.mark.parametrize(
    ("output", "fmt", "said"),
    [
        ("walk.bag", "mcap", "--format mcap contradicts the suffix of the output"),
        ("walk.mcap", "ros1", "name it walk.bag"),
        ("walk.mcap", "ros2-mcap", "a ROS 2 bag is a folder"),
        ("walk.bag", "ros2-sqlite3", "a ROS 2 bag is a folder"),
    ],
)
def test_a_suffix_that_contradicts_the_format_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], output: str, fmt: str, said: str
) -> None:
    args = ["simulate", "walk-rough", "-o", str(tmp_path / output), "--format", fmt]
    code, _, err = run([*args, "--duration", "0.5"], capsys)
    assert code == 2
    assert said in err
    assert len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_the_suffix_decides_without_format(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, _ = run(
        ["simulate", "walk-rough", "-o", str(tmp_path / "w.bag"), "--duration", "0.2"], capsys
    )
    assert code == 0
    assert (tmp_path / "w.bag").read_bytes().startswith(b"#ROSBAG V2.0")


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["plann"], "No such command 'plann'. Did you mean 'plan'?"),
        (["replya"], "Did you mean 'replay'?"),
        (["nothinglikeit"], "No such command 'nothinglikeit'. (see 'impplan --help')"),
        (
            ["plan", "--constraint", "lin"],
            "Invalid value for '--constraint': 'lin' is not one of 'exact', 'linear'. "
            "Did you mean 'linear'?",
        ),
        (["errors", "x.mcap", "--frame", "wrld"], "Did you mean 'world'?"),
        (["plan", "--bb", "1"], "No such option '--bb'. Did you mean '--b'?"),
    ],
)
def test_unknown_names_suggest_the_closest(
    capsys: pytest.CaptureFixture[str], args: list[str], said: str
) -> None:
    code, _, err = run(args, capsys)
    assert code == 2
    assert said in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(("value", "said"), [("medium", ""), ("hihg", "did you mean 'high'?")])
def test_a_bad_compare_names_its_option(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str, said: str
) -> None:
    code, _, err = run(["replay", "x.mcap", "--schedule", "s.json", "--compare", value], capsys)
    assert code == 2
    assert "--compare must be low or high, or 12 finite numbers >= 0" in err
    assert f"({value})" in err
    assert said in err
