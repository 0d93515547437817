"""Why the schedule differs from a fixed set that kept the bounds with less force.

Oracles: the fixed set's worst case over the box against numerically integrated responses from
the box's corners; the schedule's damping against the exact and linear constraints; the force
split against the replayed states.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from impplan_cli.api.errors import compute_errors
from impplan_cli.api.plan import plan
from impplan_cli.api.replay import ReplayResult, replay_log
from impplan_cli.api.replay_compare import fixed_box_peak
from impplan_cli.api.simulate import simulate
from impplan_cli.core.planning.peaks import exact_kappa, linear_kappa, worst_case_peak
from impplan_cli.naming import AXES

D_INTRINSIC = [50.4885, 64.4859, 75.6533, 0.0, 0.0, 0.0]
M = [30.0, 30.0, 30.0, 0.6, 1.6, 1.8]
B = [0.04, 0.04, 0.04, 0.5236, 0.5236, 0.5236]


def corner_peak(k: float, c: float, m: float, x0: float, v0: float) -> float:
    """The largest |x| over the four corners of the box, by dense integration."""
    best = 0.0
    # past every peak: a dozen time constants, or two periods of an undamped loop
    horizon = (12.0 * m / c if c > 0 else 0.0) + 4.0 * math.pi * math.sqrt(m / k)
    t = np.linspace(0.0, horizon, 200001)
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            sol = solve_ivp(
                lambda _t, z: [z[1], -(c * z[1] + k * z[0]) / m],
                (0.0, horizon),
                [s1 * x0, s2 * v0],
                rtol=1e-11,
                atol=1e-14,
                dense_output=True,
            )
            best = max(best, float(np.abs(sol.sol(t)[0]).max()))
    return best


@pytest.mark.parametrize(
    ("k", "c"),
    [(1500.0, 250.6), (500.0, 140.6), (992.4, 345.1), (300.0, 400.0), (200.0, 0.0)],
    ids=["under-damped high", "under-damped low", "critical", "over-damped", "undamped"],
)
def test_a_fixed_sets_worst_case_over_the_box_is_the_integrated_corners(k: float, c: float) -> None:
    m, x0, v0 = 30.0, 0.0318, 0.209
    peak, ratio, at = fixed_box_peak(k, c, np.full(5, m), np.full(5, 0.04), x0, v0)
    assert peak == pytest.approx(corner_peak(k, c, m, x0, v0), rel=1e-6)
    assert ratio == pytest.approx(peak / 0.04)
    assert at == 0


def test_the_worst_case_is_taken_where_it_is_largest_against_b() -> None:
    m = np.array([30.0, 30.0, 45.0, 45.0])  # heavier: softer for the same gains
    b = np.array([0.04, 0.02, 0.04, 0.04])
    _, ratio, at = fixed_box_peak(1500.0, 250.0, m, b, 0.01, 0.2)
    ratios = [
        fixed_box_peak(1500.0, 250.0, m[i : i + 1], b[i : i + 1], 0.01, 0.2)[1] for i in range(4)
    ]
    assert ratio == pytest.approx(max(ratios))
    assert at == int(np.argmax(ratios)) == 1
    assert fixed_box_peak(0.0, 250.0, m, b, 0.01, 0.2)[:2] == (math.inf, math.inf)


@pytest.fixture(scope="module")
def walk_replay(tmp_path_factory: pytest.TempPathFactory) -> ReplayResult:
    """A 6 s walk planned from its own errors (critically damped, the paper's bounds but on x),
    replayed against the paper's low gains and against gains planned for the same box with
    damping ratio 0.6 (``under``: they guarantee b too, with less damping)."""
    log = tmp_path_factory.mktemp("walk") / "walk.mcap"
    simulate("walk-rough", log, duration_s=6.0)
    errors = compute_errors(log)
    box = {"x0_max": errors.x0_max, "xdot0_max": errors.xdot0_max}
    b = [errors.x0_max[0] / 0.7, *B[1:]]  # x0_max = 0.7 b on x: the bound sets d above l_d
    planned = plan(**box, inertia=M, b=b, d_intrinsic=D_INTRINSIC)
    under = plan(**box, inertia=M, b=b, d_intrinsic=D_INTRINSIC, zeta=0.6).schedule
    gains = ",".join(f"{v:.10g}" for v in [*under.k[0], *under.d[0]])
    return replay_log(log, planned.schedule, d_intrinsic=D_INTRINSIC, compare=["low", gains])


def test_each_reason_is_taken_from_the_runs(walk_replay: ReplayResult) -> None:
    summary = walk_replay.to_json()
    reasons = summary["comparison_reasons"]
    assert reasons, "low keeps the bounds with less force somewhere on a walk"
    runs = {run.name: run for run in walk_replay.compare}
    sched = walk_replay.schedule_run
    for row in reasons:
        j = AXES.index(row["axis"])
        run = runs[row["compare"]]
        assert run.figures.peak_force[j] < sched.figures.peak_force[j]
        assert run.bounds.violations[j] == sched.bounds.violations[j] == 0
        for part, which in (("schedule", sched), ("fixed", run)):
            fig = row[part]
            # the split is the replayed force at its largest sample
            assert fig["spring_force"] + fig["damper_force"] == pytest.approx(
                math.copysign(fig["peak_force"], fig["spring_force"] + fig["damper_force"])
            )
            assert fig["peak_force"] == pytest.approx(which.figures.peak_force[j], rel=1e-12)
            n = int(np.searchsorted(walk_replay.t, fig["t_peak_force"]))
            assert fig["spring_force"] == pytest.approx(which.k[n, j] * which.x[n, j])
            assert fig["d_total"] == pytest.approx(which.d[n, j] + D_INTRINSIC[j])
        assert row["reason"].startswith(f"{row['axis']}, against {row['compare']}: ")
        assert row["log_max_abs_error"] == pytest.approx(np.abs(walk_replay.data.x[:, j]).max())
    assert summary["comparison_notes"][0].startswith("the fixed gains low kept the bounds")


def test_the_bound_set_axis_names_its_box_and_the_linear_bound(walk_replay: ReplayResult) -> None:
    rows = {(r["compare"], r["axis"]): r for r in walk_replay.to_json()["comparison_reasons"]}
    x = rows[("low", "x")]  # x0_max is 0.7 b on x: the bound sets the damping, above l_d
    assert x["set_by"] == "bound"
    x0, xd, b = x["x0_max"], x["xdot0_max"], x["b"]
    assert x0 == pytest.approx(0.7 * b)
    assert x["d_star_exact"] == pytest.approx(x["schedule"]["d_total"], rel=1e-12)
    assert x["d_star_exact"] == pytest.approx(float(exact_kappa(b, x0, xd)) * 30.0)
    assert x["d_star_linear"] == pytest.approx(float(linear_kappa(b, x0, xd)) * 30.0)
    assert x["d_star_linear"] > x["d_star_exact"]
    # low (k 500, d 90 + 50.5) cannot guarantee this box, and is below l_d
    assert x["fixed"]["box_peak_to_b"] > 1.0
    assert x["fixed"]["box_peak"] == pytest.approx(
        corner_peak(500.0, 90.0 + D_INTRINSIC[0], 30.0, x0, xd), rel=1e-6
    )
    assert x["fixed"]["outside_limits"] == ["total damping 140.5 below l_d 230 N s/m"]
    assert "keeps b on this log only" in x["reason"]
    assert "linear bound would ask" in x["reason"]
    # y, z: held at l_d; roll at l_k; the bound alone would allow less
    for axis, limit in (("y", "l_d"), ("z", "l_d"), ("roll", "l_k"), ("pitch", "l_d")):
        row = rows[("low", axis)]
        assert row["set_by"] == limit
        assert row["d_star_exact"] < row["schedule"]["d_total"]
        assert f"the limit {limit} holds the schedule there" in row["reason"]
        assert "would allow" in row["reason"]


def test_a_fixed_set_that_also_guarantees_the_box_is_said_to(walk_replay: ReplayResult) -> None:
    rows = walk_replay.to_json()["comparison_reasons"]
    under = walk_replay.compare[1].name
    x = next(r for r in rows if r["compare"] == under and r["axis"] == "x")
    # planned for the box with zeta 0.6: its worst case is b, with less damping, more stiffness
    assert x["set_by"] == "bound"
    assert x["fixed"]["zeta"] == pytest.approx(0.6, rel=1e-9)
    # the plan's own worst case for these gains (its eq. 12 counterpart for zeta 0.6)
    planned_peak = worst_case_peak(
        x["fixed"]["d_total"], 30.0, x["x0_max"], x["xdot0_max"], zeta=0.6
    )
    assert x["fixed"]["box_peak"] == pytest.approx(float(planned_peak), rel=1e-9)
    assert x["fixed"]["box_peak_to_b"] <= 1.0 + 1e-9
    assert x["fixed"]["d_total"] < x["schedule"]["d_total"]
    assert x["fixed"]["k"] > x["schedule"]["k"]
    assert "so it too guarantees b, with damping ratio 0.60" in x["reason"]
    assert "plan --zeta" in x["reason"]
    for row in rows:
        guaranteed = row["fixed"]["box_peak_to_b"] <= 1.0 + 1e-9
        assert ("so it too guarantees b" in row["reason"]) == guaranteed
        assert ("keeps b on this log only" in row["reason"]) != guaranteed
