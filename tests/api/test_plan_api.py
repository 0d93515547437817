"""``plan`` from a notebook: results passed in memory give the schedule their files give."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.errors import compute_errors
from impplan_cli.api.identify import identify
from impplan_cli.api.plan import plan
from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES
from impplan_cli.report.jsonout import dumps

SAMPLES = Path(__file__).parents[2] / "sample_logs"
ARGS = {"inertia": [30, 30, 30, 0.6, 1.6, 1.8], "b": [0.04] * 3 + [0.5236] * 3}


def test_results_in_memory_plan_as_their_files(tmp_path: Path) -> None:
    errors = compute_errors(SAMPLES / "walk-rough.mcap")
    ident = identify(SAMPLES / "identify.mcap")
    (tmp_path / "e.json").write_text(dumps(errors.to_json()))
    (tmp_path / "i.json").write_text(dumps(ident.to_json()))
    from_files = plan(errors=tmp_path / "e.json", identified=tmp_path / "i.json", **ARGS)
    in_memory = plan(errors=errors, identified=ident, **ARGS)
    d_int = [ident.axes[a].best.d_intrinsic if a in ident.axes else 0.0 for a in "xyz"] + [0.0] * 3
    direct = plan(x0_max=errors.x0_max, xdot0_max=errors.xdot0_max, d_intrinsic=d_int, **ARGS)
    for other in (in_memory, direct):
        assert np.array_equal(other.schedule.d, from_files.schedule.d)
        assert np.array_equal(other.schedule.k, from_files.schedule.k)
    # In memory there is no file: the results' own logs name the sources.
    disturbance = in_memory.schedule.inputs["disturbance"]
    assert from_files.schedule.inputs["disturbance"] == {
        **disturbance,
        "errors": str(tmp_path / "e.json"),
    }
    identified = in_memory.schedule.inputs["identified"]
    assert identified["logs"] == [str(SAMPLES / "identify.mcap")]
    assert "file" not in identified
    assert from_files.schedule.inputs["identified"]["file"] == str(tmp_path / "i.json")
    assert disturbance["log"] == str(SAMPLES / "walk-rough.mcap")
    assert disturbance["frame"] == "world"
    assert disturbance["window"] == list(errors.window)
    json.dumps(in_memory.to_json(), allow_nan=False)
    # A notebook cell ending in a result shows a line, not every array.
    for result in (errors, ident, in_memory):
        assert len(repr(result)) < 600, repr(result)
    assert f"x {errors.x0_max[0]:.4g} m" in repr(errors)
    assert f"d_intrinsic {ident.axes['z'].best.d_intrinsic:.4g} N s/m" in repr(ident)
    assert "feasible: True" in repr(in_memory)
    as_dicts = plan(errors=errors.to_json(), identified=json.loads(dumps(ident.to_json())), **ARGS)
    assert np.array_equal(as_dicts.schedule.d, from_files.schedule.d)
    with pytest.raises(ConfigError, match="identified must be a file, its JSON as a mapping"):
        plan(errors=errors, identified=42, **ARGS)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="not both"):
        plan(errors=errors, identified=ident, d_intrinsic=d_int, **ARGS)
    with pytest.raises(ConfigError, match="d_intrinsic"):
        plan(errors=errors, d_intrinsic=[1.0, 2.0], **ARGS)


def test_warnings_are_on_the_result(tmp_path: Path) -> None:
    result = plan(x0_max=[0.01] * 6, xdot0_max=[0.1] * 6, duration=1.0001, **ARGS)
    assert any("is not a multiple of ts" in w for w in result.warnings), result.warnings
    assert result.to_json()["warnings"] == result.warnings


def test_per_axis_values_may_be_keyed_by_axis() -> None:
    """Six values in axis order or a mapping axis -> value (as the JSON outputs key them)."""
    x0, xd = [0.02, 0.02, 0.01, 0.1, 0.1, 0.05], [0.2] * 3 + [1.0] * 3
    listed = plan(x0_max=x0, xdot0_max=xd, mdot=0.5, **ARGS)
    keyed = plan(
        x0_max=dict(zip(AXES, x0, strict=True)),
        xdot0_max=dict(zip(AXES, xd, strict=True)),
        inertia=dict(zip(AXES, ARGS["inertia"], strict=True)),
        b=dict(zip(AXES, ARGS["b"], strict=True)),
        mdot=dict.fromkeys(AXES, 0.5),
    )
    assert np.array_equal(listed.schedule.d, keyed.schedule.d)
    assert listed.schedule.inputs["mdot"] == {"constant": [0.5] * 6}
    for bad, match in (
        ({"x": 0.1}, "x0_max: missing axis"),
        ({**dict(zip(AXES, x0, strict=True)), "w": 1.0}, "x0_max: unknown axis"),
        ("abc", "x0_max must be six numbers"),
        ([0.1, 0.2], "x0_max needs 6 values"),
    ):
        with pytest.raises(ConfigError, match=match):
            plan(x0_max=bad, xdot0_max=xd, **ARGS)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="mdot must be one or six numbers"):
        plan(x0_max=x0, xdot0_max=xd, mdot="fast", **ARGS)  # type: ignore[arg-type]


def test_an_infeasible_plan_says_so_in_its_warnings() -> None:
    result = plan(x0_max=[0.02] * 6, xdot0_max=[0.2] * 6, **{**ARGS, "b": [0.01] + [0.5] * 5})
    assert not result.feasible
    (text,) = [w for w in result.warnings if w.startswith("b cannot be guaranteed within")]
    assert "on x on 100 % of the samples (always): b (0.01 m) is at or below x0_max" in text
    assert result.to_json()["warnings"][-1] == text
    assert plan(x0_max=[0.02] * 6, xdot0_max=[0.2] * 6, **ARGS).infeasible_warning() is None


def test_an_identification_without_some_axes_is_warned_about_per_axis(tmp_path: Path) -> None:
    errors = compute_errors(SAMPLES / "walk-rough.mcap")
    ident = identify(SAMPLES / "identify.mcap", axes="x,z")
    (tmp_path / "i.json").write_text(dumps(ident.to_json()))
    result = plan(errors=errors, identified=tmp_path / "i.json", **ARGS)
    missing = [w for w in result.warnings if "uses d_intrinsic = 0 there" in w]
    assert [w.split(" has no ")[1].split(" ")[0] for w in missing] == ["y", "roll", "pitch", "yaw"]
    assert all(str(tmp_path / "i.json") in w for w in missing)
    direct = plan(errors=errors, d_intrinsic=[50.0] * 3 + [0.0] * 3, **ARGS)
    assert not [w for w in direct.warnings if "d_intrinsic = 0" in w]
