"""Numbers in exponent form (``1e6``, ``1.0e6``, ``2E-3``, ``-1.5e+2``) are numbers in every YAML
input, as YAML 1.2 and JSON read them; PyYAML alone (YAML 1.1) reads ``1e6`` as a string."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from impplan_cli.api.check import load_check
from impplan_cli.files.plan_inputs import load_bounds, load_limits
from impplan_cli.files.scenario_config import scenario_config
from impplan_cli.files.textfile import parse_yaml
from impplan_cli.files.trials_table import read_trials_table
from impplan_cli.signals.profile import load_profile

EXPONENTS = {"1e6": 1e6, "1.0e6": 1e6, "2E-3": 2e-3, "-1.5e+2": -150.0, "+3e0": 3.0, ".5e1": 5.0}


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(("text", "number"), EXPONENTS.items())
def test_the_loader_reads_exponents_as_floats(text: str, number: float) -> None:
    assert yaml.safe_load(f"v: {text}")["v"] in (text, number)  # PyYAML alone: 1e6 is a string
    value = parse_yaml(f"v: {text}", path="x.yaml")["v"]
    assert isinstance(value, float)
    assert value == number


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("12", 12),
        ("0x1F", 31),
        ("1_000", 1000),
        ("1.5", 1.5),
        (".inf", float("inf")),
        ("'1e6'", "1e6"),
        ("1e", "1e"),
        ("e5", "e5"),
        ("1e6x", "1e6x"),
        ("x1e6", "x1e6"),
    ],
)
def test_other_scalars_keep_their_meaning(text: str, value: object) -> None:
    got = parse_yaml(f"v: {text}", path="x.yaml")["v"]
    assert got == value
    assert type(got) is type(value)


def test_limits(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "limits.yaml",
        "u_k: [1e6, 1e6, 1.0e6, 1e5, 1E5, 1e+5]\nl_d: [2E-3, 2E-3, 2E-3, 2E-3, 2E-3, 2E-3]\n",
    )
    limits = load_limits(path)
    np.testing.assert_array_equal(limits.u_k, [1e6, 1e6, 1e6, 1e5, 1e5, 1e5])
    np.testing.assert_array_equal(limits.l_d, [2e-3] * 6)


def test_bounds(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "b.yaml",
        "- {t: 0, b: [4e-2, 4e-2, 4e-2, 5e-1, 5e-1, 5e-1]}\n"
        "- {t: 1.5e1, b: [2e-2, 2e-2, 2e-2, 5e-1, 5e-1, 5e-1]}\n",
    )
    table = load_bounds(path)
    np.testing.assert_array_equal(table.t, [0.0, 15.0])
    np.testing.assert_array_equal(table.b[1], [0.02, 0.02, 0.02, 0.5, 0.5, 0.5])


def test_trials_table(tmp_path: Path) -> None:
    path = write(tmp_path, "t.yaml", "- {axis: x, start: 1e0, end: 3.5e0, k: 8e2, x0: 2e-2}\n")
    (row,) = read_trials_table(path)
    assert (row.start_s, row.end_s, row.k, row.x0) == (1.0, 3.5, 800.0, 0.02)


def test_scenario_config(tmp_path: Path) -> None:
    path = write(tmp_path, "cfg.yaml", "walk-rough:\n  duration_s: 1.2e1\n  rate_hz: 4e2\n")
    cfg = scenario_config("walk-rough", config=path)
    assert cfg["duration_s"] == 12.0
    assert cfg["rate_hz"] == 400.0


def test_check_file(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "check.yaml",
        "chain: {errors: {log: walk.mcap}}\ntolerance: {abs: 1e-10, rel: 1e-7}\n"
        "expected: {errors.x0_max.x: 2.61833e-2}\n",
    )
    data = load_check(path)
    assert data["tolerance"] == {"abs": 1e-10, "rel": 1e-7}
    assert data["expected"]["errors.x0_max.x"] == 0.0261833


def test_profile_texts_stay_texts(tmp_path: Path) -> None:
    """Profiles hold names, not numbers: a frame or field that looks like a number is refused
    with the profile's own message, not read as something else."""
    path = write(
        tmp_path, "p.yaml", "measured:\n  pose: {topic: /tf, parent: odom, child: '1e6'}\n"
    )
    assert load_profile(path).get("measured.pose").child == "1e6"  # type: ignore[union-attr]
