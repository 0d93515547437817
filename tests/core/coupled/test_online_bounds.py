"""Bound changes in the one-step coupled planner: safe gains at once, the design in pieces.

Every step's gains are checked with :func:`~impplan_cli.core.coupled.peaks.worst_case.worst_case`
(matrix exponentials, not the modal form the planner uses).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from impplan_cli.core.coupled.design import design_gains
from impplan_cli.core.coupled.online import CoupledPlanner
from impplan_cli.core.coupled.peaks.worst_case import linear_bound, worst_case
from impplan_cli.core.planning import Planner
from impplan_cli.core.planning.limits import Limits
from tests.core.coupled.example import FREE, X0, XDOT0, B, base_inertia, schedule_inputs

TS = 0.0025
TIGHT = np.array([0.7, 0.8, 1.0, 0.6, 0.6, 1.0])


def _run(planner: CoupledPlanner, lam: np.ndarray, b: np.ndarray, d_int: np.ndarray | None = None):
    """Every step's total gains and what kind of step it was."""
    out, kinds = [], []
    for i in range(len(lam)):
        K, D = planner.step(lam[i], b[i])
        out.append((K, D if d_int is None else D + np.diag(d_int)))
        kind = "full" if planner.full_design else "safe" if planner.safe else "other"
        kinds.append((kind, planner.designing, planner.bound_changed, planner.scale))
    return out, kinds


def _assert_within(lam: np.ndarray, b: np.ndarray, out: list, steps: range | list) -> None:
    for i in steps:
        K, D = out[i]
        peak = worst_case(lam[i], K, D, X0, XDOT0).peak
        assert np.all(peak <= b[i] * (1.0 + 1e-8)), (i, peak / b[i])


def test_a_tightened_bound_gets_safe_gains_at_once_then_its_design() -> None:
    lam = np.stack([base_inertia()] * 500)
    b = np.tile(B, (500, 1))
    b[30:] *= TIGHT
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    out, kinds = _run(planner, lam, b)
    assert kinds[0][0] == "full"
    assert all(k[0] != "full" for k in kinds[1:])  # no full design after the first step
    kind, designing, changed, scale = kinds[30]
    assert kind == "safe"
    assert designing
    assert changed
    assert scale > 1.0
    done = next(i for i in range(30, 500) if not kinds[i][1])
    assert 31 < done < 300  # in pieces over several steps
    assert all(k[0] == "safe" for k in kinds[30:done])
    _assert_within(lam, b, out, [*range(25, done + 8), *range(done + 8, 500, 25)])
    # the scaled gains are the previous ones with every modal frequency times the scale
    s = kinds[30][3]
    np.testing.assert_allclose(out[30][0], s * s * out[29][0], rtol=1e-12)
    np.testing.assert_allclose(out[30][1], s * out[29][1], rtol=1e-12)
    # then the design for the new bound, reached under the rate limit (the scaled gains
    # are stiffer than it)
    g = design_gains(lam[-1], b[-1], x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)
    np.testing.assert_allclose(out[-1][0], g.K, rtol=0, atol=1e-8 * np.abs(g.K).max())
    np.testing.assert_allclose(planner.design.peak, b[-1], rtol=1e-8)


def test_a_loosened_bound_keeps_the_gains_until_its_design_is_ready() -> None:
    lam = np.stack([base_inertia()] * 400)
    b = np.tile(B * TIGHT, (400, 1))
    b[30:] = B
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    out, kinds = _run(planner, lam, b)
    assert kinds[30][0] == "safe"
    assert kinds[30][3] == 1.0
    done = next(i for i in range(30, 400) if not kinds[i][1])
    for i in range(30, done):  # the gains kept while the design is under way
        np.testing.assert_array_equal(out[i][0], out[29][0])
        np.testing.assert_array_equal(out[i][1], out[29][1])
    # then lowered under the rate limit to the design for the looser bound
    g = design_gains(lam[-1], b[-1], x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)
    np.testing.assert_allclose(out[-1][0], g.K, rtol=0, atol=1e-8 * np.abs(g.K).max())
    _assert_within(lam, b, out, [*range(28, done + 8), *range(done + 8, 400, 20)])
    assert not planner.unmet


def test_repeated_changes_while_a_design_is_under_way() -> None:
    lam, _ = schedule_inputs(420)  # the inertia changes too (a ramp of the coupling)
    b = np.tile(B, (len(lam), 1))
    b[25:] *= TIGHT
    b[28:] *= 0.9  # tighter still before the first design is done
    b[33:] = B * 0.95  # looser than the last, tighter than the first
    b[36:] = B * TIGHT * 0.85
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    out, kinds = _run(planner, lam, b)
    assert all(k[0] != "full" for k in kinds[1:])
    for i in (25, 28, 33, 36):
        assert kinds[i][0] == "safe", i
        assert kinds[i][2], i
    assert all(k[1] for k in kinds[25:37])  # the design restarted at each change
    done = next(i for i in range(36, len(lam)) if not kinds[i][1])
    _assert_within(lam, b, out, [*range(23, done + 3), *range(done + 3, len(lam), 15)])
    g = design_gains(lam[-1], b[-1], x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)
    np.testing.assert_allclose(out[-1][0], g.K, rtol=0, atol=1e-7 * np.abs(g.K).max())


