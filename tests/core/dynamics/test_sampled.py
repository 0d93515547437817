"""Exact ZOH discretisation and the prefix scan, against closed forms, scipy and python-control."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from impplan_cli.core.dynamics.sampled import (
    discretize,
    invert_steps,
    scan_affine,
    simulate,
    simulate_affine,
    simulate_contact,
)


def expm_reference(m: float, c: float, k: float, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Phi and Gamma from scipy's expm of the augmented 3x3 system."""
    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0
    aug[1, 0] = -k / m
    aug[1, 1] = -c / m
    aug[1, 2] = 1.0 / m
    e = expm(aug * ts)
    return e[:2, :2], e[:2, 2]


def critical_free_response(
    x0: float, xdot0: float, m: float, d: float, t: np.ndarray
) -> np.ndarray:
    """The paper's eq. (6): the critically damped free response."""
    return (x0 + (xdot0 + x0 * d / (2 * m)) * t) * np.exp(-d * t / (2 * m))


REGIMES = {
    "underdamped": (30.0, 140.4885, 500.0, 0.0025),
    "lightly damped": (30.0, 50.4885, 1200.0, 0.0025),
    "critical": (30.0, 2 * math.sqrt(500 * 30.0), 500.0, 0.0025),
    "just under critical": (30.0, 2 * math.sqrt(500 * 30.0) * (1 - 1e-9), 500.0, 0.0025),
    "just over critical": (30.0, 2 * math.sqrt(500 * 30.0) * (1 + 1e-9), 500.0, 0.0025),
    "overdamped": (30.0, 900.0, 500.0, 0.0025),
    "very overdamped": (0.6, 5000.0, 200.0, 0.05),
    "k zero": (30.0, 90.0, 0.0, 0.0025),
    "undamped": (1.6, 0.0, 300.0, 0.0025),
    "free mass": (30.0, 0.0, 0.0, 0.0025),
    "long step": (30.0, 140.0, 500.0, 2.0),
    "long step, oscillating": (0.6, 1.0, 2000.0, 1.0),
}


@pytest.mark.parametrize("params", REGIMES.values(), ids=REGIMES.keys())
def test_discretize_matches_expm(params: tuple[float, float, float, float]) -> None:
    phi, gamma = discretize(*params)
    phi_ref, gamma_ref = expm_reference(*params)
    assert np.allclose(phi, phi_ref, rtol=1e-12, atol=1e-14)
    assert np.allclose(gamma, gamma_ref, rtol=1e-11, atol=1e-16 * params[3] ** 2)


@settings(max_examples=200, deadline=None)
@given(
    log_m=st.floats(-1.0, 2.0),
    log_c=st.floats(-3.0, 3.5),
    log_k=st.floats(-3.0, 4.5),
    log_ts=st.floats(-4.0, 0.0),
    zero_c=st.booleans(),
    zero_k=st.booleans(),
)
def test_discretize_matches_expm_everywhere(
    log_m: float, log_c: float, log_k: float, log_ts: float, zero_c: bool, zero_k: bool
) -> None:
    m, ts = 10.0**log_m, 10.0**log_ts
    c = 0.0 if zero_c else 10.0**log_c
    k = 0.0 if zero_k else 10.0**log_k
    phi, gamma = discretize(m, c, k, ts)
    phi_ref, gamma_ref = expm_reference(m, c, k, ts)
    scale = max(1.0, float(np.max(np.abs(phi_ref))))
    assert np.max(np.abs(phi - phi_ref)) <= 1e-10 * scale
    assert np.max(np.abs(gamma - gamma_ref)) <= 1e-10 * float(np.max(np.abs(gamma_ref)))


@pytest.mark.parametrize("relative", [0.0, 1e-14, -1e-14, 1e-7, -1e-7, 1e-3, -1e-3])
def test_no_cancellation_near_critical_damping(relative: float) -> None:
    m, k, ts = 30.0, 500.0, 0.0025
    c = 2 * math.sqrt(k * m) * (1 + relative)
    phi, gamma = discretize(m, c, k, ts)
    phi_ref, gamma_ref = expm_reference(m, c, k, ts)
    assert np.allclose(phi, phi_ref, rtol=1e-13, atol=1e-15)
    assert np.allclose(gamma, gamma_ref, rtol=1e-12, atol=0)


