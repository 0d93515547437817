"""``walk-coupled`` through the chain: errors, the coupled plan over the log's Lambda(t),
replay with the full model; a per-axis plan on the diagonal, run on the same coupled loop,
does worse where the coupled design had to stiffen."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.errors import compute_errors
from impplan_cli.api.plan import LogOptions, plan
from impplan_cli.api.replay import replay_log
from impplan_cli.api.simulate import simulate
from impplan_cli.core.coupled.peaks.worst_case import worst_case
from impplan_cli.core.planning.planner import Limits, plan_schedule
from impplan_cli.core.simulation.registry import build
from impplan_cli.files.scenario_config import scenario_config
from impplan_cli.naming import AXES
from impplan_cli.signals.load import load_companions
from tests.clirun import run_cli

FREE = Limits(l_d=(0.0,) * 6, u_d=(math.inf,) * 6, l_k=(0.0,) * 6, u_k=(math.inf,) * 6)
PROFILE = "inertia: {topic: /impedance/inertia, layout: full}\n"
OVERRIDES = {
    "defaults": {"noise": {"enabled": False}},
    "walk-coupled": {"com_shift": {"start_s": 1.0, "duration_s": 0.1}},
}
CONFIG = (
    "defaults:\n  noise: {enabled: false}\n"
    "walk-coupled:\n  com_shift: {start_s: 1.0, duration_s: 0.1}\n"
)


@pytest.fixture(scope="module")
def coupled_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("walk_coupled")
    log = folder / "walk.mcap"
    simulate("walk-coupled", log, duration_s=3.0, overrides=OVERRIDES)
    profile = folder / "coupled.yaml"
    profile.write_text(PROFILE)
    return log, profile


def test_the_log_gives_back_lambda_of_t(coupled_log: tuple[Path, Path]) -> None:
    log, profile = coupled_log
    cfg = scenario_config("walk-coupled", overrides=OVERRIDES, duration_s=3.0)
    data = build("walk-coupled", cfg)
    read = load_companions(log, keys=("inertia",), profile=profile)
    assert read.inertia is not None
    assert read.source["inertia"]["layout"] == "full"
    np.testing.assert_array_equal(read.inertia.values, data.inertia.dense(0, data.n))
    np.testing.assert_allclose(read.inertia.t, data.ts * np.arange(data.n), atol=1e-12)
    truth = data.truth["inertia_matrix"]
    assert np.array_equal(read.inertia.values[0].reshape(6, 6), np.array(truth["start"]))
    assert np.array_equal(read.inertia.values[-1].reshape(6, 6), np.array(truth["end"]))
    assert not np.array_equal(np.array(truth["start"]), np.array(truth["end"]))
    # the errors the log gives are the truth's (noise off)
    errors = compute_errors(log)
    np.testing.assert_allclose(errors.x0_max, data.truth["x0_max"], rtol=1e-9)


def _diagonal(values: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros((n, 6, 6))
    out[:, np.arange(6), np.arange(6)] = np.broadcast_to(values, (n, 6))
    return out


def test_coupled_plan_passes_where_the_per_axis_plan_does_worse(
    coupled_log: tuple[Path, Path],
) -> None:
    log, profile = coupled_log
    errors = compute_errors(log)
    x0, xd = np.asarray(errors.x0_max), np.asarray(errors.xdot0_max)
    b = 2.0 * x0
    result = plan(errors=errors, inertia_log=log, b=b, limits=FREE, log_options=LogOptions(profile))
    s = result.schedule
    assert s.matrices is not None
    assert result.coupled is not None
    assert result.coupled["designs"] > 1
    lam = s.matrix("Lambda")
    # the per-axis plan for m = diag(Lambda(t)) on the same grid, run on the coupled loop
    axis = plan_schedule(s.m, s.b, x0_max=x0, xdot0_max=xd, ts=s.ts, t=s.t, limits=FREE, inputs={})
    n = len(s)
    d_axis = np.ascontiguousarray(np.broadcast_to(axis.d, (n, 6)))
    k_axis = np.ascontiguousarray(np.broadcast_to(axis.k, (n, 6)))
    per_axis = dataclasses.replace(
        s,
        d=d_axis,
        k=k_axis,
        matrices={"K": _diagonal(k_axis, n), "D": _diagonal(d_axis, n), "Lambda": lam},
        peak=None,
        feasible=None,
        limit=None,
    )
    # Theory first: the exact worst case of the per-axis gains on the coupled loop leaves b
    # on every axis, the coupled design's is b.
    over = worst_case(lam[0], np.diag(k_axis[0]), np.diag(d_axis[0]), x0, xd).peak / b
    assert np.all(over > 1.0)
    np.testing.assert_allclose(s.peak[s.limit == 0] / s.b[s.limit == 0], 1.0, rtol=1e-7)

    coupled_run = replay_log(log, schedule=s, profile=profile, limits=FREE, reconstruction="zoh")
    axis_run = replay_log(
        log, schedule=per_axis, profile=profile, limits=FREE, reconstruction="zoh"
    )
    assert coupled_run.inputs["coupled"]
    assert axis_run.inputs["coupled"]
    # the model is exact and the log noise-free: the replay reproduces the log
    assert np.all(coupled_run.reconstruction_fit > 99.9)
    assert coupled_run.verdict.verdict == "pass", coupled_run.verdict
    ratio_coupled = coupled_run.schedule_run.bounds.max_abs_error / b
    ratio_axis = axis_run.schedule_run.bounds.max_abs_error / b
    assert np.all(ratio_coupled < 1.0)
    # Where the coupled design stiffened most (K_ii over the per-axis k), the per-axis
    # gains let the walking disturbance through further.
    k_ratio = np.array([result.coupled["k_ratio"][a][0] for a in AXES])
    stiffened = k_ratio > 1.25
    assert stiffened.any()
    assert np.all(ratio_axis[stiffened] > ratio_coupled[stiffened]), (ratio_axis, ratio_coupled)
    worst = int(np.argmax(k_ratio))
    assert ratio_axis[worst] > 1.1 * ratio_coupled[worst]


def test_the_chain_runs_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(CONFIG)
    profile = tmp_path / "coupled.yaml"
    profile.write_text(PROFILE)
    log = tmp_path / "walk.mcap"
    code, _, err = run_cli(
        ["simulate", "walk-coupled", "-o", str(log), "--duration", "2", "--config", str(cfg)],
        capsys,
    )
    assert code == 0, err
    code, _, err = run_cli(["errors", str(log), "-o", str(tmp_path / "errors.json")], capsys)
    assert code == 0, err
    x0 = json.loads((tmp_path / "errors.json").read_text())["x0_max"]
    b = ",".join(f"{2 * x0[a]:.6g}" for a in AXES)
    schedule = tmp_path / "schedule.json"
    args = ["plan", "--errors", str(tmp_path / "errors.json"), "--inertia-log", str(log)]
    args += ["--profile", str(profile), "--b", b, "-o", str(schedule), "--json"]
    code, out, err = run_cli(args, capsys)
    assert code == 0, err
    planned = json.loads(out)
    assert planned["coupled"]["designs"] > 1
    assert planned["inputs"]["inertia"]["source"]["layout"] == "full"
    assert "matrices" in json.loads(schedule.read_text())
    args = ["replay", str(log), "--schedule", str(schedule), "--profile", str(profile)]
    code, out, err = run_cli([*args, "--json"], capsys)
    assert code == 0, err
    replayed = json.loads(out)
    assert replayed["inputs"]["coupled"] is True
    assert replayed["verdict"] == "pass", replayed["reason"]


def test_intrinsic_damping_is_planned_for_and_replayed(tmp_path: Path) -> None:
    """A robot with intrinsic damping: the coupled plan subtracts it (the controller's D is
    the total less diag(d_intrinsic), positive definite), and the replay of the total loop
    reproduces the log and keeps b."""
    d_int = [50.4885, 64.4859, 75.6533, 0.3, 0.5, 0.5]
    over = {
        "defaults": {"noise": {"enabled": False}},
        "walk-coupled": {
            "com_shift": {"start_s": 0.5, "duration_s": 0.1},
            "robot": {"d_intrinsic": d_int},
        },
    }
    log = tmp_path / "damped.mcap"
    simulate("walk-coupled", log, duration_s=2.0, overrides=over)
    profile = tmp_path / "coupled.yaml"
    profile.write_text(PROFILE)
    errors = compute_errors(log)
    b = 2.0 * np.asarray(errors.x0_max)
    opts = LogOptions(profile)
    s = plan(
        errors=errors, inertia_log=log, b=b, limits=FREE, d_intrinsic=d_int, log_options=opts
    ).schedule
    assert s.d_intrinsic is not None
    assert np.all(np.linalg.eigvalsh(s.matrix("D"))[:, 0] > 0)
    run = replay_log(log, schedule=s, profile=profile, limits=FREE, reconstruction="zoh")
    assert np.all(run.reconstruction_fit > 99.9)  # the log's loop is the replay's: total D
    assert run.inputs["stability"]["check"] == "lyapunov"
    assert run.verdict.verdict == "pass", run.verdict
