"""The closed-form free response, its sensitivities, and the cumulative integrator."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from impplan_cli.core.dynamics.free_response import (
    Integrator,
    Segments,
    basis,
    basis_derivatives,
    damping_ratio,
    natural_frequency,
    response,
)

M, K = 30.0, 1000.0
D_CRIT = 2.0 * np.sqrt(K * M)


@pytest.mark.parametrize(
    "d", [0.0, 50.4885, D_CRIT, D_CRIT * (1 + 1e-9), D_CRIT * (1 - 1e-9), 3 * D_CRIT, -5.0]
)
def test_response_matches_the_ode(d: float) -> None:
    t = np.linspace(0.0, 2.0, 801)
    sol = solve_ivp(
        lambda _, y: [y[1], -(d * y[1] + K * y[0]) / M],
        (0.0, 2.0),
        [0.02, -0.1],
        t_eval=t,
        rtol=1e-12,
        atol=1e-15,
    )
    x = response(M, d, K, t, x0=0.02, v0=-0.1)
    np.testing.assert_allclose(x, sol.y[0], rtol=0, atol=1e-12)


def test_critical_peak_is_exact() -> None:
    # Critically damped from rest: x = x0 (1 + w t) e^{-w t}; from x0 = 0 with v0: peak
    # v0 / (w e) at t = 1 / w.
    w = natural_frequency(M, K)
    assert damping_ratio(M, D_CRIT, K) == pytest.approx(1.0)
    x = response(M, D_CRIT, K, np.array([1.0 / w]), x0=0.0, v0=0.3)
    assert x[0] == pytest.approx(0.3 / (w * np.e), rel=1e-14)


@pytest.mark.parametrize("d", [50.4885, D_CRIT, 2.5 * D_CRIT])
def test_derivatives_match_finite_differences(d: float) -> None:
    t = np.linspace(0.0, 2.0, 401)
    k = np.full_like(t, K)
    h0, h1, h0m, h1m, h0d, h1d = basis_derivatives(M, d, k, t)
    b0, b1 = basis(M, d, k, t)
    np.testing.assert_allclose(h0, b0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(h1, b1, rtol=0, atol=1e-15)
    for analytic, (dm, dd) in (((h0m, h1m), (1e-5 * M, 0.0)), ((h0d, h1d), (0.0, 1e-5 * d))):
        plus = basis(M + dm, d + dd, k, t)
        minus = basis(M - dm, d - dd, k, t)
        step = 2 * (dm + dd)
        for a, p, m_ in zip(analytic, plus, minus, strict=True):
            fd = (p - m_) / step
            assert np.max(np.abs(a - fd)) <= 1e-6 * np.max(np.abs(fd))


def _grid(counts: list[int], seed: int, jitter: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pieces = []
    for c in counts:
        dt = 0.0025 * (1 + jitter * rng.uniform(-1, 1, c - 1))
        pieces.append(np.concatenate([[0.0], np.cumsum(dt)]) + rng.uniform(0, 5))
    return np.concatenate(pieces)


@settings(max_examples=30, deadline=None)
@given(
    counts=st.lists(st.integers(4, 60), min_size=1, max_size=4),
    coef=st.lists(st.floats(-5, 5), min_size=4, max_size=4),
    seed=st.integers(0, 1000),
)
def test_integrator_is_exact_for_cubics(counts: list[int], coef: list[float], seed: int) -> None:
    seg = Segments.from_counts(counts)
    t = _grid(counts, seed, jitter=0.4)
    tau = t - t[seg.starts][seg.ids]  # time since each trial's start
    f = np.polyval(coef, tau)
    integral = np.polyval(np.polyint(coef), tau)
    np.testing.assert_allclose(Integrator(t, seg)(f), integral, rtol=0, atol=1e-12)


@settings(max_examples=20, deadline=None)
@given(counts=st.lists(st.integers(4, 50), min_size=1, max_size=4), seed=st.integers(0, 1000))
def test_adjoint_is_the_transpose(counts: list[int], seed: int) -> None:
    seg = Segments.from_counts(counts)
    t = _grid(counts, seed, jitter=0.3)
    integ = Integrator(t, seg)
    rng = np.random.default_rng(seed)
    u, v = rng.normal(size=(2, len(t)))
    assert u @ integ(v) == pytest.approx(integ.adjoint(u) @ v, rel=1e-10, abs=1e-12)


def test_integrator_is_fourth_order_on_smooth_signals() -> None:
    errors = []
    for fs in (200.0, 400.0):
        t = np.arange(int(2 * fs)) / fs
        seg = Segments.from_counts([len(t)])
        errors.append(np.max(np.abs(Integrator(t, seg)(np.cos(6 * t)) - np.sin(6 * t) / 6)))
    assert errors[1] < 1e-9
    assert errors[0] / errors[1] > 12  # 2^4 = 16 for a fourth-order rule


def test_integrator_needs_four_samples() -> None:
    with pytest.raises(ValueError, match="4 samples"):
        Integrator(np.arange(3.0), Segments.from_counts([3]))