def test_discretize_broadcasts_and_shapes() -> None:
    m = np.array([30.0, 30.0, 30.0, 0.6, 1.6, 1.8])
    c = np.full((5, 6), 90.0)
    phi, gamma = discretize(m, c, 500.0, 0.0025)
    assert phi.shape == (5, 6, 2, 2)
    assert gamma.shape == (5, 6, 2)
    p0, g0 = expm_reference(1.6, 90.0, 500.0, 0.0025)
    assert np.allclose(phi[3, 4], p0, rtol=1e-12)
    assert np.allclose(gamma[3, 4], g0, rtol=1e-12)


@pytest.mark.parametrize(
    ("m", "c", "k", "ts", "name"),
    [
        (0.0, 1.0, 1.0, 0.1, "m"),
        (-1.0, 1.0, 1.0, 0.1, "m"),
        (1.0, -1.0, 1.0, 0.1, "c"),
        (1.0, 1.0, -1.0, 0.1, "k"),
        (1.0, 1.0, 1.0, 0.0, "ts"),
        (1.0, float("nan"), 1.0, 0.1, "c"),
        (float("inf"), 1.0, 1.0, 0.1, "m"),
    ],
)
def test_discretize_rejects_bad_parameters(
    m: float, c: float, k: float, ts: float, name: str
) -> None:
    with pytest.raises(ValueError, match=f"^{name} out of range"):
        discretize(m, c, k, ts)


def test_critically_damped_free_response_is_eq6() -> None:
    m, k, ts = 30.0, 500.0, 0.0025
    d = 2 * math.sqrt(k * m)
    n = 4000  # 10 s
    x0 = np.array([0.0337, -0.02])
    xdot0 = np.array([0.2157, 0.4])
    states = simulate(m, d, k, np.zeros((n, 2)), np.stack([x0, xdot0], axis=1), ts)
    t = np.arange(n + 1) * ts
    for j in range(2):
        expect = critical_free_response(x0[j], xdot0[j], m, d, t)
        assert np.max(np.abs(states[:, j, 0] - expect)) < 1e-12
    # the peak time of eq. (10) is where the velocity changes sign
    t_peak = 4 * m**2 * xdot0[0] / (d * (2 * m * xdot0[0] + d * x0[0]))
    i = int(np.argmax(states[:, 0, 0]))
    assert abs(t[i] - t_peak) <= ts


def test_piecewise_constant_run_matches_solve_ivp() -> None:
    rng = np.random.default_rng(3)
    ts = 0.0025
    segments = []  # (steps, m, c, k, u)
    for _ in range(12):
        segments.append(
            (
                int(rng.integers(20, 200)),
                float(rng.uniform(10, 50)),
                float(rng.choice([0.0, rng.uniform(0, 600)])),
                float(rng.choice([0.0, rng.uniform(100, 2000)])),
                float(rng.normal(0, 50)),
            )
        )
    m = np.concatenate([[s[1]] * s[0] for s in segments])
    c = np.concatenate([[s[2]] * s[0] for s in segments])
    k = np.concatenate([[s[3]] * s[0] for s in segments])
    u = np.concatenate([[s[4]] * s[0] for s in segments])
    states = simulate(m, c, k, u, [0.01, -0.1], ts)
    state = np.array([0.01, -0.1])
    i = 0
    for steps, mm, cc, kk, uu in segments:
        sol = solve_ivp(
            lambda _t, s, mm=mm, cc=cc, kk=kk, uu=uu: [s[1], (uu - cc * s[1] - kk * s[0]) / mm],
            (0.0, steps * ts),
            state,
            t_eval=np.arange(steps + 1) * ts,
            rtol=1e-12,
            atol=1e-14,
            method="DOP853",
        )
        assert np.max(np.abs(sol.y.T - states[i : i + steps + 1])) < 1e-9
        state = sol.y[:, -1]
        i += steps


def test_constant_segments_match_python_control() -> None:
    control = pytest.importorskip("control")
    ts = 0.0025
    state = np.array([0.02, 0.0])
    start = 0
    segments = [
        (30.0, 50.4885, 800.0, 0.0, 800),
        (30.0, 140.0, 500.0, 17.0, 600),
        (30.0, 2 * math.sqrt(1000 * 30.0), 1000.0, -170.0, 400),
    ]
    m = np.concatenate([[s[0]] * s[4] for s in segments])
    c = np.concatenate([[s[1]] * s[4] for s in segments])
    k = np.concatenate([[s[2]] * s[4] for s in segments])
    u = np.concatenate([[s[3]] * s[4] for s in segments])
    states = simulate(m, c, k, u, state, ts)
    for mm, cc, kk, uu, steps in segments:
        sys = control.ss([[0, 1], [-kk / mm, -cc / mm]], [[0], [1 / mm]], np.eye(2), 0)
        t = np.arange(steps + 1) * ts
        resp = control.forced_response(sys, T=t, U=np.full(t.size, uu), X0=state)
        assert np.max(np.abs(resp.states.T - states[start : start + steps + 1])) < 1e-9
        state = resp.states[:, -1]
        start += steps


