"""Limits, bounds tables, errors and identification files: good files and every bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from impplan_cli.core.planning.planner import PAPER_L_D, PAPER_U_D, PAPER_U_K, Limits
from impplan_cli.errors import ConfigError, InputError
from impplan_cli.files.plan_inputs import (
    bounds_from_events,
    load_bounds,
    load_errors,
    load_identified,
    load_limits,
)


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_limits_defaults_and_partial_file(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "limits.yaml",
        "l_k: [100, 100, 100, 50, 50, 50]\nu_d: [500, 500, 500, .inf, 90, 90]\n",
    )
    limits = load_limits(path)
    assert limits.l_k == (100, 100, 100, 50, 50, 50)
    assert limits.u_d[3] == math.inf
    assert limits.l_d == PAPER_L_D
    assert limits.u_k == PAPER_U_K
    assert load_limits(write(tmp_path, "empty.yaml", "")) == Limits()
    assert Limits().u_d == PAPER_U_D


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("l_k: [1, 2, 3, 4, 5]\n", "l_k needs 6 values, got 5"),
        ("l_q: [1, 2, 3, 4, 5, 6]\n", "unknown key in the limits"),
        ("l_d: [500, 230, 230, 19, 36, 38]\n", "l_d > u_d on axis x"),
        ("l_k: [1, 2, 3, 4, 5, x]\n", "l_k must be numbers"),
        ("l_k: [-1, 2, 3, 4, 5, 6]\n", "l_k must be >= 0"),
        ("l_k: [.inf, 2, 3, 4, 5, 6]\n", "l_k must be finite"),
        ("- 1\n- 2\n", "must be a mapping"),
        ("l_k: [1, 2\n", "not valid YAML"),
        ("l_k: 5\n", "must be a list of six numbers"),
    ],
)
def test_bad_limits(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, "limits.yaml", text)
    with pytest.raises(ConfigError, match=message) as err:
        load_limits(path)
    assert str(path) in err.value.message
    assert "\n" not in err.value.message


def test_missing_file_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        load_limits(tmp_path / "nope.yaml")


def test_bounds_table_piecewise_constant(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "bounds.yaml",
        "- {t: 0.0, b: [0.06, 0.055, 0.05, 0.5236, 0.5236, 0.5236]}\n"
        "- {t: 38.0, b: [0.02, 0.02, 0.02, 0.5236, 0.5236, 0.5236]}\n"
        "- t: 53\n  b: [0.06, 0.055, 0.05, 0.5236, 0.5236, 0.5236]\n",
    )
    table = load_bounds(path)
    got = table.at(np.array([-1.0, 0.0, 37.999, 38.0, 52.0, 53.0, 100.0]))
    np.testing.assert_array_equal(got[:, 0], [0.06, 0.06, 0.06, 0.02, 0.02, 0.06, 0.06])
    assert table.to_json()[1] == {"t": 38.0, "b": [0.02, 0.02, 0.02, 0.5236, 0.5236, 0.5236]}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("- {t: 5, b: [1, 1, 1, 1, 1, 1]}\n- {t: 2, b: [1, 1, 1, 1, 1, 1]}\n", "out of time order"),
        ("- {t: 5, b: [1, 1, 1, 1, 1, 1]}\n- {t: 5, b: [1, 1, 1, 1, 1, 1]}\n", "out of time order"),
        ("- {t: 0, b: [1, 1, 1, 1, 1]}\n", "needs 6 values, got 5"),
        ("- {t: 0, b: [1, 1, 1, 1, 1, 0]}\n", r"bounds must be > 0 \(row 1, axis yaw\)"),
        ("- {t: 0, b: [1, 1, 1, -1, 1, 1]}\n", "bounds must be > 0"),
        ("- {t: 0, bound: [1, 1, 1, 1, 1, 1]}\n", "unknown key in bounds row 1"),
        ("- {b: [1, 1, 1, 1, 1, 1]}\n", "has no 't'"),
        ("{t: 0, b: [1, 1, 1, 1, 1, 1]}\n", "must be a list"),
        ("[]\n", "empty"),
    ],
)
def test_bad_bounds(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_bounds(write(tmp_path, "bounds.yaml", text))


def test_bounds_from_log_events() -> None:
    events = [
        SimpleNamespace(t=0.5, data={"event": "phase", "name": "walking"}),
        SimpleNamespace(t=1.0, data={"event": "bounds", "b": [0.04] * 3 + [0.5] * 3}),
        SimpleNamespace(t=2.0, data=None),
        SimpleNamespace(t=3.0, data={"event": "bounds", "b": [0.02] * 3 + [0.5] * 3}),
    ]
    table = bounds_from_events(events)
    assert table is not None
    np.testing.assert_array_equal(table.t, [1.0, 3.0])
    assert bounds_from_events(events[:1]) is None
    with pytest.raises(ConfigError, match="needs 6 values"):
        bounds_from_events([SimpleNamespace(t=1.0, data={"event": "bounds", "b": [1.0] * 5})])


def test_errors_file_from_impplan_errors(tmp_path: Path) -> None:
    axes = ["x", "y", "z", "roll", "pitch", "yaw"]
    doc = {
        "log": "walk.mcap",
        "x0_max": dict(zip(axes, [0.0218, 0.0160, 0.0057, 0.0192, 0.0097, 0.0301], strict=True)),
        "xdot0_max": [0.1729, 0.1240, 0.0635, 0.4331, 0.2396, 0.1633],
        "samples": 100,
    }
    x0, xd = load_errors(write(tmp_path, "errors.json", json.dumps(doc)))
    assert x0[0] == 0.0218
    assert xd[5] == 0.1633
    bad = dict(doc, x0_max=[0.1] * 5)
    with pytest.raises(ConfigError, match="x0_max needs 6 values, got 5"):
        load_errors(write(tmp_path, "bad.json", json.dumps(bad)))
    with pytest.raises(ConfigError, match="no 'xdot0_max'"):
        load_errors(write(tmp_path, "bad2.json", json.dumps({"x0_max": doc["x0_max"]})))
    with pytest.raises(ConfigError, match="x0_max: unknown axis"):
        load_errors(write(tmp_path, "bad3.json", json.dumps(dict(doc, x0_max={"w": 1}))))
    with pytest.raises(ConfigError, match="not valid JSON"):
        load_errors(write(tmp_path, "bad4.json", "{"))
    with pytest.raises(ConfigError, match="must be >= 0"):
        load_errors(write(tmp_path, "bad5.json", json.dumps(dict(doc, xdot0_max=[-1] * 6))))


def test_identified_file(tmp_path: Path) -> None:
    doc = {
        "axes": {
            "x": {"d_intrinsic": 50.4885, "m": 30.1, "r2": 0.99},
            "y": {"d_intrinsic": 64.4859, "m": None},
        },
        "log": "trials.mcap",
    }
    ident = load_identified(write(tmp_path, "id.json", json.dumps(doc)))
    np.testing.assert_array_equal(ident.d_intrinsic, [50.4885, 64.4859, 0, 0, 0, 0])
    assert ident.m[0] == 30.1
    assert np.isnan(ident.m[1])
    assert ident.axes == ("x", "y")
    for bad, message in [
        ({"axes": {"q": {"d_intrinsic": 1.0}}}, "unknown key in 'axes'"),
        ({"axes": {"x": {"m": 1.0}}}, "no 'd_intrinsic'"),
        ({"axes": {"x": {"d_intrinsic": -1.0}}}, "d_intrinsic of x must be >= 0"),
        ({"axes": {"x": {"d_intrinsic": 1.0, "m": 0.0}}}, "m of x must be > 0"),
        ({"axes": {"x": {"d_intrinsic": "a"}}}, "must be numbers"),
        ({"fit": {}}, "no 'axes'"),
    ]:
        with pytest.raises(ConfigError, match=message):
            load_identified(write(tmp_path, "bad.json", json.dumps(bad)))


def test_the_simulators_truth_is_a_bounds_table(tmp_path: Path) -> None:
    """`impplan simulate bound-change --truth-json` writes its bounds as {t_s, b} rows."""
    from impplan_cli.api.simulate import simulate

    truth = tmp_path / "truth.json"
    simulate("bound-change", tmp_path / "bc.mcap", duration_s=50.0, truth_json=truth)
    rows = json.loads(truth.read_text())["bounds"]
    table = load_bounds(truth)
    assert table.t.tolist() == [r["t_s"] for r in rows]
    assert table.b.tolist() == [r["b"] for r in rows]
    assert len(rows) > 1
