"""The sample-log regression (`impplan check` on sample_logs/expected) and the check tool itself."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from impplan_cli.api.check import check
from impplan_cli.api.errors import compute_errors
from impplan_cli.api.simulate import simulate
from impplan_cli.report.jsonout import dumps
from tests.clirun import run_cli as run

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "sample_logs" / "expected" / "sample_logs.json"


def test_sample_logs_regression() -> None:
    """Every figure of the chain on the shipped sample logs is as recorded."""
    result = check(SHIPPED)
    assert result.actual, "the chain produced no figures"
    moved = [(d.name, d.expected, d.actual, d.status) for d in result.diffs if not d.ok]
    assert moved == []
    assert {
        "errors.x0_max.x",
        "identify.x.d_intrinsic",
        "plan.x.d_min",
        "replay.push-ros2-mcap.y.max_abs_error",
    } <= set(result.actual)


def _local_copy(tmp_path: Path, **chain_changes: object) -> Path:
    spec = json.loads(SHIPPED.read_text())
    base = SHIPPED.parent

    def absolute(p: str) -> str:
        return str((base / p).resolve())

    chain = spec["chain"]
    chain["errors"]["log"] = absolute(chain["errors"]["log"])
    chain["identify"]["logs"] = [absolute(p) for p in chain["identify"]["logs"]]
    chain["plan"]["inertia_log"] = absolute(chain["plan"]["inertia_log"])
    for step in chain["replay"]:
        step["log"] = absolute(step["log"])
    for key, value in chain_changes.items():
        step_name, _, field = key.partition("__")
        chain[step_name][field] = value
    path = tmp_path / "check.json"
    path.write_text(json.dumps(spec))
    return path


def test_perturbed_parameter_fails_with_a_readable_diff(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _local_copy(tmp_path, plan__b=[0.03, 0.04, 0.04, 0.5236, 0.5236, 0.5236])
    code, out, err = run(["check", str(path)], capsys)
    assert code == 1
    assert "figures that moved" in out
    assert "plan.x.d_min" in out
    assert "outside tolerance" in err
    assert "moved" in out
    assert err.startswith("Error: ")
    assert "--update" in err
    # Only x moved: y's plan is untouched.
    assert "plan.y.d_min" not in out


def test_perturbed_log_fails(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "walk-seed2.mcap"
    simulate("walk-rough", other, seed=2, duration_s=12.0)
    path = _local_copy(tmp_path, errors__log=str(other))
    code, out, _ = run(["check", str(path), "--json"], capsys)
    assert code == 1
    js = json.loads(out)
    assert "errors.x0_max.x" in js["failed"]
    row = next(r for r in js["changed"] if r["name"] == "errors.x0_max.x")
    assert row["delta"] == pytest.approx(row["actual"] - row["expected"])


def test_zero_tolerance_on_unchanged_figures_passes_and_update(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _local_copy(tmp_path)
    spec = json.loads(path.read_text())
    spec["tolerance"] = {"abs": 0.0, "rel": 0.0}
    path.write_text(json.dumps(spec))
    code, out, _ = run(["check", str(path)], capsys)
    assert code == 0, out
    assert "as expected" in out
    # A new figure fails until it is recorded with --update.
    spec["expected"].pop("errors.samples")
    spec["expected"]["errors.obsolete"] = 1.0
    spec["expected"]["plan.feasible"] = not spec["expected"]["plan.feasible"]
    path.write_text(json.dumps(spec))
    code, out, err = run(["check", str(path)], capsys)
    assert code == 1
    total = len(spec["expected"]) + 1  # the figures computed, and the one no longer computed
    assert (
        f"{total - 3} of {total} figures within tolerance; 1 outside tolerance, "
        "1 new (no expected value), 1 missing (expected, not computed)" in out
    )
    assert f"3 of {total} figures fail the check: 1 outside tolerance, 1 new" in err
    row = next(line for line in out.splitlines() if line.lstrip().startswith("plan.feasible "))
    assert "exact" in row  # a boolean has no tolerance
    code, _, err = run(["check", str(path), "--update"], capsys)
    assert code == 0
    assert "3 figure(s) changed" in err
    updated = json.loads(path.read_text())["expected"]
    assert "errors.samples" in updated
    assert "errors.obsolete" not in updated
    assert check(path).passed


def test_replay_fit_check_is_recorded(tmp_path: Path) -> None:
    """A replay step's min_fit reaches the replay: at 100 % no fit of a noisy log reaches it,
    but the walking log's residuals are its noise, so every axis stays trusted (fit_ok) and
    the figures do not move."""
    path = _local_copy(tmp_path)
    spec = json.loads(path.read_text())
    step = spec["chain"]["replay"][0]
    step["min_fit"] = 100.0
    spec["chain"]["replay"] = [step]
    path.write_text(json.dumps(spec))
    result = check(path)
    for axis in ("x", "y", "yaw"):
        assert result.actual[f"replay.walk-rough.{axis}.fit_ok"] is True
        assert result.actual[f"replay.walk-rough.{axis}.reconstruction_fit_percent"] < 100.0
    assert result.actual["replay.walk-rough.x.limits_ok"] is True
    assert not [d.name for d in result.diffs if not d.ok and d.name.startswith("replay.walk")]


def test_replay_steps_need_distinct_names(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Two logs of one stem (walk.mcap, walk.bag) would give one set of figures."""
    path = tmp_path / "check.json"
    steps = [{"log": "a/walk.mcap"}, {"log": "b/walk.bag"}]
    path.write_text(json.dumps({"chain": {"replay": steps}}))
    code, _, err = run(["check", str(path)], capsys)
    assert code == 2
    assert "two replay steps are named 'walk'" in err
    assert "a/walk.mcap and b/walk.bag" in err
    assert "distinct 'name'" in err
    for bad in ("", "x.y", 3):
        path.write_text(json.dumps({"chain": {"replay": [{"log": "w.mcap", "name": bad}]}}))
        code, _, err = run(["check", str(path)], capsys)
        assert code == 2
        assert "'name' without dots" in err