@pytest.mark.parametrize("n", [1, 2, 3, 7, 64, 1000])
def test_scan_equals_sequential_recursion(n: int) -> None:
    rng = np.random.default_rng(n * 31)
    a = rng.normal(size=(n, 4, 2, 2)) * 0.6
    b = rng.normal(size=(n, 4, 2))
    x0 = rng.normal(size=(4, 2))
    states = scan_affine(a, b, x0)
    expect = np.empty((n + 1, 4, 2))
    expect[0] = x0
    for i in range(n):
        expect[i + 1] = np.einsum("aij,aj->ai", a[i], expect[i]) + b[i]
    assert states.shape == (n + 1, 4, 2)
    assert np.allclose(states, expect, rtol=1e-12, atol=1e-12)


def test_scan_of_empty_run_is_the_initial_state() -> None:
    states = scan_affine(np.zeros((0, 2, 2)), np.zeros((0, 2)), [1.0, 2.0])
    assert states.tolist() == [[1.0, 2.0]]


def test_scan_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match="need A"):
        scan_affine(np.zeros((3, 2, 3)), np.zeros((3, 2)), [0.0, 0.0])


def _time_varying(n: int, seed: int) -> tuple[np.ndarray, ...]:
    """Per-step m, c, k, u over (n, 3) spanning under-, critically and over-damped steps."""
    rng = np.random.default_rng(seed)
    m = rng.uniform(0.3, 40.0, size=(n, 3))
    c = rng.uniform(0.0, 400.0, size=(n, 3))
    k = rng.uniform(0.0, 3.0, size=(n, 3)) * c**2 / (4 * m)
    k[::7] = 0.0
    u = rng.normal(scale=50.0, size=(n, 3))
    return m, c, k, u


@pytest.mark.parametrize("ts", [0.0025, 0.05, 0.5])
def test_simulate_equals_the_recursion_of_discretize(ts: float) -> None:
    m, c, k, u = _time_varying(500, 3)
    x0 = np.array([[0.01, 0.0], [0.0, -0.2], [0.03, 0.1]])
    states = simulate(m, c, k, u, x0, ts)
    phi, gamma = discretize(m, c, k, ts)
    expect = np.empty_like(states)
    expect[0] = x0
    for i in range(u.shape[0]):
        expect[i + 1] = np.einsum("aij,aj->ai", phi[i], expect[i]) + gamma[i] * u[i][:, None]
    assert np.allclose(states, expect, rtol=1e-13, atol=1e-15)


def test_simulate_reuses_coefficients_only_for_equal_parameters() -> None:
    m, c, k, u = _time_varying(200, 5)
    m[50:120], c[50:120], k[50:120] = m[50], c[50], k[50]  # a constant run, then changes
    states = simulate(m, c, k, u, np.zeros((3, 2)), 0.01)
    for j in range(3):
        one = simulate(m[:, j], c[:, j], k[:, j], u[:, j], [0.0, 0.0], 0.01)
        assert np.array_equal(one, states[:, j])
    phi, gamma = discretize(m, c, k, 0.01)
    expect = np.zeros((201, 3, 2))
    for i in range(200):
        expect[i + 1] = np.einsum("aij,aj->ai", phi[i], expect[i]) + gamma[i] * u[i][:, None]
    assert np.allclose(states, expect, rtol=1e-13, atol=1e-15)


def test_invert_steps_recovers_the_input() -> None:
    m, c, k, u = _time_varying(400, 7)
    ts = np.random.default_rng(1).uniform(0.002, 0.003, size=(400, 1))  # jittered steps
    states = simulate(m, c, k, u, np.zeros((3, 2)), ts)
    u_back = invert_steps(states[..., 0], states[..., 1], m, c, k, ts)
    assert u_back.shape == u.shape
    assert np.allclose(u_back, u, rtol=1e-8, atol=1e-8)


