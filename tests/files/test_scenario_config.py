"""Scenario parameters: packaged defaults, overrides, and one-line errors naming the key."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from impplan_cli.core.simulation.scenarios import SCENARIOS
from impplan_cli.errors import ConfigError
from impplan_cli.files.scenario_config import default_document, merge, scenario_config


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "cfg.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", SCENARIOS)
def test_defaults_are_valid_and_documented(name: str) -> None:
    cfg = scenario_config(name)
    assert cfg["rate_hz"] == 400.0
    # walk-coupled: its robot has no intrinsic damping unless asked (the coupled model is exact)
    paper = [0.0] * 3 if name == "walk-coupled" else [50.4885, 64.4859, 75.6533]
    assert cfg["robot"]["d_intrinsic"][:3] == paper
    assert cfg["robot"]["m"][:3] == [30.0, 30.0, 30.0]
    doc = default_document()
    assert set(doc) == {"defaults", *SCENARIOS}


def test_paper_defaults() -> None:
    walk = scenario_config("walk-rough")
    assert walk["gains"] == {"k": [500.0] * 3 + [200.0] * 3, "d": [90.0] * 3 + [10.0] * 3}
    ident = scenario_config("identify")
    assert ident["stiffness"] == [800.0, 1000.0, 1200.0]
    assert ident["displacements"] == {
        "x": [0.01, 0.02, 0.035, 0.05],
        "y": [0.01, 0.02, 0.035, 0.05],
        "z": [0.05, 0.1, 0.15, 0.17],
    }
    assert ident["repetitions"] == 3
    push = scenario_config("push")
    assert push["step_forces"][0]["force"] == 170.0
    assert push["gains_high"]["k"][:3] == [1500.0] * 3


def test_override_file_merges_key_by_key(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "defaults:\n  noise: {enabled: false}\nwalk-rough:\n  robot: {m: [40, 40, 40, 1, 2, 2]}\n",
    )
    cfg = scenario_config("walk-rough", config=path, seed=9, duration_s=12.5)
    assert cfg["noise"]["enabled"] is False
    assert cfg["noise"]["position_m"] == 0.0005  # untouched sibling
    assert cfg["robot"]["m"] == [40, 40, 40, 1, 2, 2]
    assert cfg["robot"]["d_intrinsic"][0] == 50.4885
    assert (cfg["seed"], cfg["duration_s"]) == (9, 12.5)
    # a section for another scenario is allowed and ignored here
    other = scenario_config("crawl", config=path)
    assert other["robot"]["m"] == [30.0, 30.0, 30.0, 0.6, 1.6, 1.8]


def test_list_entries_get_their_optional_keys() -> None:
    over = {
        "walk-rough": {
            "obstacles": [
                {
                    "axis": "z",
                    "start_s": 1.0,
                    "end_s": 2.0,
                    "stiffness": 1e4,
                    "surface": 0.4,
                    "side": 1,
                }
            ]
        }
    }
    cfg = scenario_config("walk-rough", overrides=over)
    assert cfg["obstacles"][0]["ramp_s"] == 0.5


def test_merge_replaces_lists_and_keeps_the_base() -> None:
    base: dict[str, Any] = {"a": {"b": [1, 2], "c": 1}}
    out = merge(base, {"a": {"b": [3]}})
    assert out == {"a": {"b": [3], "c": 1}}
    assert base == {"a": {"b": [1, 2], "c": 1}}


BAD = [
    (
        "walk-rough:\n  robot: {m: [-30, 30, 30, 1, 1, 1]}\n",
        r"walk-rough\.robot\.m must be positive \(-30\)",
    ),
    ("walk-rough:\n  duration_s: 0\n", r"walk-rough\.duration_s must be positive \(0\)"),
    (
        "walk-rough:\n  noise: {enabeld: false}\n",
        r"unknown key walk-rough\.noise\.enabeld; known keys there: enabled",
    ),
    ("walk-rough:\n  stiffness: [800]\n", r"unknown key walk-rough\.stiffness"),
    ("defaults:\n  free_s: 2\n", r"unknown key defaults\.free_s"),
    ("walkrough:\n  seed: 2\n", r"unknown section walkrough; sections are defaults, walk-rough"),
    ("walk-rough:\n  gains: {k: [1, 2, 3]}\n", r"walk-rough\.gains\.k needs 6 values, got 3"),
    ("walk-rough:\n  noise: {enabled: 1}\n", r"walk-rough\.noise\.enabled must be a bool"),
    ("walk-rough:\n  duration_s: ten\n", r"walk-rough\.duration_s must be a number \('ten'\)"),
    ("walk-rough:\n  duration_s: null\n", r"walk-rough\.duration_s must be a number"),
    ("walk-rough:\n  seed: 1.5\n", r"walk-rough\.seed must be a whole number"),
    ("walk-rough:\n  rate_hz: 300\n", r"walk-rough\.rate_hz must be a rate whose period"),
    (
        "walk-rough:\n  touchdown: {pattern: [0, 0, 2, 0, 0, 0]}\n",
        r"touchdown\.pattern must be between 0 and 1",
    ),
    (
        "walk-rough:\n  step_forces: [{axis: q, start_s: 1, duration_s: 1, force: 1}]\n",
        r"step_forces\[0\]\.axis must be one of x, y, z",
    ),
    (
        "walk-rough:\n  step_forces: [{axis: x, start_s: 1}]\n",
        r"step_forces\[0\] lacks duration_s, force",
    ),
    (
        "walk-rough:\n  obstacles:\n"
        "    [{axis: x, start_s: 2, end_s: 1, stiffness: 1, surface: 0, side: 1}]\n",
        r"obstacles\[0\]\.end_s must be after its start_s",
    ),
    ("identify:\n  repetitions: 0\n", r"identify\.repetitions must be a whole number >= 1"),
    ("identify:\n  stiffness: [800, -1]\n", r"identify\.stiffness must be positive \(-1\)"),
    ("crawl:\n  m_crawl: [45, 34, 0, 1, 1, 1]\n", r"crawl\.m_crawl must be positive \(0\)"),
    ("bound-change:\n  schedule: fig9\n", r"bound-change\.schedule must be fig5, fig7"),
    ("bound-change:\n  schedule: [{t_s: 0, b: [1, 2]}]\n", r"schedule\[0\]\.b must be 6 numbers"),
    ("push:\n  duration_s: 10\n", r"push\.step_forces\[0\]|push\.obstacles\[0\]"),
    ("- 1\n- 2\n", r"config must be a mapping of sections"),
    ("walk-rough: [\n", r"not valid YAML \(line"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_bad_values_name_the_key(tmp_path: Path, text: str, message: str) -> None:
    name = text.split(":")[0] if text[0].isalpha() and not text.startswith("defaults") else None
    scenario = name if name in SCENARIOS else "walk-rough"
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=message) as err:
        scenario_config(scenario, config=path)
    assert "\n" not in err.value.message
    assert err.value.message.startswith(str(path))
    assert err.value.exit_code == 2


def test_unknown_scenario_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match="known scenarios: walk-rough, identify, crawl"):
        scenario_config("walk")


def test_missing_config_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read the config file"):
        scenario_config("walk-rough", config=tmp_path / "nope.yaml")


def test_empty_config_file_changes_nothing(tmp_path: Path) -> None:
    assert scenario_config("push", config=write(tmp_path, "")) == scenario_config("push")


def test_identify_duration_may_be_null_or_a_number() -> None:
    assert scenario_config("identify")["duration_s"] is None
    assert scenario_config("identify", duration_s=30.0)["duration_s"] == 30.0
