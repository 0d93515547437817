"""Disturbance reconstruction and replay against the exact sampled model and closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from impplan_cli.core.dynamics.sampled import simulate
from impplan_cli.core.replay.model import (
    check_bounds,
    estimate_initial_state,
    fit_from_residual,
    fit_percent,
    impedance_force,
    reconstruct_savgol,
    reconstruct_zoh,
    replay,
    run_figures,
    savgol_weights,
    simulate_run,
)

TS = 0.0025


def _force(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = np.zeros((n, 6))
    u[n // 4 :, 0] = 170.0  # a step force
    u[:, 1] = 40.0 * np.sin(np.arange(n) * TS * 2 * np.pi * 1.5)
    u[rng.choice(n, 10, replace=False), 2] = rng.normal(scale=800.0, size=10)  # pushes
    u[:, 3:] = rng.normal(scale=2.0, size=(n, 3))
    return u


def test_zoh_inverse_recovers_the_input_exactly() -> None:
    n = 2000
    m = np.array([30.0, 30.0, 30.0, 1.2, 2.5, 2.8])
    c = np.array([90.0, 90.0, 90.0, 10.0, 10.0, 10.0])
    k = np.array([500.0, 500.0, 500.0, 200.0, 200.0, 200.0])
    u = _force(n)
    s = simulate(m, c, k, u, np.zeros((6, 2)), TS)
    u_hat = reconstruct_zoh(s[..., 0], s[..., 1], m, c, k, TS)
    np.testing.assert_allclose(u_hat, u, rtol=1e-9, atol=1e-7)


def test_initial_state_fit_recovers_the_true_state() -> None:
    """Exactly without noise (the model is linear in its initial state); with noise, far closer
    than the noisy first sample, and the replay's residual falls to the noise."""
    n = 1600
    m = np.array([30.0, 30.0, 30.0, 1.2, 2.5, 2.8])
    c = np.array([40.0, 40.0, 40.0, 2.0, 3.0, 3.0])  # soft: a wrong start rings for seconds
    k = np.array([300.0, 300.0, 300.0, 20.0, 30.0, 30.0])
    u = _force(n, seed=3)[:-1]
    truth = np.stack([np.full(6, 0.004), np.full(6, -0.08)], axis=1)
    x = simulate(m, c, k, u, truth, TS)[..., 0]
    guess = truth + np.array([0.002, 0.05])
    valid = np.ones(n, bool)
    exact = estimate_initial_state(x, u, m, c, k, guess, TS, valid)
    np.testing.assert_allclose(exact, truth, rtol=1e-8, atol=1e-10)
    noise = 0.0005
    noisy = x + np.random.default_rng(4).normal(scale=noise, size=x.shape)
    valid[100:140] = False  # a gap is left out of the fit
    fitted = estimate_initial_state(noisy, u, m, c, k, guess, TS, valid)
    assert np.all(np.abs(fitted[:, 0] - truth[:, 0]) < noise / 4)
    assert np.all(np.abs(fitted[:, 1] - truth[:, 1]) < 0.01)
    rms = np.sqrt(np.mean((replay(u, m, c, k, fitted, TS)[0] - noisy)[valid] ** 2, axis=0))
    assert np.all(rms < 1.05 * noise)
    before = np.sqrt(np.mean((replay(u, m, c, k, guess, TS)[0] - noisy)[valid] ** 2, axis=0))
    assert np.all(before > 2 * noise)
    # Too few samples to fit: the guess is kept.
    few = np.zeros(n, bool)
    few[:2] = True
    np.testing.assert_array_equal(estimate_initial_state(x, u, m, c, k, guess, TS, few), guess)


def test_replay_under_new_gains_equals_direct_simulation() -> None:
    n = 1500
    m = np.full(6, 30.0)
    low_c, low_k = np.full(6, 90.0), np.full(6, 500.0)
    high_c, high_k = np.full(6, 200.0), np.full(6, 1500.0)
    u = _force(n, seed=1)
    s_low = simulate(m, low_c, low_k, u, np.zeros((6, 2)), TS)
    s_high = simulate(m, high_c, high_k, u, np.zeros((6, 2)), TS)
    u_hat = reconstruct_zoh(s_low[..., 0], s_low[..., 1], m, low_c, low_k, TS)
    x, xdot = replay(u_hat, m, high_c, high_k, s_low[0], TS)
    np.testing.assert_allclose(x, s_high[..., 0], atol=1e-10)
    np.testing.assert_allclose(xdot, s_high[..., 1], atol=1e-9)
    assert np.all(fit_percent(s_high[..., 0], x) > 99.9999)


def test_savgol_reconstruction_of_a_smooth_force() -> None:
    t = np.arange(4000) * TS
    m, c, k = 30.0, 90.0, 500.0
    x = 0.01 * np.sin(2 * np.pi * 0.8 * t)
    xd = 0.01 * 2 * np.pi * 0.8 * np.cos(2 * np.pi * 0.8 * t)
    xdd = -((2 * np.pi * 0.8) ** 2) * x
    u = reconstruct_savgol(x[:, None], m, c, k, TS)[:, 0]
    exact = m * xdd + c * xd + k * x
    # Polynomial order 3 over 11 samples: the smoothing error is ~1e-4 of the amplitude here.
    np.testing.assert_allclose(u[10:-10], exact[10:-10], atol=1e-3 * np.abs(exact).max())