def test_simulate_contact_switches_the_spring_on_beyond_the_surface() -> None:
    n, ts = 4000, 0.0025
    u = np.full(n, 100.0)  # pushes towards +x
    states = simulate_contact(u, 30.0, 200.0, 500.0, [0.0, 0.0], ts, position=0.05, stiffness=5e4)
    free = simulate(30.0, 200.0, 500.0, u, [0.0, 0.0], ts)
    assert free[-1, 0] == pytest.approx(0.2, rel=1e-3)  # static u / k without the contact
    # With the contact, the rest position is where k x = u + k_c (position - x).
    rest = (100.0 + 5e4 * 0.05) / (500.0 + 5e4)
    assert states[-1, 0] == pytest.approx(rest, rel=1e-6)
    inside = states[:-1, 0] > 0.05
    # Until the surface is reached the two runs are identical.
    first = int(np.argmax(inside))
    assert np.array_equal(states[: first + 1], free[: first + 1])


def test_simulate_contact_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="one axis"):
        simulate_contact(np.zeros((3, 2)), 1.0, 0.0, 0.0, [0, 0], 0.01, position=0.1, stiffness=1)
    with pytest.raises(ValueError, match="contact out of range"):
        simulate_contact(np.zeros(3), 1.0, 0.0, 0.0, [0, 0], 0.01, position=0.1, stiffness=-1)
    with pytest.raises(ValueError, match="m out of range"):
        simulate_contact(np.zeros(3), 0.0, 0.0, 0.0, [0, 0], 0.01, position=0.1, stiffness=1)


def test_simulate_affine_applies_the_input() -> None:
    phi, gamma = discretize(30.0, 0.0, 0.0, 0.01)
    # a free mass pushed by 3 N for 1 s: x = F t^2 / (2 m)
    n = 100
    states = simulate_affine(
        np.broadcast_to(phi, (n, 2, 2)), np.broadcast_to(gamma, (n, 2)), np.full(n, 3.0), [0, 0]
    )
    assert states[-1, 0] == pytest.approx(3.0 / 60.0, rel=1e-12)
    assert states[-1, 1] == pytest.approx(0.1, rel=1e-12)


def test_damping_offset_is_added_at_every_step() -> None:
    rng = np.random.default_rng(5)
    n = 400
    m = 30.0 * (1 + 0.1 * rng.random((n, 3)))
    c = np.broadcast_to(np.array([200.0, 10.0, 0.0]), (n, 3))
    k = 400.0 + 50 * rng.random((n, 3))
    u = rng.normal(size=(n, 3))
    offset = np.array([50.0, 0.0, 3.5])
    x0 = np.zeros((3, 2))
    direct = simulate(m, c + offset, k, u, x0, 0.0025)
    np.testing.assert_array_equal(simulate(m, c, k, u, x0, 0.0025, c_offset=offset), direct)
    # c may be below zero where the offset makes the total damping non-negative, not beyond.
    simulate(m, c - np.array([0.0, 0.0, 3.5]), k, u, x0, 0.0025, c_offset=offset)
    with pytest.raises(ValueError, match="c out of range"):
        simulate(m, c - np.array([0.0, 10.5, 0.0]), k, u, x0, 0.0025, c_offset=offset)
    with pytest.raises(ValueError, match="ts out of range"):
        simulate(m, c, k, u, x0, np.broadcast_to(-1.0, (n, 1)))


def test_one_system_for_every_step_is_the_closed_form() -> None:
    """``simulate_affine`` with a single ``(Phi, Gamma)`` (no leading N): the free response of
    an underdamped axis, against its closed form."""
    m, c, k, ts, n = 30.0, 90.0, 500.0, 0.0025, 400
    phi, gamma = discretize(m, c, k, ts)
    states = simulate_affine(phi, gamma, np.zeros(n), [0.01, 0.0])
    t = np.arange(n + 1) * ts
    zeta, wn = c / (2 * np.sqrt(k * m)), np.sqrt(k / m)
    wd = wn * np.sqrt(1 - zeta**2)
    x = 0.01 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    np.testing.assert_allclose(states[:, 0], x, rtol=0, atol=1e-14)
    per_step = discretize(np.full(n, m), c, k, ts)
    assert np.array_equal(simulate_affine(*per_step, np.zeros(n), [0.01, 0.0]), states)
    with pytest.raises(ValueError, match="do not fit u"):
        simulate_affine(*discretize(np.full(6, m), c, k, ts), np.zeros((10, 5)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="do not fit u"):  # per step, not per axis: refused
        simulate_affine(*discretize(np.full(10, m), c, k, ts), np.zeros((10, 6)), np.zeros((6, 2)))
