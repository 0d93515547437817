"""``impplan simulate`` on the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from impplan_cli.cli import cli
from impplan_cli.logs.reader import open_log
from tests.clirun import run_cli as run_main


def test_help_has_an_example() -> None:
    result = CliRunner().invoke(cli, ["simulate", "--help"])
    assert result.exit_code == 0
    assert "Example: impplan simulate walk-rough -o" in result.output
    for option in ("--format", "--seed", "--duration", "--config", "--truth-json", "--force"):
        assert option in result.output


def test_simulate_writes_a_log_and_prints_the_truth(tmp_path: Path) -> None:
    out = tmp_path / "walk.mcap"
    truth = tmp_path / "truth.json"
    result = CliRunner().invoke(
        cli,
        [
            "simulate",
            "walk-rough",
            "-o",
            str(out),
            "--duration",
            "2",
            "--seed",
            "3",
            "--truth-json",
            str(truth),
        ],
    )
    assert result.exit_code == 0, result.output
    assert "x0_max (true)" in result.output
    assert json.loads(truth.read_text())["seed"] == 3
    with open_log(out) as log:
        assert log.topics["/odom"].count == 801


def test_json_output_and_format_option(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    result = CliRunner().invoke(
        cli,
        [
            "simulate",
            "push",
            "-o",
            str(out),
            "--format",
            "ros2-mcap",
            "--compression",
            "zstd",
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["format"] == "ros2-mcap"
    assert doc["scenario"] == "push"
    assert len(doc["truth"]["x0_max"]) == 6
    with open_log(out) as log:
        assert log.format.value == "ros2-mcap"


def test_unknown_scenario_lists_the_known_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run_main(["simulate", "walking", "-o", str(tmp_path / "a.mcap")], capsys)
    assert code == 2
    assert err.strip() == (
        "Error: unknown scenario (walking); known scenarios: walk-rough, identify, crawl, "
        "bound-change, push, walk-coupled"
    )


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("walk-rough:\n  robot: {m: [30, -30, 30, 1, 1, 1]}\n", "walk-rough.robot.m"),
        ("walk-rough:\n  duration_s: 0\n", "walk-rough.duration_s"),
        ("walk-rough:\n  noise: {sigma: 1}\n", "walk-rough.noise.sigma"),
    ],
)
def test_bad_config_is_one_line_naming_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, key: str
) -> None:
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(text)
    code, out, err = run_main(
        ["simulate", "walk-rough", "-o", str(tmp_path / "a.mcap"), "--config", str(cfg)], capsys
    )
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1
    assert err.startswith(f"Error: {cfg}: ")
    assert key in err
    assert not (tmp_path / "a.mcap").exists()


def test_zero_duration_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_main(
        ["simulate", "walk-rough", "-o", str(tmp_path / "a.mcap"), "--duration", "0"], capsys
    )
    assert code == 2
    assert "--duration must be positive" in err


def test_existing_output_needs_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "a.bag"
    out.write_text("keep")
    args = ["simulate", "crawl", "-o", str(out), "--duration", "1"]
    code, _, err = run_main(args, capsys)
    assert code == 2
    assert "output exists" in err
    assert "--force" in err
    assert out.read_text() == "keep"
    code, _, _ = run_main([*args, "--force"], capsys)
    assert code == 0
    with open_log(out) as log:
        assert log.format.value == "ros1"


def test_a_bag_replaces_a_bag_of_another_storage_with_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from impplan_cli.logs.formats import LogFormat

    bag = tmp_path / "bag"
    base = ["simulate", "walk-rough", "-o", str(bag), "--duration", "1"]
    assert run_main([*base, "--format", "ros2-sqlite3"], capsys)[0] == 0
    assert run_main([*base, "--format", "ros2-mcap", "--force"], capsys)[0] == 0
    assert not list(bag.glob("*.db3"))
    with open_log(bag) as log:
        assert log.format is LogFormat.ROS2_MCAP
    # Anything else in the folder is still not replaced.
    (bag / "notes.txt").write_text("mine")
    code, _, err = run_main([*base, "--format", "ros2-sqlite3", "--force"], capsys)
    assert code == 2
    assert "notes.txt" in err
    assert (bag / "notes.txt").read_text() == "mine"
