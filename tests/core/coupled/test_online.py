"""The one-step coupled planner against the series planner and today's per-axis planner."""

from __future__ import annotations

import numpy as np

from impplan_cli.core.coupled.online import CoupledPlanner
from impplan_cli.core.coupled.series import plan_series
from impplan_cli.core.planning import Planner
from tests.core.coupled.example import FREE, X0, XDOT0, B, schedule_inputs

TS = 0.0025


def test_online_steps_give_the_series_gains() -> None:
    lam, b = schedule_inputs(120)
    s = plan_series(lam, b, x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE, eps=s.eps)
    K = np.empty_like(s.K)
    D = np.empty_like(s.D)
    fast = 0
    for i in range(len(lam)):
        K[i], D[i] = planner.step(lam[i], b[i])
        fast += not planner.full_design
        assert planner.limited == s.limited[i]
        assert not planner.unmet
    assert fast > 0.9 * len(lam)  # the full design only where a bound changes (and first)
    np.testing.assert_allclose(K, s.K, rtol=0, atol=1e-8 * np.abs(s.K).max())
    np.testing.assert_allclose(D, s.D, rtol=0, atol=1e-8 * np.abs(s.D).max())
    assert not planner.eps_exceeded


def test_diagonal_inertia_gives_the_per_axis_planner_gains() -> None:
    m = np.array([30.0, 31.0, 29.0, 1.2, 2.5, 2.8])
    coupled = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    axes = Planner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    for scale in (1.0, 1.0, 0.8):  # the same, then a tighter bound (an increase: free)
        K, D = coupled.step(np.diag(m), B * scale)
        d, k = axes.step(list(m), list(B * scale))
        np.testing.assert_allclose(np.diagonal(K), k, rtol=1e-9)
        np.testing.assert_allclose(np.diagonal(D), d, rtol=1e-9)


def test_reset_forgets_the_previous_gains() -> None:
    lam, b = schedule_inputs(40)
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    first = planner.step(lam[0], b[0])
    planner.step(lam[1], b[1] * 1.5)  # looser: rate-limited
    assert planner.limited
    planner.reset()
    again = planner.step(lam[0], b[0])
    np.testing.assert_array_equal(first[0], again[0])
    assert planner.full_design
    assert not planner.limited


def test_a_buffer_refilled_in_place_is_seen_as_new_inertia() -> None:
    lam, b = schedule_inputs(30)
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    other = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    buffer = lam[0].copy()
    for i in (0, 25):
        buffer[...] = lam[i]
        K, _ = planner.step(buffer, b[i])
        K_ref, _ = other.step(lam[i].copy(), b[i])
        np.testing.assert_array_equal(K, K_ref)