@pytest.mark.parametrize(("window", "polyorder"), [(5, 2), (11, 3), (21, 3), (31, 4)])
def test_savgol_reconstruction_equals_scipy_savgol_filter(window: int, polyorder: int) -> None:
    from scipy.signal import savgol_filter

    rng = np.random.default_rng(window)
    x = np.cumsum(rng.normal(scale=1e-4, size=(700, 6)), axis=0)
    m = rng.uniform(0.5, 40.0, size=(700, 6))
    c, k = rng.uniform(0, 300, size=6), rng.uniform(0, 2000, size=6)
    xd = savgol_filter(x, window, polyorder, deriv=1, delta=TS, axis=0)
    xdd = savgol_filter(x, window, polyorder, deriv=2, delta=TS, axis=0)
    want = m * xdd + c * xd + k * x
    scale = np.abs(want).max()
    got = reconstruct_savgol(x, m, c, k, TS, window=window, polyorder=polyorder)
    half = window // 2
    inner = slice(half, -half)
    np.testing.assert_allclose(got[inner], want[inner], rtol=0, atol=1e-11 * scale)
    # At the ends scipy fits with numpy.polyfit, here with the same least squares' weights.
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-8 * scale)
    held = reconstruct_savgol(x, m, c, k, TS, window=window, polyorder=polyorder, held=True)
    np.testing.assert_allclose(held, 0.5 * (got[1:] + got[:-1]), rtol=0, atol=1e-14 * scale)
    one = reconstruct_savgol(x[:, 2], m[:, 2], c[2], k[2], TS, window=window, polyorder=polyorder)
    np.testing.assert_array_equal(one, got[:, 2])


