"""Replay checks a coupled schedule's stability with the plan's own Lyapunov condition when
the schedule stores its ``eps`` (in every schedule format), falls back to eq. 24 on the
diagonals with a warning when it does not, and fails a schedule edited to break it."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.plan import LogOptions, plan
from impplan_cli.api.replay import replay_log
from impplan_cli.api.simulate import simulate
from impplan_cli.core.coupled.stability import lyapunov_decrease, schedule_decrease
from impplan_cli.core.planning.planner import Limits
from impplan_cli.errors import ConfigError
from impplan_cli.files.schedule_read import read_schedule
from impplan_cli.files.schedule_write import write_schedule
from tests.core.coupled.example import FREE as FREE_LIMITS
from tests.core.coupled.example import X0, XDOT0, schedule_inputs

FREE = Limits(l_d=(0.0,) * 6, u_d=(math.inf,) * 6, l_k=(0.0,) * 6, u_k=(math.inf,) * 6)


def test_the_run_wise_decrease_is_the_step_by_step_one() -> None:
    from impplan_cli.core.coupled.series import plan_series

    lam, b = schedule_inputs()
    s = plan_series(lam, b, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, limits=FREE_LIMITS)
    full = lyapunov_decrease(s.lam, s.K, s.D, 0.0025, s.eps)
    runs = schedule_decrease(s.lam, s.K, s.D, 0.0025, s.eps)
    np.testing.assert_allclose(runs, full, rtol=1e-12, atol=1e-15)
    assert np.all(runs < 0)
    # a stiffness drop at one step makes V grow there, and only there
    K = s.K.copy()
    K[100:] *= 0.2
    bad = schedule_decrease(s.lam, K, s.D, 0.0025, s.eps)
    np.testing.assert_allclose(bad, lyapunov_decrease(s.lam, K, s.D, 0.0025, s.eps), rtol=1e-12)
    assert bad[99] > 0
    assert np.all(np.delete(bad, 99) < 0)


@pytest.fixture(scope="module")
def coupled(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    folder = tmp_path_factory.mktemp("lyapunov")
    log = folder / "walk.mcap"
    over = {
        "defaults": {"noise": {"enabled": False}},
        "walk-coupled": {"com_shift": {"start_s": 0.5, "duration_s": 0.1}},
    }
    simulate("walk-coupled", log, duration_s=1.5, overrides=over)
    profile = folder / "coupled.yaml"
    profile.write_text("inertia: {topic: /impedance/inertia, layout: full}\n")
    x0 = [0.02, 0.012, 0.008, 0.012, 0.012, 0.012]
    xd = [0.2, 0.15, 0.07, 0.6, 0.4, 0.3]
    result = plan(
        x0_max=x0,
        xdot0_max=xd,
        inertia_log=log,
        b=[2 * v for v in x0],
        limits=FREE,
        log_options=LogOptions(profile),
    )
    schedule = folder / "schedule.json"
    result.write(schedule)
    return log, profile, schedule


@pytest.mark.parametrize("suffix", [".json", ".npz", ".mcap"])
def test_every_format_keeps_eps_and_replay_checks_the_plans_condition(
    coupled: tuple[Path, Path, Path], tmp_path: Path, suffix: str
) -> None:
    log, profile, schedule = coupled
    s = read_schedule(schedule)
    eps = s.inputs["lyapunov"]["eps"]
    assert eps > 0
    path = write_schedule(s, tmp_path / f"s{suffix}")
    back = read_schedule(path)
    assert back.inputs["lyapunov"] == s.inputs["lyapunov"]
    result = replay_log(log, schedule=path, profile=profile, limits=FREE, reconstruction="zoh")
    about = result.inputs["stability"]
    assert about["check"] == "lyapunov"
    assert about["eps"] == eps
    assert about["violated_steps"] == 0
    assert about["max_decrease"] < 0
    assert np.all(result.stability_ok)
    np.testing.assert_allclose(result.stability_min_slack, -about["max_decrease"])
    assert not any("Lyapunov parameter" in w for w in result.warnings)
    assert result.verdict.verdict == "pass", result.verdict


def _edited(schedule: Path, out: Path, edit: object) -> Path:
    data = json.loads(schedule.read_text())
    edit(data)  # type: ignore[operator]
    out.write_text(json.dumps(data))
    return out


def test_a_schedule_without_eps_falls_back_to_eq24_with_a_note(
    coupled: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    log, profile, schedule = coupled
    older = _edited(schedule, tmp_path / "old.json", lambda d: d["inputs"].pop("lyapunov"))
    result = replay_log(log, schedule=older, profile=profile, limits=FREE, reconstruction="zoh")
    assert result.inputs["stability"]["check"] == "eq24"
    assert any("eq. 24 on the diagonals" in w for w in result.warnings)
    assert result.to_json()["inputs"]["stability"]["check"] == "eq24"


def test_a_stiffness_drop_breaks_the_condition_and_fails(
    coupled: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    log, profile, schedule = coupled

    def soften(data: dict) -> None:  # type: ignore[type-arg]
        K = np.array(data["matrices"]["K"], float)
        if len(K) == 1:
            K = np.repeat(K, len(data["t"]), axis=0)
        at = len(K) // 2
        K[at:] *= 0.2  # the stiffness falls at once to a fifth: V grows over that step
        data["matrices"]["K"] = K.tolist()
        for j, axis in enumerate(data["axes"]):
            data["axes"][axis]["k"] = K[:, j, j].tolist()

    broken = _edited(schedule, tmp_path / "broken.json", soften)
    result = replay_log(log, schedule=broken, profile=profile, limits=FREE, reconstruction="zoh")
    about = result.inputs["stability"]
    assert about["check"] == "lyapunov"
    assert about["violated_steps"] >= 1
    assert about["max_decrease"] > 0
    s = read_schedule(broken)
    assert about["first_violated_t"] == pytest.approx(float(s.t[len(s.t) // 2 - 1]))
    assert result.verdict.verdict == "fail"
    assert not result.stability_ok.any()
    assert "Lyapunov condition fails" in result.axis_verdicts[0].reason


def test_a_bad_eps_is_one_line_naming_the_file(
    coupled: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    log, profile, schedule = coupled

    def spoil(data: dict) -> None:  # type: ignore[type-arg]
        data["inputs"]["lyapunov"]["eps"] = -1.0

    bad = _edited(schedule, tmp_path / "bad.json", spoil)
    with pytest.raises(ConfigError, match=r"lyapunov\.eps must be a positive") as err:
        replay_log(log, schedule=bad, profile=profile, limits=FREE)
    assert "bad.json" in err.value.message
