"""Scenarios: reference motion, disturbances, plant, and the five scenario builders."""

from __future__ import annotations

import itertools
import json
import math
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from impplan_cli.core.simulation.disturbances import Forcing, Obstacle, pulse, trot_touchdowns
from impplan_cli.core.simulation.identification_trials import trial_plan
from impplan_cli.core.simulation.plant import Plant, StepSeries, simulate_errors
from impplan_cli.core.simulation.registry import BUILDERS, build
from impplan_cli.core.simulation.scenarios import (
    FIG5_SCHEDULE,
    FIG7_SCHEDULE,
    SCENARIOS,
    TERRAIN_STREAM,
)
from impplan_cli.core.simulation.walking import measure
from impplan_cli.files.scenario_config import scenario_config
from impplan_cli.naming import AXES


def config(name: str, **sections: Any) -> dict[str, Any]:
    over: dict[str, Any] = {"defaults": {"noise": {"enabled": False}}}
    if sections:
        over[name] = sections
    return scenario_config(name, overrides=over)


# -- disturbances and the step series ------------------------------------------------------


def test_forcing_dense_views_match_a_naive_sum() -> None:
    rng = np.random.default_rng(0)
    forcing = Forcing()
    naive = np.zeros((500, 6))
    for _ in range(20):
        start, length = int(rng.integers(0, 480)), int(rng.integers(1, 60))
        force = rng.normal(size=6)
        forcing = forcing + pulse(start, length, force)
        naive[start : start + length] += force
    for lo, hi in [(0, 500), (13, 77), (450, 500), (499, 500)]:
        assert np.allclose(forcing.forces(lo, hi), naive[lo:hi], atol=1e-12)
    kicks = Forcing(kick_index=np.array([3, 3, 10]), kick=np.ones((3, 6)))
    dense = kicks.kicks(0, 12)
    assert dense[3, 0] == 2.0
    assert dense[10, 5] == 1.0
    assert dense.sum() == 18.0
    assert np.array_equal(kicks.shifted(5).kick_index, [8, 8, 15])


def test_trot_touchdowns_alternate_and_are_seeded() -> None:
    args = {
        "frequency_hz": 1.25,
        "impulse": np.ones(6),
        "pattern": np.array([0, 0, 1, 1, 0, 0.5]),
        "duration_s": 0.02,
    }
    a = trot_touchdowns(4001, 0.0025, rng=np.random.default_rng(1), **args)
    b = trot_touchdowns(4001, 0.0025, rng=np.random.default_rng(1), **args)
    assert np.array_equal(a.force, b.force)
    # two touchdowns per stride, at (j + 1/2) / (2 f)
    assert a.start.size == 25
    assert np.allclose(a.start[:3] * 0.0025, [0.2, 0.6, 1.0])
    assert np.all(a.length == 8)
    impulse = a.force * 0.02
    assert np.allclose(impulse[:, 2], [1, -1] * 12 + [1])  # pattern 1: pure alternation
    assert np.all(np.abs(impulse[:, 0]) <= 1.0)
    ideal = trot_touchdowns(
        4001, 0.0025, rng=np.random.default_rng(1), **{**args, "duration_s": 0.0}
    )
    assert ideal.start.size == 0
    assert ideal.kick_index.size == 25


def test_step_series() -> None:
    s = StepSeries.from_changes([(0, [1.0]), (5, [2.0]), (5, [3.0]), (9, [4.0])])
    assert s.dense(3, 11)[:, 0].tolist() == [1, 1, 3, 3, 3, 3, 4, 4]
    assert s.at(0).tolist() == [1.0]
    with pytest.raises(ValueError, match="starting at sample 0"):
        StepSeries(np.array([1]), np.ones((1, 1)))


# -- the reference and the measured state --------------------------------------------------


def test_reference_twist_is_the_derivative_of_the_pose() -> None:
    data = build("walk-rough", config("walk-rough", duration_s=40.0))
    ref = data.reference.sample(0, data.n)
    ts = data.ts
    # central differences are exact to O(ts^2), except at the kinks where a turn starts
    v_fd = (ref.p[2:] - ref.p[:-2]) / (2 * ts)
    dv = np.abs(v_fd - ref.v[1:-1])
    assert np.percentile(dv, 99) < 3e-5
    assert np.max(dv) < 5e-4
    rot = Rotation.from_quat(ref.q)
    w_fd = (rot[2:] * rot[:-2].inv()).as_rotvec() / (2 * ts)
    dw = np.abs(w_fd - ref.w[1:-1])
    assert np.percentile(dw, 99) < 2e-4
    assert np.max(dw) < 5e-2
    # it walks: forward speed and turns as configured
    speed = np.hypot(ref.v[:, 0], ref.v[:, 1])
    assert 0.3 < float(np.median(speed)) < 0.5
    assert abs(ref.euler[-1, 2]) > 0.0


