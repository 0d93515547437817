"""``plan`` with the full coupled inertia: the schedule's diagonals are the coupled design's,
the matrices ride along, and a bad matrix file is one line naming it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.plan import plan
from impplan_cli.core.coupled.design import design_gains
from impplan_cli.core.coupled.peaks.worst_case import worst_case
from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES
from tests.clirun import run_cli
from tests.core.coupled.example import FREE, X0, XDOT0, B, base_inertia

BOX = {"x0_max": X0, "xdot0_max": XDOT0}


def test_constant_plan_is_the_coupled_design_and_says_how_it_differs() -> None:
    lam = base_inertia()
    result = plan(inertia_matrix=lam, b=B, limits=FREE, **BOX)
    s = result.schedule
    assert s.matrices is not None
    assert len(s) == 1
    g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE)
    np.testing.assert_allclose(s.matrices["K"][0], g.K, rtol=1e-12)
    np.testing.assert_allclose(s.matrices["D"][0], g.D, rtol=1e-12)
    np.testing.assert_allclose(s.matrices["Lambda"][0], lam, rtol=1e-15)
    assert np.array_equal(s.d[0], np.diagonal(s.matrices["D"][0]))
    assert np.array_equal(s.k[0], np.diagonal(s.matrices["K"][0]))
    assert np.array_equal(s.m[0], np.diagonal(lam))
    # every axis' guaranteed peak on the coupled loop is b (no limit holds one)
    peak = worst_case(lam, s.matrices["K"][0], s.matrices["D"][0], X0, XDOT0).peak
    np.testing.assert_allclose(peak, B, rtol=1e-8)
    np.testing.assert_allclose(s.peak[0], B, rtol=1e-8)
    assert result.feasible
    assert result.coupled is not None
    over = result.coupled["axis_peak_over_b"]
    assert over["yaw"] > 2.0  # the per-axis gains leave the bound on the coupled loop
    assert result.coupled["k_ratio"]["pitch"][0] == pytest.approx(g.k_ratio[4], rel=1e-12)
    assert any(w.startswith("coupled inertia:") for w in result.warnings)
    out = result.to_json()
    assert out["coupled"]["d_ratio"]["yaw"][1] == pytest.approx(g.d_ratio[5], rel=1e-12)


def test_diagonal_matrix_plans_as_per_axis() -> None:
    m = np.array([30.0, 30.0, 30.0, 0.6, 1.6, 1.8])
    coupled = plan(inertia_matrix=np.diag(m), b=B, **BOX).schedule
    axis = plan(inertia=m, b=B, **BOX).schedule
    for name in ("d", "k", "peak"):
        np.testing.assert_allclose(getattr(coupled, name), getattr(axis, name), rtol=1e-9)
    assert np.array_equal(coupled.limit, axis.limit)


def test_series_over_a_bounds_table(tmp_path: Path) -> None:
    table = tmp_path / "b.yaml"
    table.write_text(
        "- {t: 0.0, b: [0.04, 0.04, 0.04, 0.1, 0.1, 0.1]}\n"
        "- {t: 0.01, b: [0.03, 0.04, 0.04, 0.08, 0.1, 0.1]}\n"
    )
    lam_file = tmp_path / "lam.yaml"
    lam_file.write_text(json.dumps(base_inertia().tolist()))  # JSON is YAML
    result = plan(inertia_matrix=lam_file, bounds=table, duration=0.02, limits=FREE, **BOX)
    s = result.schedule
    assert len(s) == 9
    assert s.matrices is not None
    assert s.matrices["Lambda"].shape == (1, 6, 6)
    assert s.matrices["K"].shape == (9, 6, 6)
    assert np.array_equal(s.k, np.diagonal(s.matrices["K"], axis1=1, axis2=2))
    np.testing.assert_allclose(s.peak[s.limit[:, 0] == 0], s.b[s.limit[:, 0] == 0], rtol=1e-8)
    assert result.coupled is not None
    assert result.coupled["designs"] == 2
    assert s.inputs["inertia"]["matrix_file"] == str(lam_file)


def test_inertia_given_twice_is_refused() -> None:
    with pytest.raises(ConfigError, match="give the inertia once"):
        plan(inertia_matrix=base_inertia(), inertia=[1] * 6, b=B, **BOX)
    with pytest.raises(ConfigError, match="takes no --mdot"):
        plan(inertia_matrix=base_inertia(), mdot=[1] * 6, b=B, **BOX)


def _bad(text: str) -> str:
    lam = base_inertia()
    return {
        "not 6x6": "[[1, 0], [0, 1]]",
        "a string": json.dumps([[*row[:5], "heavy"] for row in lam.tolist()]),
        "not symmetric": json.dumps((lam + np.triu(np.ones((6, 6)), 1)).tolist()),
        "not positive definite": json.dumps((lam - 40 * np.eye(6)).tolist()),
        "not YAML": "[[1, 2\n",
    }[text]


@pytest.mark.parametrize(
    ("problem", "said"),
    [
        ("not 6x6", "must be 6x6"),
        ("a string", "must be numbers"),
        ("not symmetric", "is not symmetric"),
        ("not positive definite", "is not positive definite"),
        ("not YAML", "not valid YAML"),
    ],
)
def test_bad_matrix_file_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], problem: str, said: str
) -> None:
    path = tmp_path / "lam.yaml"
    path.write_text(_bad(problem))
    six = ",".join
    args = ["plan", "--inertia-matrix", str(path), "--b", six(map(str, B))]
    args += ["--x0-max", six(map(str, X0)), "--xdot0-max", six(map(str, XDOT0))]
    code, _out, err = run_cli(args, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert str(path) in lines[0], err
    assert said in lines[0], err


def test_cli_shows_the_comparison(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "lam.json"
    path.write_text(json.dumps(base_inertia().tolist()))
    six = ",".join
    args = ["plan", "--inertia-matrix", str(path), "--b", six(map(str, B))]
    args += ["--x0-max", six(map(str, X0)), "--xdot0-max", six(map(str, XDOT0))]
    code, out, err = run_cli(args, capsys)
    assert code == 0, err
    assert "coupled inertia" in out
    assert "coupled inertia:" in err
    for axis in AXES:
        assert axis in out


def test_cli_refuses_a_coupled_csv_before_planning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "lam.json"
    path.write_text(json.dumps(base_inertia().tolist()))
    six = ",".join
    out_csv = tmp_path / "s.csv"
    args = ["plan", "--inertia-matrix", str(path), "--b", six(map(str, B)), "-o", str(out_csv)]
    args += ["--x0-max", six(map(str, X0)), "--xdot0-max", six(map(str, XDOT0))]
    code, _out, err = run_cli(args, capsys)
    assert code == 2
    assert err.strip().count("\n") == 0
    assert "CSV holds per-axis schedules; write .json, .npz or .mcap" in err
    assert not out_csv.exists()
