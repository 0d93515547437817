"""The one-step coupled planner against the series planner and today's per-axis planner."""

from __future__ import annotations

import numpy as np

from impplan_cli.core.coupled.online import CoupledPlanner
from impplan_cli.core.coupled.series import plan_series
from impplan_cli.core.planning import Planner
from impplan_cli.core.planning.schedule import LIMIT_CODES
from tests.core.coupled.example import FREE, X0, XDOT0, B, schedule_inputs

TS = 0.0025


def test_online_steps_give_the_series_gains() -> None:
    lam, b = schedule_inputs(120)
    s = plan_series(lam, b, x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    planner = CoupledPlanner(
        x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE, eps=s.eps, incremental=False
    )
    K = np.empty_like(s.K)
    D = np.empty_like(s.D)
    fast = 0
    for i in range(len(lam)):
        K[i], D[i] = planner.step(lam[i], b[i])
        fast += not planner.full_design
        assert planner.limited == s.limited[i]
        assert not planner.unmet
    assert fast > 0.9 * len(lam)  # the full design only where a bound changes (and first)
    np.testing.assert_allclose(K, s.K, rtol=0, atol=1e-9 * np.abs(s.K).max())
    np.testing.assert_allclose(D, s.D, rtol=0, atol=1e-9 * np.abs(s.D).max())
    assert not planner.eps_exceeded


def test_diagonal_inertia_gives_the_per_axis_planner_gains() -> None:
    m = np.array([30.0, 31.0, 29.0, 1.2, 2.5, 2.8])
    coupled = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE, incremental=False)
    axes = Planner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    for scale in (1.0, 1.0, 0.8):  # the same, then a tighter bound (an increase: free)
        K, D = coupled.step(np.diag(m), B * scale)
        d, k = axes.step(list(m), list(B * scale))
        np.testing.assert_allclose(np.diagonal(K), k, rtol=1e-9)
        np.testing.assert_allclose(np.diagonal(D), d, rtol=1e-9)


def test_reset_forgets_the_previous_gains() -> None:
    lam, b = schedule_inputs(40)
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE, incremental=False)
    first = planner.step(lam[0], b[0])
    planner.step(lam[1], b[1] * 1.5)  # looser: the full design, rate-limited
    assert planner.limited
    planner.reset()
    again = planner.step(lam[0], b[0])
    np.testing.assert_array_equal(first[0], again[0])
    assert planner.full_design
    assert not planner.limited


def test_start_makes_the_first_design_before_the_loop() -> None:
    """start() is the loop's first step made beforehand: the same gains, and then the steps
    go on from it as from a first step (none of them a full design)."""
    lam, b = schedule_inputs(40)
    looped = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    started = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    started.step(lam[5], b[5] * 1.3)  # earlier steps: start() forgets them
    first = looped.step(lam[0], b[0])
    again = started.start(lam[0], b[0])
    assert started.full_design
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])
    for i in range(1, 40):
        K, D = started.step(lam[i], b[i])
        assert not started.full_design
        K_ref, D_ref = looped.step(lam[i], b[i])
        np.testing.assert_array_equal(K, K_ref)
        np.testing.assert_array_equal(D, D_ref)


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


def _online(lam: np.ndarray, b: np.ndarray, eps: float, **options: object) -> tuple:
    planner = CoupledPlanner(
        x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE, eps=eps, incremental=False, **options
    )
    K, D, D_total = np.empty_like(lam), np.empty_like(lam), np.empty_like(lam)
    limited = np.zeros(len(lam), dtype=bool)
    for i in range(len(lam)):
        K[i], D[i] = planner.step(lam[i], b[i])
        D_total[i] = planner.D_total
        limited[i] = planner.limited
    return K, D, D_total, limited


def test_online_steps_with_intrinsic_damping_give_the_series_schedule() -> None:
    from impplan_cli.core.coupled.design import design_gains

    lam, b = schedule_inputs(120)
    g = design_gains(lam[0], b[0], x0_max=X0, xdot0_max=XDOT0, limits=FREE)
    # more than the design's own damping on x and roll: the floor binds there
    d_int = np.diagonal(g.D) * np.array([1.3, 0.4, 0.2, 1.2, 0.3, 0.1])
    s = plan_series(lam, b, x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE, d_intrinsic=d_int)
    assert np.any(s.limit == LIMIT_CODES["d_intrinsic"])
    assert s.limited.any()
    K, D, D_total, limited = _online(lam, b, s.eps, d_intrinsic=d_int)
    np.testing.assert_array_equal(limited, s.limited)
    scale_k, scale_d = np.abs(s.K).max(), np.abs(s.D).max()
    np.testing.assert_allclose(K, s.K, rtol=0, atol=1e-9 * scale_k)
    np.testing.assert_allclose(D_total, s.D, rtol=0, atol=1e-9 * scale_d)
    # the controller is commanded the total less the robot's own, positive definite
    np.testing.assert_allclose(D, s.D - np.diag(d_int), rtol=0, atol=1e-9 * scale_d)
    assert np.all(np.linalg.eigvalsh(D)[:, 0] > 0)


def test_intrinsic_damping_below_the_plan_only_lowers_the_command() -> None:
    lam, b = schedule_inputs(60)
    d_int = np.full(6, 1e-3)
    s = plan_series(lam, b, x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    K, D, D_total, _ = _online(lam, b, s.eps, d_intrinsic=d_int)
    K0, D0, _, _ = _online(lam, b, s.eps)
    np.testing.assert_allclose(K, s.K, rtol=0, atol=1e-9 * np.abs(s.K).max())
    np.testing.assert_array_equal(K, K0)
    np.testing.assert_array_equal(D_total, D0)
    np.testing.assert_allclose(D, D0 - np.diag(d_int), rtol=0, atol=1e-12)


def test_every_kind_of_step_keeps_the_exact_worst_case_within_b() -> None:
    from impplan_cli.core.coupled.peaks.worst_case import worst_case

    lam, b = schedule_inputs(200)  # the bound changes at 40 and 90: safe steps, then limited
    d_int = np.array([40.0, 5.0, 5.0, 2.0, 0.2, 0.2])
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE, d_intrinsic=d_int)
    kinds: dict[str, list[int]] = {"full": [], "safe": [], "limited": [], "warm": []}
    outputs = []
    for i in range(len(lam)):
        K, D = planner.step(lam[i], b[i])
        outputs.append((K, D + np.diag(d_int)))
        kind = "full" if planner.full_design else "safe" if planner.safe else "limited"
        if kind == "limited" and not planner.limited:
            kind = "warm"
        kinds[kind].append(i)
    assert all(kinds.values())
    for i in [*kinds["full"], *kinds["safe"][::3], *kinds["limited"][::4], *kinds["warm"][::15]]:
        K, D_total = outputs[i]
        peak = worst_case(lam[i], K, D_total, X0, XDOT0).peak  # by expm, not the modal form
        assert np.all(peak <= b[i] * (1.0 + 1e-8)), (i, peak / b[i])