def test_measure_recovers_the_error() -> None:
    data = build("walk-rough", config("walk-rough", duration_s=2.0))
    rng = np.random.default_rng(5)
    ref = data.reference.sample(0, 300)
    x, xdot = rng.normal(size=(300, 6)) * 0.05, rng.normal(size=(300, 6)) * 0.3
    meas = measure(ref, x, xdot)
    r_meas, r_ref = Rotation.from_quat(meas.q), Rotation.from_quat(ref.q)
    assert np.allclose(meas.p - ref.p, x[:, :3], atol=1e-15)
    assert np.allclose((r_meas * r_ref.inv()).as_rotvec(), x[:, 3:], atol=1e-13)
    assert np.allclose(r_meas.apply(meas.v_body) - ref.v, xdot[:, :3], atol=1e-13)
    assert np.allclose(r_meas.apply(meas.w_body) - ref.w, xdot[:, 3:], atol=1e-13)


def test_chunks_do_not_depend_on_their_size_and_noise_is_seeded() -> None:
    data = build("walk-rough", scenario_config("walk-rough", duration_s=5.0))
    big = list(data.chunks(8192))
    small = list(data.chunks(333))
    for field in ("p", "q", "v_body", "w_body"):
        a = np.concatenate([getattr(c.measured, field) for c in big])
        b = np.concatenate([getattr(c.measured, field) for c in small])
        assert np.array_equal(a, b)
    again = next(build("walk-rough", scenario_config("walk-rough", duration_s=5.0)).chunks())
    assert np.array_equal(again.measured.p, big[0].measured.p)
    other = next(
        build("walk-rough", scenario_config("walk-rough", duration_s=5.0, seed=2)).chunks()
    )
    assert not np.array_equal(other.measured.p, big[0].measured.p)


def test_noise_off_measures_reference_plus_error_exactly() -> None:
    data = build("walk-rough", config("walk-rough", duration_s=2.0))
    chunk = next(data.chunks())
    assert np.array_equal(chunk.measured.p, chunk.reference.p + data.errors.x[:, :3])


def test_noise_has_the_configured_spread() -> None:
    data = build("identify", scenario_config("identify", duration_s=20.0))
    chunk = next(data.chunks(8001))
    noise = chunk.measured.p - chunk.reference.p - data.errors.x[:, :3]
    assert np.std(noise) == pytest.approx(0.0005, rel=0.05)


# -- the plant -----------------------------------------------------------------------------


def test_walk_rough_error_matches_solve_ivp() -> None:
    cfg = config("walk-rough", duration_s=4.0)
    data = build("walk-rough", cfg)
    ts = data.ts
    m = np.array(cfg["robot"]["m"])
    k = np.array(cfg["gains"]["k"])
    c = np.array(cfg["gains"]["d"]) + np.array(cfg["robot"]["d_intrinsic"])
    # rebuild the pushes exactly as the scenario does
    forcing = trot_touchdowns(
        data.n,
        ts,
        frequency_hz=cfg["walk"]["gait_frequency_hz"],
        impulse=np.array(cfg["touchdown"]["impulse"]),
        pattern=np.array(cfg["touchdown"]["pattern"]),
        duration_s=cfg["touchdown"]["duration_s"],
        rng=np.random.default_rng([cfg["seed"], TERRAIN_STREAM]),
    )
    edges = sorted(
        {0, data.n - 1, *forcing.start.tolist(), *(forcing.start + forcing.length).tolist()}
    )
    for axis in (0, 3):
        state = np.zeros(2)
        for lo, hi in itertools.pairwise(edges):
            f = forcing.forces(lo, lo + 1)[0, axis]
            sol = solve_ivp(
                lambda _t, s, f=f, a=axis: [s[1], (-f - c[a] * s[1] - k[a] * s[0]) / m[a]],
                (lo * ts, hi * ts),
                state,
                t_eval=np.arange(lo, hi + 1) * ts,
                rtol=1e-12,
                atol=1e-15,
                method="DOP853",
            )
            assert np.max(np.abs(sol.y[0] - data.errors.x[lo : hi + 1, axis])) < 1e-9
            assert np.max(np.abs(sol.y[1] - data.errors.xdot[lo : hi + 1, axis])) < 1e-9
            state = sol.y[:, -1]


