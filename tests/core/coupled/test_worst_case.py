"""The exact coupled worst case against the per-axis closed forms and integrated corners."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from impplan_cli.core.coupled.design import design_gains
from impplan_cli.core.coupled.matrices import closed_loop, modal_form
from impplan_cli.core.coupled.peaks.worst_case import (
    linear_bound,
    modal_worst_case,
    worst_case,
)
from impplan_cli.core.coupled.per_axis import per_axis_plan
from impplan_cli.core.planning.peaks import damping_kappa, linear_peak_bound, worst_case_peak
from tests.core.coupled.example import FREE, X0, XDOT0, B, base_inertia

M_DIAG = np.array([30.0, 30.0, 30.0, 1.2, 2.5, 2.8])


@pytest.mark.parametrize("zeta", [1.0, 0.7, 1.5])
def test_diagonal_matches_the_per_axis_closed_form(zeta: float) -> None:
    d = damping_kappa(B, X0, XDOT0, zeta=zeta) * M_DIAG * np.array([1.0, 1.3, 0.8, 1.1, 2.0, 0.9])
    k = d * (d / M_DIAG) / (4.0 * zeta * zeta)
    lam, K, D = np.diag(M_DIAG), np.diag(k), np.diag(d)
    expected = worst_case_peak(d, M_DIAG, X0, XDOT0, zeta=zeta)
    general = worst_case(lam, K, D, X0, XDOT0)
    modal = modal_worst_case(modal_form(lam, K, zeta), np.r_[X0, XDOT0])
    np.testing.assert_allclose(general.peak, expected, rtol=1e-12)
    np.testing.assert_allclose(modal.peak, expected, rtol=1e-12)
    np.testing.assert_allclose(modal.t_peak, general.t_peak, rtol=1e-9)
    bound = linear_bound(lam, K, D, X0, XDOT0)
    np.testing.assert_allclose(
        bound, linear_peak_bound(d, M_DIAG, X0, XDOT0, zeta=zeta), rtol=1e-12
    )


def _unit_responses(A: np.ndarray, horizon: float, t: np.ndarray) -> np.ndarray:
    """(12 initial states, 6 axes, len(t)) responses of z' = A z from the unit vectors."""
    out = np.empty((12, 6, len(t)))
    for k in range(12):
        sol = solve_ivp(
            lambda _t, z: A @ z,
            (0.0, horizon),
            np.eye(12)[k],
            method="DOP853",
            rtol=1e-11,
            atol=1e-14,
            t_eval=t,
        )
        out[k] = sol.y[:6]
    return out


@pytest.mark.parametrize("gains", ["per-axis", "coupled"])
def test_every_corner_stays_within_the_worst_case_and_one_reaches_it(gains: str) -> None:
    """All 2^12 corners of the box, integrated numerically (by linearity from the twelve
    unit responses), never exceed the computed worst case; the worst corner at the peak
    time reaches it."""
    lam = base_inertia()
    if gains == "coupled":
        g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)
        K, D = g.K, g.D
    else:
        d, k, _ = per_axis_plan(lam, B, X0, XDOT0, FREE, "exact", 1.0)
        K, D = np.diag(k), np.diag(d)
    wc = worst_case(lam, K, D, X0, XDOT0)
    A = closed_loop(lam, K, D)
    t = np.linspace(0.0, 3.0 * wc.t_peak.max(), 2001)
    unit = _unit_responses(A, t[-1], t)
    beta = np.r_[X0, XDOT0]
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=12)))  # 4096 corners
    for i in range(6):
        corners = signs * beta  # (4096, 12)
        sampled = np.abs(corners @ unit[:, i, :]).max()
        assert sampled <= wc.peak[i] * (1.0 + 1e-9)
        assert sampled >= wc.peak[i] * (1.0 - 1e-3)  # the grid of t
        # the worst corner, integrated to the peak time, reaches the peak
        z0 = wc.corner[i] * beta
        sol = solve_ivp(
            lambda _t, z: A @ z,
            (0.0, wc.t_peak[i] + 1e-9),
            z0,
            method="DOP853",
            rtol=1e-12,
            atol=1e-15,
            t_eval=[wc.t_peak[i]],
        )
        assert abs(sol.y[i, 0]) == pytest.approx(wc.peak[i], rel=1e-8)


def test_modal_and_general_agree_on_a_coupled_design() -> None:
    lam = base_inertia()
    g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)
    general = worst_case(lam, g.K, g.D, X0, XDOT0)
    np.testing.assert_allclose(general.peak, g.peak, rtol=1e-11)
    np.testing.assert_allclose(general.t_peak, g.t_peak, rtol=1e-7)
    assert np.all(linear_bound(lam, g.K, g.D, X0, XDOT0) >= g.peak)


def test_an_underdamped_coupled_loop_finds_a_later_maximum() -> None:
    """With little damping the largest |x_i| may come after several oscillations; the
    search still finds it (checked on a dense integrated grid)."""
    lam = base_inertia()
    d, k, _ = per_axis_plan(lam, B, X0, XDOT0, FREE, "exact", 1.0)
    K, D = np.diag(k), np.diag(0.08 * d)
    wc = worst_case(lam, K, D, X0, XDOT0)
    A = closed_loop(lam, K, D)
    t = np.linspace(0.0, 3.0 * wc.t_peak.max(), 12001)
    unit = _unit_responses(A, t[-1], t)
    f = np.einsum("kit,k->it", np.abs(unit), np.r_[X0, XDOT0])  # sum_k |Phi_ik| beta_k
    assert np.all(f.max(axis=1) <= wc.peak * (1.0 + 1e-9))
    np.testing.assert_allclose(f.max(axis=1), wc.peak, rtol=1e-4)
    assert np.any(wc.t_peak > 1.0)


def test_modes_too_far_apart_in_time_are_refused_before_the_search() -> None:
    """A stiffness off by orders of magnitude beside an axis with almost no damping: the grid
    would need billions of points; refused in one line instead of exhausting the memory."""
    from impplan_cli.core.coupled.peaks.worst_case import MAX_POINTS
    from impplan_cli.errors import ConfigError

    K = np.diag([1e8, 1.0, 1.0, 1.0, 1.0, 1.0])
    D = np.diag([1e3, 1e-3, 1.0, 1.0, 1.0, 1.0])
    with pytest.raises(ConfigError, match="too far apart in time") as err:
        worst_case(np.eye(6), K, D, np.full(6, 0.01), np.full(6, 0.1))
    assert f"at most {MAX_POINTS:,}" in str(err.value)


def test_matrix_exponential_of_an_infinite_matrix_ends() -> None:
    from impplan_cli.core.coupled import kernels

    E, _ = kernels.expm_pair(np.full((2, 2), np.inf), np.zeros((2, 1)))
    assert not np.all(np.isfinite(E))