@pytest.mark.parametrize(("window", "polyorder", "deriv"), [(5, 2, 1), (11, 3, 2), (21, 4, 1)])
def test_savgol_weights_are_scipys(window: int, polyorder: int, deriv: int) -> None:
    from scipy.signal import savgol_coeffs

    got = savgol_weights(window, polyorder, deriv, TS)
    for p in range(window):
        want = savgol_coeffs(window, polyorder, deriv=deriv, delta=TS, pos=p, use="dot")
        np.testing.assert_allclose(got[p], want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


@pytest.mark.parametrize(("window", "polyorder", "n"), [(4, 2, 100), (5, 5, 100), (11, 3, 10)])
def test_savgol_reconstruction_rejects_bad_windows(window: int, polyorder: int, n: int) -> None:
    with pytest.raises(ValueError, match="odd window"):
        reconstruct_savgol(np.zeros((n, 2)), 1.0, 0.0, 0.0, TS, window=window, polyorder=polyorder)


def test_critically_damped_free_response_peak() -> None:
    # Paper eq. (6): with F = 0 the replayed error is the closed form, and its peak is eq. (12).
    m, d, x0, v0 = 30.0, 167.23, 0.0218, 0.1729
    k = d * d / (4 * m)
    n = 4000
    x, _ = replay(np.zeros((n - 1, 1)), m, d, k, np.array([[x0, v0]]), TS)
    t = np.arange(n) * TS
    closed = (x0 + (v0 + x0 * d / (2 * m)) * t) * np.exp(-d * t / (2 * m))
    np.testing.assert_allclose(x[:, 0], closed, atol=1e-12)
    peak = (2 * m * v0 + d * x0) / d * np.exp(-2 * m * v0 / (2 * m * v0 + d * x0))
    assert x.max() <= peak + 1e-12
    assert x.max() == pytest.approx(peak, rel=1e-5)


def test_bound_check_and_forces() -> None:
    t = np.arange(5) * 0.1
    x = np.zeros((5, 6))
    x[:, 0] = [0.0, 0.03, 0.05, 0.02, -0.045]
    b = np.full(6, 0.04)
    check = check_bounds(t, x, b)
    assert check.violations[0] == 2
    assert check.worst_margin[0] == pytest.approx(-0.01)
    assert check.t_worst[0] == pytest.approx(0.2)
    assert check.violations[1:].sum() == 0
    f = impedance_force(x, np.ones((5, 6)), 90.0, 500.0)
    assert f[2, 0] == pytest.approx(500 * 0.05 + 90)


def test_run_figures_equal_their_numpy_definitions() -> None:
    from impplan_cli.core.replay.model import run_figures

    rng = np.random.default_rng(8)
    n = 3000
    t = np.arange(n) * TS
    x, xdot = rng.normal(scale=0.02, size=(n, 6)), rng.normal(scale=0.2, size=(n, 6))
    d, k = rng.uniform(50, 300, size=(n, 6)), rng.uniform(100, 2000, size=6)
    b = np.full(n, 0.04)[:, None] * rng.uniform(0.8, 1.2, size=(n, 6))
    valid = rng.uniform(size=n) > 0.1
    got = run_figures(t, x, xdot, d, k, b, valid)
    xv, bv = np.abs(x[valid]), b[valid]
    force = (k * x + d * xdot)[valid]
    margin = bv - xv
    np.testing.assert_array_equal(got.bounds.max_abs_error, xv.max(axis=0))
    np.testing.assert_array_equal(got.bounds.bound_min, bv.min(axis=0))
    np.testing.assert_array_equal(got.bounds.worst_margin, margin.min(axis=0))
    np.testing.assert_array_equal(got.bounds.t_worst, t[valid][margin.argmin(axis=0)])
    np.testing.assert_array_equal(got.bounds.violations, (margin < 0).sum(axis=0))
    np.testing.assert_array_equal(got.peak_force, np.abs(force).max(axis=0))
    np.testing.assert_allclose(got.rms_force, np.sqrt((force**2).mean(axis=0)), rtol=1e-12)
    none = run_figures(t, x, xdot, d, k, b, np.zeros(n, bool))
    assert np.all(none.peak_force == 0)
    assert np.all(none.rms_force == 0)


def test_contact_replay_matches_each_regime() -> None:
    from impplan_cli.core.replay.model import contact_input, replay_contact

    n, m, c, k = 800, 30.0, 120.0, 500.0
    u = np.full(n - 1, 50.0)  # pushes x towards +0.1 m at rest
    # Surface far away: never touched, the free response.
    free_x, _ = replay(u[:, None], m, c, k, np.zeros((1, 2)), TS)
    x, _ = replay_contact(u, m, c, k, np.zeros(2), TS, position=1.0, stiffness=1e4)
    np.testing.assert_allclose(x, free_x[:, 0], atol=1e-14)
    # Starting inside the contact and pushed further in: the stiffer system with the offset.
    p, kc = -0.05, 2e4
    u_in = np.full(n - 1, -400.0)
    s0 = np.array([-0.06, 0.0])
    x, _ = replay_contact(u_in, m, c, k, s0, TS, position=p, stiffness=kc)
    stiff, _ = replay((u_in + kc * p)[:, None], m, c, k + kc, s0[None], TS)
    assert np.all(x < p)
    np.testing.assert_allclose(x, stiff[:, 0], atol=1e-12)
    # The contact's input: restoring beyond the surface, zero before it.
    np.testing.assert_allclose(
        contact_input(np.array([-0.04, -0.05, -0.07]), position=p, stiffness=kc), [0.0, 0.0, 400.0]
    )


@pytest.mark.parametrize("gaps", [False, True])
def test_one_pass_run_equals_states_then_figures(gaps: bool) -> None:
    rng = np.random.default_rng(11)
    n, ts = 3000, 0.0025
    t = np.arange(n) * ts
    m = np.array([30.0, 30.0, 30.0, 0.6, 1.6, 1.8]) * (1 + 0.1 * np.sin(t / 3))[:, None]
    d = 200.0 + 100.0 * (np.sin(t / 2)[:, None] > 0)
    k = d**2 / (4 * m)
    d_int = np.array([50.0, 64.0, 75.0, 0.0, 0.0, 0.0])
    u = rng.normal(scale=20.0, size=(n - 1, 6))
    s0 = rng.normal(scale=1e-3, size=(6, 2))
    b = np.broadcast_to(np.array([0.01, 0.01, 0.02, 0.1, 0.1, 0.1]), (n, 6))
    valid = np.ones(n, bool)
    if gaps:
        valid[700:900] = False
    reference = rng.normal(scale=1e-2, size=(n, 6))
    x, xdot = replay(u, m[:-1], d[:-1], k[:-1], s0, ts, c_offset=d_int)
    want = run_figures(t, x, xdot, d, k, b, valid)
    got = simulate_run(
        u,
        m[:-1],
        d[:-1],
        k[:-1],
        s0,
        ts,
        t=t,
        d_force=d,
        k_force=k,
        b=b,
        valid=valid,
        c_offset=d_int,
        reference=reference,
    )
    for name in ("max_abs_error", "bound_min", "worst_margin", "t_worst", "violations"):
        np.testing.assert_array_equal(getattr(got.figures.bounds, name), getattr(want.bounds, name))
    np.testing.assert_array_equal(got.figures.peak_force, want.peak_force)
    np.testing.assert_allclose(got.figures.rms_force, want.rms_force, rtol=1e-13)
    np.testing.assert_array_equal(got.max_abs_all, np.abs(x).max(axis=0))
    np.testing.assert_allclose(
        got.residual2, np.square(reference - x)[valid].sum(axis=0), rtol=1e-12
    )
    fit = fit_from_residual(reference[valid], got.residual2)
    np.testing.assert_allclose(fit, fit_percent(reference[valid], x[valid]), rtol=1e-12)
    with pytest.raises(ValueError, match="c out of range"):
        simulate_run(
            u,
            m[:-1],
            d[:-1] - 300.0,
            k[:-1],
            s0,
            ts,
            t=t,
            d_force=d,
            k_force=k,
            b=b,
            valid=valid,
            c_offset=d_int,
        )
