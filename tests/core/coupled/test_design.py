"""The coupled design: today's gains for a diagonal inertia, every axis within its bound for
a coupled one, the binding axes at their bounds, the limits, infeasibility."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impplan_cli.core.coupled.design import NONE, design_gains
from impplan_cli.core.coupled.matrices import modal_damping
from impplan_cli.core.coupled.peaks.worst_case import linear_bound, worst_case
from impplan_cli.core.planning.limits import Limits, clip_axis
from impplan_cli.core.planning.peaks import Constraint, damping_kappa
from tests.core.coupled.example import FREE, X0, XDOT0, B, base_inertia

M_DIAG = np.array([30.0, 31.0, 29.0, 1.2, 2.5, 2.8])


def today(
    m: np.ndarray, b: np.ndarray, limits: Limits, constraint: Constraint, zeta: float
) -> tuple[np.ndarray, np.ndarray]:
    """Today's per-axis d and k, written out as the per-axis planner computes them."""
    d = np.empty(6)
    for j in range(6):
        d_star = damping_kappa(b[j], X0[j], XDOT0[j], constraint=constraint, zeta=zeta) * m[j]
        d[j] = clip_axis(np.atleast_1d(d_star), m[j : j + 1], limits.axis(j, zeta=zeta))[0][0]
    return d, d * (d / m) / (4.0 * zeta * zeta)


@pytest.mark.parametrize("constraint", ["exact", "linear"])
@pytest.mark.parametrize("zeta", [1.0, 0.7])
@pytest.mark.parametrize("limits", [FREE, Limits()], ids=["free", "paper"])
def test_diagonal_inertia_gives_todays_gains(
    constraint: Constraint, zeta: float, limits: Limits
) -> None:
    d, k = today(M_DIAG, B, limits, constraint, zeta)
    g = design_gains(
        np.diag(M_DIAG),
        B,
        x0_max=X0,
        xdot0_max=XDOT0,
        limits=limits,
        constraint=constraint,
        zeta=zeta,
    )
    np.testing.assert_allclose(np.diagonal(g.K), k, rtol=1e-9)
    np.testing.assert_allclose(np.diagonal(g.D), d, rtol=1e-9)
    assert np.count_nonzero(g.K - np.diag(np.diagonal(g.K))) == 0
    assert np.abs(g.D - np.diag(np.diagonal(g.D))).max() <= 1e-12 * np.abs(g.D).max()
    assert g.iterations == 0
    assert g.converged
    if limits is FREE and constraint == "exact":  # the bound decides: every axis at b
        np.testing.assert_allclose(g.peak, B, rtol=1e-9)


def test_coupled_example_per_axis_exceeds_and_coupled_keeps_the_bounds() -> None:
    lam = base_inertia()
    g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE)
    assert g.axis_peak is not None
    ratio = g.axis_peak / B
    # the per-axis plan, run on the coupled loop, exceeds the bounds (most on rotations)
    assert np.sum(ratio > 1.05) >= 4
    assert ratio[3:].min() > 1.5
    # the coupled plan does not; every axis the bound decides is at it
    assert g.converged
    assert np.all(g.limit == NONE)
    np.testing.assert_allclose(g.peak, B, rtol=1e-6)
    assert np.all(g.peak <= B * (1.0 + 1e-9))
    assert g.feasible.all()
    # an independent check of the peaks, and that the gains are symmetric positive definite
    np.testing.assert_allclose(worst_case(lam, g.K, g.D, X0, XDOT0).peak, g.peak, rtol=1e-10)
    for mat in (g.K, g.D):
        assert np.array_equal(mat, mat.T) or np.abs(mat - mat.T).max() < 1e-12 * np.abs(mat).max()
        assert np.linalg.eigvalsh(mat).min() > 0.0
    # the stiffness stays per axis; every mode is critically damped
    assert np.count_nonzero(g.K - np.diag(np.diagonal(g.K))) == 0
    np.testing.assert_allclose(modal_damping(lam, g.K), g.D, rtol=0, atol=1e-12 * np.abs(g.D).max())
    ratios = np.sort(np.linalg.eigvals(np.linalg.solve(lam, g.D)).real)
    np.testing.assert_allclose(ratios, np.sort(2.0 * g.w), rtol=1e-9)
    # softness against the per-axis plan
    assert np.all(g.k_ratio > 0.95)
    assert g.k_ratio.max() > 2.0
    assert g.trace_ratio > 1.0


def test_linear_constraint_puts_the_sum_of_maxima_at_the_bound() -> None:
    lam = base_inertia()
    g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE, constraint="linear")
    np.testing.assert_allclose(linear_bound(lam, g.K, g.D, X0, XDOT0), B, rtol=1e-6)
    assert np.all(g.peak < B)  # the exact peak is below the sum


def test_limits_hold_on_the_diagonals() -> None:
    lam = base_inertia()
    limits = Limits()  # the paper's
    g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=limits)
    k, d = np.diagonal(g.K), np.diagonal(g.D)
    tol = 1e-9
    assert np.all(k >= np.asarray(limits.l_k) * (1 - tol))
    assert np.all(k <= np.asarray(limits.u_k) * (1 + tol))
    assert np.all(d >= np.asarray(limits.l_d) * (1 - tol))
    assert np.all(d <= np.asarray(limits.u_d) * (1 + tol))
    held = g.limit != NONE
    assert held.any()
    # an axis a lower limit holds has its peak at or below b; one the bound decides is at b
    assert np.all(g.peak[held & g.feasible] <= B[held & g.feasible] * (1 + 1e-9))
    np.testing.assert_allclose(g.peak[~held], B[~held], rtol=1e-6)


def test_infeasible_axis_is_flagged_with_its_guaranteed_peak() -> None:
    lam = base_inertia()
    limits = Limits(
        l_d=(0.0,) * 6, u_d=(math.inf,) * 6, l_k=(0.0,) * 6, u_k=(1e9, 1e9, 1e9, 1e9, 1e9, 2.0)
    )
    g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=limits)
    assert not g.feasible[5]
    assert g.peak[5] > B[5]
    assert g.K[5, 5] == pytest.approx(2.0, rel=1e-12)
    assert g.feasible[:5].all()
    np.testing.assert_allclose(worst_case(lam, g.K, g.D, X0, XDOT0).peak, g.peak, rtol=1e-10)


def test_a_warm_start_gives_the_same_design() -> None:
    lam = base_inertia()
    first = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)
    moved = base_inertia(offset=np.array([0.03, 0.02, -0.05]))
    cold = design_gains(moved, B * 1.1, x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)
    warm = design_gains(
        moved, B * 1.1, x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False, start=first
    )
    np.testing.assert_allclose(warm.K, cold.K, rtol=1e-8)
    np.testing.assert_allclose(warm.D, cold.D, rtol=1e-8)