def _wall_plant(substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """A z axis thrown against a stiff wall at -5 mm: ours and solve_ivp with exact switching."""
    ts, n = 0.0025, 241
    m, c, k, ko, wall = 30.0, 100.0, 500.0, 20000.0, -0.005
    gains = np.zeros(12)
    gains[2], gains[8] = k, c
    obstacle = Obstacle(axis=2, start=0, stop=n, stiffness=ko, surface=wall, side=-1.0)
    plant = Plant(
        m=StepSeries.constant([30.0] * 6),
        gains=StepSeries.constant(gains),
        d_intrinsic=np.zeros(6),
        obstacles=(obstacle,),
    )
    x0 = np.zeros((6, 2))
    x0[2, 1] = -0.3
    ours = simulate_errors(
        plant, n, ts, x0=x0, coordinate=lambda a, lo, hi: np.zeros(hi - lo), substeps=substeps
    )

    def rhs(_t: float, s: np.ndarray) -> list[float]:
        contact = ko * (s[0] - wall) if s[0] < wall else 0.0
        return [s[1], (-c * s[1] - k * s[0] - contact) / m]

    exact = solve_ivp(
        rhs,
        (0, (n - 1) * ts),
        [0.0, -0.3],
        t_eval=np.arange(n) * ts,
        rtol=1e-11,
        atol=1e-13,
        method="DOP853",
        max_step=2e-4,
    )
    return ours.x[:, 2], exact.y[0]


def test_obstacle_contact_converges_to_the_exact_switching_solution() -> None:
    coarse, exact = _wall_plant(10)
    fine, _ = _wall_plant(40)
    assert np.min(exact) < -0.005  # it does hit the wall
    err_coarse = np.max(np.abs(coarse - exact))
    err_fine = np.max(np.abs(fine - exact))
    assert err_coarse < 2e-5  # 0.25 mm sub-steps: well below a micrometre per 10 mm
    assert err_fine < err_coarse / 2


def test_overlapping_obstacles_on_one_axis_are_rejected() -> None:
    ob = Obstacle(axis=0, start=0, stop=50, stiffness=1.0, surface=0.0)
    plant = Plant(
        m=StepSeries.constant([1.0] * 6),
        gains=StepSeries.constant([1.0] * 12),
        d_intrinsic=np.zeros(6),
        obstacles=(ob, ob.shifted(10)),
    )
    with pytest.raises(ValueError, match="overlap"):
        simulate_errors(plant, 100, 0.01, coordinate=lambda a, lo, hi: np.zeros(hi - lo))


# -- the scenarios -------------------------------------------------------------------------


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_builds_with_its_truth(name: str) -> None:
    duration = 20.0 if name == "push" else 6.0
    data = build(name, scenario_config(name, duration_s=duration))
    assert data.n == round(duration * 400) + 1
    assert data.errors.x.shape == (data.n, 6) == data.errors.xdot.shape
    truth = data.truth
    assert truth["scenario"] == name
    assert truth["axes"] == list(AXES)
    assert np.allclose(truth["x0_max"], np.max(np.abs(data.errors.x), axis=0))
    assert np.allclose(truth["xdot0_max"], np.max(np.abs(data.errors.xdot), axis=0))
    json.dumps(truth, allow_nan=False)
    assert all(0 <= e.index < data.n for e in data.events)
    assert [e.index for e in data.events] == sorted(e.index for e in data.events)


def test_walk_rough_uses_the_reference_gains_and_errors_like_the_paper() -> None:
    data = build("walk-rough", scenario_config("walk-rough"))
    assert data.gains.index.tolist() == [0]
    assert data.gains.values[0].tolist() == [500] * 3 + [200] * 3 + [90] * 3 + [10] * 3
    x0_max = np.array(data.truth["x0_max"])
    # the same order of magnitude as the paper's walking errors (Sec. IV and V)
    assert np.all((x0_max[:3] > 0.003) & (x0_max[:3] < 0.06))
    assert np.all(
        (np.array(data.truth["xdot0_max"]) > 0.03) & (np.array(data.truth["xdot0_max"]) < 0.6)
    )


def test_identify_follows_the_paper_procedure() -> None:
    cfg = config("identify")
    data = build("identify", cfg)
    plan = trial_plan(cfg)
    assert len(plan) == 3 * 3 * 4 * 3  # axes x stiffness x displacements x repetitions
    starts = [e for e in data.events if e.data["event"] == "trial_start"]
    ends = [e for e in data.events if e.data["event"] == "trial_end"]
    assert len(starts) == len(ends) == 108
    assert starts[2].data == {
        "event": "trial_start",
        "axis": "x",
        "k": 800.0,
        "x0": 0.01,
        "trial": 3,
    }
    assert ends[2].data == {"event": "trial_end", "axis": "x", "trial": 3}
    assert {(e.data["axis"], e.data["k"], e.data["x0"]) for e in starts} == {
        (a, k, x0)
        for a, disp in cfg["displacements"].items()
        for k in (800.0, 1000.0, 1200.0)
        for x0 in disp
    }
    m = np.array(cfg["robot"]["m"])
    d_int = np.array(cfg["robot"]["d_intrinsic"])
    assert d_int[:3].tolist() == [50.4885, 64.4859, 75.6533]
    assert m[:3].tolist() == [30.0] * 3
    for start, end in zip(starts, ends, strict=True):
        axis = AXES.index(start.data["axis"])
        k, x0 = start.data["k"], start.data["x0"]
        gains = data.gains.at(start.index)
        assert gains[axis] == k
        assert gains[6 + axis] == 0.0
        t = (np.arange(start.index, end.index + 1) - start.index) * data.ts
        a = d_int[axis] / (2 * m[axis])
        w = math.sqrt(k / m[axis] - a * a)
        expect = np.exp(-a * t) * (x0 * np.cos(w * t) + a * x0 / w * np.sin(w * t))
        assert np.max(np.abs(data.errors.x[start.index : end.index + 1, axis] - expect)) < 1e-9
        # displaced, then released at rest
        assert data.errors.xdot[start.index, axis] == 0.0
        assert data.errors.x[start.index - 1, axis] == x0


def test_identify_with_critical_intrinsic_damping_is_eq6() -> None:
    m, k = 30.0, 800.0
    d = 2 * math.sqrt(k * m)
    cfg = config("identify", stiffness=[k], repetitions=1, robot={"d_intrinsic": [d] * 3 + [0] * 3})
    data = build("identify", cfg)
    for start in (e for e in data.events if e.data["event"] == "trial_start"):
        axis = AXES.index(start.data["axis"])
        x0 = start.data["x0"]
        t = np.arange(int(cfg["free_s"] / data.ts) + 1) * data.ts
        expect = (x0 + x0 * d / (2 * m) * t) * np.exp(-d * t / (2 * m))
        got = data.errors.x[start.index : start.index + t.size, axis]
        assert np.max(np.abs(got - expect)) < 1e-9


def test_identify_duration_keeps_whole_trials() -> None:
    data = build("identify", config("identify", duration_s=10.0))
    assert data.n == 4001
    assert [e.data["event"] for e in data.events] == ["trial_start", "trial_end"] * 2


def test_crawl_changes_the_inertia_between_phases() -> None:
    cfg = config("crawl")
    data = build("crawl", cfg)
    names = [(e.data["name"], round(e.index * data.ts, 6)) for e in data.events]
    assert names == [("walking", 0.0), ("transition", 10.0), ("crawling", 15.0)]
    assert data.inertia.at(0).tolist() == cfg["robot"]["m"]
    assert data.inertia.at(data.n - 1).tolist() == pytest.approx(cfg["m_crawl"])
    mid = data.inertia.at(round(12.5 / data.ts))
    assert np.allclose(mid, (np.array(cfg["robot"]["m"]) + cfg["m_crawl"]) / 2)
    ref = data.reference.sample(data.n - 1, data.n)
    assert ref.p[0, 2] == pytest.approx(cfg["height_crawl_m"], abs=0.01)


@pytest.mark.parametrize(("preset", "table"), [("fig7", FIG7_SCHEDULE), ("fig5", FIG5_SCHEDULE)])
def test_bound_change_writes_the_paper_schedules(preset: str, table: Any) -> None:
    data = build("bound-change", config("bound-change", schedule=preset))
    got = [(e.index * data.ts, e.data["b"]) for e in data.events]
    assert [t for t, _ in got] == pytest.approx([t for t, _ in table])
    assert [b for _, b in got] == [list(b) for _, b in table]
    assert all(e.data["event"] == "bounds" for e in data.events)


def test_bound_change_takes_a_custom_schedule() -> None:
    schedule = [{"t_s": 0.0, "b": [0.05] * 6}, {"t_s": 2.5, "b": [0.02] * 6}]
    data = build("bound-change", config("bound-change", duration_s=5.0, schedule=schedule))
    assert [(e.index, e.data["b"]) for e in data.events] == [(0, [0.05] * 6), (1000, [0.02] * 6)]


def test_push_compares_low_and_high_gains() -> None:
    cfg = config("push")
    data = build("push", cfg)
    half = (data.n - 1) // 2
    assert data.gains.at(0)[:6].tolist() == cfg["gains"]["k"]
    assert data.gains.at(half)[:6].tolist() == cfg["gains_high"]["k"]
    low, high = data.truth["contacts"]
    assert low["label"].startswith("low")
    assert high["label"].startswith("high")
    # the stiffer robot presses harder against the obstacle (paper Fig. 2)
    assert high["force_mean"] > 1.5 * low["force_mean"] > 0
    # and is displaced less by the 170 N push
    y = np.abs(data.errors.x[:, 1])
    assert y[:half].max() > 2 * y[half:].max()
    kinds = [e.data.get("kind") or e.data.get("name") for e in data.events]
    assert kinds == ["low_impedance", "step_force", "obstacle"] * 1 + [
        "high_impedance",
        "step_force",
        "obstacle",
    ]


def test_every_scenario_has_a_builder() -> None:
    assert tuple(BUILDERS) == SCENARIOS
