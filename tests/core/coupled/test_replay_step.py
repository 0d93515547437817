"""The exact sampled 12-state model: against solve_ivp, the per-axis model, and its inverse."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from impplan_cli.core.coupled.design import design_gains
from impplan_cli.core.coupled.replay_step import discretize, reconstruct, simulate
from impplan_cli.core.dynamics.sampled import simulate as simulate_axes
from tests.core.coupled.example import FREE, X0, XDOT0, B, base_inertia

TS = 0.0025


def _coupled_gains() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lam = base_inertia()
    g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)
    return lam, g.K, g.D


def test_discretisation_is_the_exponential_of_the_augmented_matrix() -> None:
    lam, K, D = _coupled_gains()
    phi, gamma = discretize(lam, K, D, TS)
    aug = np.zeros((18, 18))
    aug[:6, 6:12] = np.eye(6)
    aug[6:12, :6] = -np.linalg.solve(lam, K)
    aug[6:12, 6:12] = -np.linalg.solve(lam, D)
    aug[6:12, 12:] = np.linalg.inv(lam)
    ref = expm(aug * TS)
    np.testing.assert_allclose(phi, ref[:12, :12], rtol=0, atol=1e-14)
    np.testing.assert_allclose(
        gamma, ref[:12, 12:], rtol=0, atol=1e-14 * np.abs(ref[:12, 12:]).max()
    )


def test_simulation_matches_solve_ivp_with_the_input_held() -> None:
    lam, K, D = _coupled_gains()
    rng = np.random.default_rng(3)
    n = 80
    u = rng.normal(scale=[20, 20, 20, 2, 2, 2], size=(n, 6))
    s0 = np.stack([X0, -XDOT0], axis=1)
    states = simulate(lam, K, D, u, s0, TS)
    inv = np.linalg.inv(lam)
    z = np.r_[X0, -XDOT0]
    for i in range(n):
        sol = solve_ivp(
            lambda _t, y, f=u[i]: np.r_[y[6:], inv @ (f - K @ y[:6] - D @ y[6:])],
            (0.0, TS),
            z,
            method="DOP853",
            rtol=1e-13,
            atol=1e-16,
        )
        z = sol.y[:, -1]
        np.testing.assert_allclose(states[i + 1, :, 0], z[:6], rtol=0, atol=1e-12)
        np.testing.assert_allclose(states[i + 1, :, 1], z[6:], rtol=0, atol=1e-10)


def test_diagonal_matrices_match_the_per_axis_model() -> None:
    rng = np.random.default_rng(4)
    n = 3000
    m = np.array([30.0, 31.0, 29.0, 1.2, 2.5, 2.8])
    k = rng.uniform(200, 900, size=(n, 6)) * np.r_[1, 1, 1, 0.1, 0.1, 0.1]
    c = rng.uniform(100, 300, size=(n, 6)) * np.r_[1, 1, 1, 0.1, 0.1, 0.1]
    k[n // 2 :] = k[n // 2]  # one long run of equal gains as well
    c[n // 2 :] = c[n // 2]
    u = rng.normal(scale=10.0, size=(n, 6))
    s0 = rng.normal(scale=0.01, size=(6, 2))
    diag = np.zeros((n, 6, 6))
    idx = np.arange(6)
    expected = simulate_axes(m, c, k, u, s0, TS)
    K = diag.copy()
    K[:, idx, idx] = k
    D = diag.copy()
    D[:, idx, idx] = c
    got = simulate(np.diag(m), K, D, u, s0, TS)
    scale = np.abs(expected).max(axis=(0, 1))
    assert np.all(np.abs(got - expected).max(axis=(0, 1)) <= 1e-12 * scale)


def test_reconstruction_recovers_the_input_and_the_replay() -> None:
    lam, K, D = _coupled_gains()
    rng = np.random.default_rng(5)
    n = 2000
    u = rng.normal(scale=[20, 20, 20, 2, 2, 2], size=(n, 6))
    s0 = np.zeros((6, 2))
    states = simulate(lam, K, D, u, s0, TS)
    back = reconstruct(states[:, :, 0], states[:, :, 1], lam, K, D, TS)
    np.testing.assert_allclose(back, u, rtol=0, atol=1e-8 * np.abs(u).max())
    # replayed under other gains: the reconstruction then the new simulation, as replay does
    again = simulate(lam, 2.0 * K, np.sqrt(2.0) * D, back, s0, TS)
    direct = simulate(lam, 2.0 * K, np.sqrt(2.0) * D, u, s0, TS)
    np.testing.assert_allclose(again, direct, rtol=0, atol=1e-10 * np.abs(direct).max())


def test_time_varying_matrices_are_held_per_step() -> None:
    lam, K, D = _coupled_gains()
    n = 50
    scale = np.linspace(1.0, 2.0, n)
    Ks = K * scale[:, None, None]
    Ds = D * np.sqrt(scale)[:, None, None]
    lams = np.broadcast_to(lam, (n, 6, 6))
    u = np.ones((n, 6))
    states = simulate(lams, Ks, Ds, u, np.zeros((6, 2)), TS)
    z = np.zeros(12)
    for i in range(n):
        phi, gamma = discretize(lam, Ks[i], Ds[i], TS)
        z = phi @ z + gamma @ u[i]
    np.testing.assert_allclose(states[-1].T.ravel(), z, rtol=1e-13, atol=1e-16)


@pytest.mark.parametrize("n", [1, 2])
def test_tiny_series(n: int) -> None:
    lam, K, D = _coupled_gains()
    states = simulate(lam, K, D, np.zeros((n, 6)), np.zeros(12), TS)
    assert states.shape == (n + 1, 6, 2)
    assert not states.any()