def test_plan_step_takes_values_keyed_by_axis(tmp_path: Path) -> None:
    """A plan step's x0_max and xdot0_max may be keyed by axis, as `impplan errors` writes them."""
    spec = json.loads(SHIPPED.read_text())
    log = str((SHIPPED.parent / spec["chain"]["errors"]["log"]).resolve())
    errors = json.loads(dumps(compute_errors(log).to_json()))
    plan_step = {
        "x0_max": errors["x0_max"],
        "xdot0_max": list(errors["xdot0_max"].values()),
        "inertia": [30, 30, 30, 0.6, 1.6, 1.8],
        "b": [0.04, 0.04, 0.04, 0.5236, 0.5236, 0.5236],
    }
    path = tmp_path / "check.json"
    path.write_text(json.dumps({"chain": {"plan": plan_step}}))
    keyed = check(path).actual
    plan_step["x0_max"] = list(errors["x0_max"].values())
    path.write_text(json.dumps({"chain": {"plan": plan_step}}))
    assert check(path).actual == keyed
    assert keyed["plan.feasible"] is True


def test_bad_check_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"chain": {"errrors": {}}}))
    code, _, err = run(["check", str(bad)], capsys)
    assert code == 2
    assert "unknown step" in err
    bad.write_text("[1, 2]")
    code, _, err = run(["check", str(bad)], capsys)
    assert code == 2
    assert "'chain'" in err


