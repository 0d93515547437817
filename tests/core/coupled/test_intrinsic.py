"""Intrinsic damping in a coupled plan, against oracles: with a diagonal inertia it is the
per-axis plan with intrinsic damping; where the robot's own damping exceeds what the design
asks for, the least uniform raise keeps the commanded damping positive definite and the total
system's exact worst case within b."""

from __future__ import annotations

import numpy as np
import pytest

from impplan_cli.core.coupled.design import design_gains
from impplan_cli.core.coupled.intrinsic import FLOOR_MARGIN, floor_scale
from impplan_cli.core.coupled.peaks.worst_case import worst_case
from impplan_cli.core.coupled.to_schedule import plan_coupled
from impplan_cli.core.planning.planner import plan_schedule
from impplan_cli.core.planning.schedule import LIMIT_CODES
from tests.core.coupled.example import FREE, X0, XDOT0, B, base_inertia

T1 = np.zeros(1)


def _plan(lam: np.ndarray, d_int: np.ndarray | None, t: np.ndarray = T1) -> object:
    return plan_coupled(
        lam,
        B,
        x0_max=X0,
        xdot0_max=XDOT0,
        ts=0.0025,
        t=t,
        limits=FREE,
        constraint="exact",
        zeta=1.0,
        margin=1e-3,
        inputs={},
        d_intrinsic=d_int,
    ).schedule


def test_diagonal_inertia_is_the_per_axis_plan_with_intrinsic_damping() -> None:
    m = np.array([30.0, 30.0, 30.0, 0.6, 1.6, 1.8])
    d_int = 0.5 * _plan(np.diag(m), None).d[0]  # half of every planned total
    coupled = _plan(np.diag(m), d_int)
    axis = plan_schedule(
        m[None], B, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, t=T1, limits=FREE, d_intrinsic=d_int
    )
    for name in ("d", "k", "d_total", "peak"):
        np.testing.assert_allclose(getattr(coupled, name), getattr(axis, name), rtol=1e-9)
    assert np.array_equal(coupled.limit, axis.limit)
    np.testing.assert_allclose(coupled.matrices["D"][0], np.diag(axis.d[0]), rtol=1e-9, atol=1e-9)


def test_floor_keeps_the_commanded_damping_positive_definite_and_b_guaranteed() -> None:
    lam = base_inertia()
    g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE)
    d_int = 1.5 * np.diagonal(g.D)  # more than the design's total damping on every axis
    s = _plan(lam, d_int)
    K, D_c = s.matrices["K"][0], s.matrices["D"][0]
    eig = np.linalg.eigvalsh(D_c)
    assert eig[0] > 0  # commanded damping positive definite ...
    assert eig[0] < 1e-4 * eig[-1]  # ... and only just: the least raise
    D_total = D_c + np.diag(d_int)
    np.testing.assert_allclose(np.diagonal(D_total), s.d_total[0], rtol=1e-12)
    # the total system: D is the design's damping for the raised K, and b still holds
    root = floor_scale(g.D, d_int)
    np.testing.assert_allclose(K, root**2 * g.K, rtol=1e-12)
    np.testing.assert_allclose(D_total, root * g.D, rtol=1e-8, atol=1e-9)
    peak = worst_case(lam, K, D_total, X0, XDOT0).peak
    np.testing.assert_allclose(s.peak[0], peak, rtol=1e-8)
    assert np.all(peak <= B * (1 + 1e-9))
    assert np.all(s.limit[0] == LIMIT_CODES["d_intrinsic"])
    assert s.feasible.all()
    # a raise any smaller would leave the commanded damping indefinite
    smaller = root / (1.0 + 2 * FLOOR_MARGIN) * g.D - np.diag(d_int)
    assert np.linalg.eigvalsh(smaller)[0] < 0


def test_a_series_keeps_the_floor_at_every_sample() -> None:
    from tests.core.coupled.example import schedule_inputs

    lam, _ = schedule_inputs(n=40, samples=20)
    d_int = np.array([30.0, 30.0, 30.0, 2.0, 2.0, 2.0])
    s = _plan(lam, d_int, t=0.0025 * np.arange(40))
    D = np.broadcast_to(s.matrices["D"], (40, 6, 6))
    assert np.all(np.linalg.eigvalsh(D)[:, 0] > 0)
    assert (s.limit == LIMIT_CODES["d_intrinsic"]).any()
    K = np.broadcast_to(s.matrices["K"], (40, 6, 6))
    for n in (0, 39):
        peak = worst_case(lam[n], K[n], D[n] + np.diag(d_int), X0, XDOT0).peak
        assert np.all(peak <= B * (1 + 1e-8))


@pytest.mark.parametrize("d_int", [np.zeros(6), np.full(6, 1e-3)])
def test_no_or_little_intrinsic_damping_changes_nothing_but_d(d_int: np.ndarray) -> None:
    lam = base_inertia()
    bare, with_d = _plan(lam, None), _plan(lam, d_int)
    np.testing.assert_allclose(with_d.k, bare.k, rtol=1e-12)
    np.testing.assert_allclose(with_d.d, bare.d - d_int, rtol=1e-12)