@pytest.mark.parametrize("constraint", ["exact", "linear"])
def test_bound_changes_with_intrinsic_damping_keep_b(constraint: str) -> None:
    lam, b = schedule_inputs(200)
    g = design_gains(lam[0], b[0], x0_max=X0, xdot0_max=XDOT0, limits=FREE)
    d_int = np.diagonal(g.D) * np.array([1.3, 0.4, 0.2, 1.2, 0.3, 0.1])  # the floor binds
    planner = CoupledPlanner(
        x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE, d_intrinsic=d_int, constraint=constraint
    )
    out, kinds = _run(planner, lam, b, d_int)
    assert kinds[40][0] == "safe"  # tightened
    assert kinds[90][0] == "safe"  # then loosened
    assert all(k[0] != "full" for k in kinds[1:])
    steps = [*range(38, 60), *range(88, 110), *range(60, 200, 20)]
    _assert_within(lam, b, out, steps)
    if constraint == "linear":
        for i in steps[::3]:
            K, D = out[i]
            assert np.all(linear_bound(lam[i], K, D, X0, XDOT0) <= b[i] * (1.0 + 1e-8)), i
    for _, D in out:  # the command stays positive definite
        assert np.linalg.eigvalsh(D - np.diag(d_int))[0] > 0.0


def test_a_diagonal_inertia_ends_at_the_per_axis_gains() -> None:
    m = np.array([30.0, 31.0, 29.0, 1.2, 2.5, 2.8])
    coupled = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    axes = Planner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    for i in range(200):
        b = B if i < 5 else B * 0.8  # tighter: an increase, never rate-limited
        K, D = coupled.step(np.diag(m), b)
        d, k = axes.step(list(m), list(b))
        if i == 5:
            assert coupled.safe
            peak = worst_case(np.diag(m), K, D, X0, XDOT0).peak
            assert np.all(peak <= b * (1.0 + 1e-8))
    assert not coupled.designing
    np.testing.assert_allclose(np.diagonal(K), k, rtol=1e-9)
    np.testing.assert_allclose(np.diagonal(D), d, rtol=1e-9)


def test_an_infeasible_bound_is_reported_as_the_design_reports_it() -> None:
    lam = np.stack([base_inertia()] * 120)
    b = np.tile(B, (120, 1))
    b[20:, 0] = 0.5 * X0[0]  # below the initial error: no gains keep it
    limits = Limits()  # the paper's: finite upper limits
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=limits)
    out, kinds = _run(planner, lam, b)
    assert kinds[20][0] == "full"  # no scaling keeps it: the full design says so
    assert planner.feasible is not None
    assert not planner.feasible[0]
    assert planner.feasible[1:].all()
    assert planner.peak[0] > b[-1, 0]
    for i in (20, 21, 60, 119):
        K, D = out[i]
        peak = worst_case(lam[i], K, D, X0, XDOT0).peak
        assert np.all(peak <= np.maximum(b[i], planner.peak) * (1.0 + 1e-8)), i
    # the same as the planner that runs the full design at every bound change
    full = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=limits, incremental=False)
    out_full, _ = _run(full, lam, b)
    np.testing.assert_allclose(out[-1][0], out_full[-1][0], rtol=1e-9)


def test_an_upper_limit_the_scaling_would_cross_runs_the_full_design() -> None:
    lam = np.stack([base_inertia()] * 60)
    g = design_gains(lam[0], B, x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)
    u_k = tuple(np.diagonal(g.K) * 1.05)  # room for 5 % more stiffness only
    limits = Limits(l_d=(0.0,) * 6, u_d=(math.inf,) * 6, l_k=(0.0,) * 6, u_k=u_k)
    b = np.tile(B, (60, 1))
    b[20:] *= TIGHT
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=limits)
    out, kinds = _run(planner, lam, b)
    assert kinds[20][0] == "full"
    assert planner.feasible is not None
    assert not planner.feasible.all()
    assert np.all(np.diagonal(out[-1][0]) <= np.asarray(u_k) * (1.0 + 1e-9))


@pytest.mark.parametrize("constraint", ["exact", "linear"])
def test_the_per_axis_plan_in_plain_python_is_the_vectorised_one(constraint: str) -> None:
    from impplan_cli.core.coupled.peaks.search import run
    from impplan_cli.core.coupled.per_axis import per_axis_plan, per_axis_steps

    rng = np.random.default_rng(3)
    lam = base_inertia()
    paper = Limits()
    for limits in (FREE, paper, Limits(l_k=(5e3,) * 6, u_k=(2e4,) * 6, l_d=paper.l_d)):
        for _ in range(20):
            low = 0.3 if np.isfinite(limits.u_d).all() else 1.0  # below x0: infeasible
            b = np.maximum(B * rng.uniform(low, 3.0, 6), 1.05 * X0 * (low == 1.0))
            d, k, code = per_axis_plan(lam, b, X0, XDOT0, limits, constraint, 1.0)
            steps = per_axis_steps(lam, b, X0, XDOT0, limits, constraint, 1.0, True)
            d_s, k_s, code_s = run(steps)
            np.testing.assert_array_equal(code_s, code)
            np.testing.assert_allclose(d_s, d, rtol=1e-13)
            np.testing.assert_allclose(k_s, k, rtol=1e-13)