def test_tolerance_matching_no_figure_is_warned_about(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = json.loads(SHIPPED.read_text())
    log = str((SHIPPED.parent / spec["chain"]["errors"]["log"]).resolve())
    path = tmp_path / "check.json"
    path.write_text(
        json.dumps(
            {
                "chain": {"errors": {"log": log}},
                "tolerances": {"errors.x0_max.*": {"rel": 1e-6}, "erors.x0_max.*": {"rel": 1}},
                "expected": {},
            }
        )
    )
    result = check(path)
    assert len(result.warnings) == 1
    assert "'erors.x0_max.*' matches no figure" in result.warnings[0]
    code, out, err = run(["check", str(path), "--json"], capsys)
    assert code == 1  # every figure is new
    assert json.loads(out)["warnings"] == list(result.warnings)
    assert "warning: the tolerance for 'erors.x0_max.*'" in err
    assert "errors.x0_max.*'" not in err.replace("'erors.x0_max.*'", "")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"chain": {"errors": {"log": "w.mcap", "percentil": 50}}},
            "unknown option in the check's 'errors' step",
        ),
        (
            {"chain": {"replay": [{"log": "w.mcap", "comapre": ["low"]}]}},
            "unknown option in the check's 'replay'",
        ),
        ({"chain": {"replay": {"log": "w.mcap"}}}, "'replay' must be a list of mappings"),
        (
            {"chain": {"errors": {}}, "expected": {"errors.x0_max.x": "abc"}},
            "must be a finite number or a boolean",
        ),
        (
            {"chain": {"errors": {}}, "expected": {"errors.x0_max.x": None}},
            "must be a finite number or a boolean",
        ),
        ({"chain": {"errors": {}}, "expected": []}, "'expected' must map figure names"),
        ({"chain": {"plan": {"margin": "abc"}}}, "needs a number in [0, 1) for 'margin'"),
        ({"chain": {"plan": {"ts": "0.01"}}}, "needs a number > 0 for 'ts'"),
        ({"chain": {"plan": {"ts": -1}}}, "needs a number > 0 for 'ts'"),
        ({"chain": {"plan": {"zeta": True}}}, "needs a number > 0 for 'zeta'"),
        ({"chain": {"plan": {"mdot": [1, 2]}}}, "one or six numbers for 'mdot'"),
        ({"chain": {"plan": {"margin": 1.0}}}, "needs a number in [0, 1) for 'margin'"),
        (
            {"chain": {"replay": [{"log": "w.mcap", "min_fit": True}]}},
            "needs a percentage in [0, 100] for 'min_fit'",
        ),
        (
            {"chain": {"replay": [{"log": "w.mcap", "min_fit": "80"}]}},
            "needs a percentage in [0, 100] for 'min_fit'",
        ),
    ],
)
def test_check_file_mistakes_are_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: dict[str, object], message: str
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(change))
    code, _, err = run(["check", str(bad)], capsys)
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1


def test_a_boolean_against_a_number_has_no_delta() -> None:
    from impplan_cli.api.check import compare

    (diff,) = compare({"plan.feasible": True}, {"plan.feasible": 0.03}, {})
    assert diff.status == "moved"
    assert diff.delta is None


def test_the_errors_steps_warnings_are_passed_on(tmp_path: Path) -> None:
    short = tmp_path / "short.mcap"
    simulate("walk-rough", short, seed=1, duration_s=0.5)
    path = tmp_path / "check.json"
    path.write_text(json.dumps({"chain": {"errors": {"log": str(short)}}, "expected": {}}))
    (warning,) = check(path).warnings
    assert warning.startswith("errors step: the window holds")


def test_a_plan_step_takes_zeta_and_margin(tmp_path: Path) -> None:
    """A plan made with --zeta can be regression-checked: the check's figures are the command's."""
    from impplan_cli.api.plan import plan

    x0, xd = [0.01] * 6, [0.3] * 6
    step = {"x0_max": x0, "xdot0_max": xd, "inertia": [30, 30, 30, 0.6, 1.6, 1.8], "b": [0.03] * 6}
    path = tmp_path / "check.json"
    path.write_text(json.dumps({"chain": {"plan": {**step, "zeta": 0.7}}, "expected": {}}))
    figures = check(path).actual
    direct = plan(**{**step, "zeta": 0.7}).axis_summary()  # type: ignore[arg-type]
    assert figures["plan.x.d_max"] == direct["x"]["d"][1]
    assert figures["plan.x.k_max"] == direct["x"]["k"][1]
    assert figures["plan.x.d_max"] != plan(**step).axis_summary()["x"]["d"][1]  # type: ignore[arg-type]


def test_a_replay_step_takes_min_fit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The check's replay step passes its min_fit to the replay."""
    import impplan_cli.api.replay as replay_api

    seen: list[object] = []
    real = replay_api.replay_log

    def spy(*args: Any, **kwargs: Any) -> Any:
        seen.append(kwargs.get("min_fit"))
        return real(*args, **kwargs)

    monkeypatch.setattr(replay_api, "replay_log", spy)
    path = _local_copy(tmp_path)
    spec = json.loads(path.read_text())
    spec["chain"]["replay"][0]["min_fit"] = 90.0
    path.write_text(json.dumps(spec))
    check(path)
    assert seen[0] == 90.0
