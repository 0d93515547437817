"""Worst-case peaks and the damping for a bound, against closed forms, roots and simulations."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from impplan_cli.core.planning.peaks import (
    box_peak,
    critical_peak,
    damping_kappa,
    exact_kappa,
    impulse_peak,
    linear_kappa,
    linear_peak_bound,
    solve_box_peak,
    worst_case_peak,
)

PAPER_X0 = np.array([0.0218, 0.0160, 0.0057, 0.0192, 0.0097, 0.0301])
PAPER_XDOT0 = np.array([0.1729, 0.1240, 0.0635, 0.4331, 0.2396, 0.1633])
PAPER_B = np.array([0.04] * 3 + [math.pi / 6] * 3)


def simulate_peak(d: float, m: float, k: float, x0: float, xdot0: float) -> float:
    """max |x(t)| of m x'' + d x' + k x = 0 from (x0, xdot0), integrated numerically."""
    wn = math.sqrt(k / m)
    horizon = 40.0 / wn
    sol = solve_ivp(
        lambda _t, y: [y[1], -(d * y[1] + k * y[0]) / m],
        (0.0, horizon),
        [x0, xdot0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-15 * max(x0, xdot0 / wn, 1e-12),
        dense_output=True,
    )
    t = np.linspace(0.0, horizon, 40001)
    x = np.abs(sol.sol(t)[0])
    # Refine around the grid maximum with a fine local grid.
    i = int(np.argmax(x))
    lo, hi = t[max(i - 1, 0)], t[min(i + 1, len(t) - 1)]
    fine = np.linspace(lo, hi, 2001)
    return float(max(x.max(), np.abs(sol.sol(fine)[0]).max()))


def test_paper_linear_and_exact_damping_for_x() -> None:
    m = 30.0
    d_linear = linear_kappa(PAPER_B, PAPER_X0, PAPER_XDOT0) * m
    d_exact = exact_kappa(PAPER_B, PAPER_X0, PAPER_XDOT0) * m
    assert d_linear[0] == pytest.approx(209.69, abs=0.005)
    assert d_exact[0] == pytest.approx(167.23, abs=0.005)
    # Eq. 20 by hand for the x axis.
    assert d_linear[0] == pytest.approx(2 * m * 0.1729 / ((0.04 - 0.0218) * math.e), rel=1e-12)
    assert np.all(d_exact < d_linear)


def test_exact_damping_meets_the_bound_exactly() -> None:
    m = 30.0
    d_exact = exact_kappa(PAPER_B, PAPER_X0, PAPER_XDOT0) * m
    peak = critical_peak(d_exact, m, PAPER_X0, PAPER_XDOT0)
    np.testing.assert_allclose(peak, PAPER_B, rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    x0=st.floats(1e-4, 0.5),
    ratio=st.floats(1.001, 50.0),
    xdot0=st.floats(1e-3, 2.0),
    m=st.floats(0.05, 200.0),
)
def test_exact_damping_is_the_root_of_eq12(x0: float, ratio: float, xdot0: float, m: float) -> None:
    b = x0 * ratio
    d_closed = float(exact_kappa(b, x0, xdot0)) * m

    def excess(d: float) -> float:
        return float(critical_peak(d, m, x0, xdot0)) - b

    upper = 2 * m * xdot0 / ((b - x0) * math.e) * 1.01 + 1e-9  # the linear bound is above
    d_root = brentq(excess, 1e-12 * upper, upper, xtol=1e-14 * upper, rtol=1e-15, maxiter=500)
    assert d_closed == pytest.approx(d_root, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    x0=st.floats(0.0, 0.5),
    ratio=st.floats(1.0001, 100.0),
    xdot0=st.floats(0.0, 2.0),
    zeta=st.sampled_from([0.3, 0.7, 1.0, 1.3, 2.5]),
)
@example(x0=5e-324, ratio=2.0, xdot0=1.0, zeta=1.0)  # a subnormal x0/b: the series branch
@example(x0=0.0, ratio=2.0, xdot0=2.2250738585e-313, zeta=0.7)  # subnormal results
def test_exact_never_above_linear(x0: float, ratio: float, xdot0: float, zeta: float) -> None:
    b = max(x0, 1e-6) * ratio
    exact = float(exact_kappa(b, x0, xdot0, zeta=zeta))
    linear = float(linear_kappa(b, x0, xdot0, zeta=zeta))
    # Below the smallest normal double a result carries fewer digits than 1e-12 asks for.
    assert exact <= linear * (1 + 1e-12) + sys.float_info.min * 1e-3


def test_x0_limit_and_degenerate_cases() -> None:
    b, xdot0 = 0.04, 0.2
    assert float(exact_kappa(b, 0.0, xdot0)) == pytest.approx(2 * xdot0 / (math.e * b), rel=1e-15)
    assert float(exact_kappa(b, 1e-13, xdot0)) == pytest.approx(2 * xdot0 / (math.e * b), rel=1e-9)
    assert float(exact_kappa(b, 0.02, 0.0)) == 0.0
    assert float(linear_kappa(b, 0.02, 0.0)) == 0.0
    for kappa in (exact_kappa, linear_kappa):
        assert float(kappa(0.02, 0.02, xdot0)) == math.inf
        assert float(kappa(0.01, 0.02, xdot0)) == math.inf
    assert float(critical_peak(0.0, 1.0, 0.01, 0.1)) == math.inf
    with pytest.raises(ValueError, match="unknown constraint"):
        damping_kappa(b, 0.01, xdot0, constraint="quadratic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="zeta"):
        worst_case_peak(100.0, 1.0, 0.01, 0.1, zeta=0.0)


def test_box_peak_is_eq12_for_critical_damping() -> None:
    rng = np.random.default_rng(5)
    d = rng.uniform(10, 500, 200)
    m = rng.uniform(0.5, 60, 200)
    x0 = rng.uniform(0, 0.05, 200)
    xdot0 = rng.uniform(0, 0.5, 200)
    q = xdot0 * 2 * m / d
    np.testing.assert_allclose(box_peak(x0, q, 1.0), critical_peak(d, m, x0, xdot0), rtol=1e-13)


@pytest.mark.parametrize("zeta", [0.05, 0.3, 0.7, 0.999, 1.0, 1.001, 1.5, 4.0])
def test_box_peak_matches_a_dense_grid(zeta: float) -> None:
    """The closed-form maximiser against the response sampled densely, all four corners."""
    rng = np.random.default_rng(11)
    tau = np.linspace(0.0, 60.0, 600001)
    for _ in range(8):
        x0, q = rng.uniform(0, 1), rng.uniform(0, 3)
        wn = 1.0
        grid = 0.0
        for sx, sv in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            sol = _analytic(tau, zeta, sx * x0, sv * q * wn, wn)
            grid = max(grid, float(np.abs(sol).max()))
        exact = float(box_peak(x0, q, zeta))
        assert grid <= exact * (1 + 1e-12)
        assert grid >= exact * (1 - 1e-8)


def _analytic(t: np.ndarray, zeta: float, x0: float, v0: float, wn: float) -> np.ndarray:
    """x(t) of x'' + 2 zeta wn x' + wn^2 x = 0 from (x0, v0)."""
    if zeta < 1:
        wd = wn * math.sqrt(1 - zeta**2)
        return np.exp(-zeta * wn * t) * (
            x0 * np.cos(wd * t) + (v0 + zeta * wn * x0) / wd * np.sin(wd * t)
        )
    if zeta == 1:
        return (x0 + (v0 + wn * x0) * t) * np.exp(-wn * t)
    r1 = -wn * (zeta - math.sqrt(zeta**2 - 1))
    r2 = -wn * (zeta + math.sqrt(zeta**2 - 1))
    c2 = (v0 - r1 * x0) / (r2 - r1)
    return (x0 - c2) * np.exp(r1 * t) + c2 * np.exp(r2 * t)


@settings(max_examples=40, deadline=None)
@given(
    x0=st.floats(1e-4, 0.1),
    ratio=st.floats(1.05, 20.0),
    xdot0=st.floats(1e-3, 1.0),
    m=st.floats(0.1, 100.0),
    zeta=st.sampled_from([0.5, 1.0, 2.0]),
)
def test_simulated_worst_corner_meets_the_bound(
    x0: float, ratio: float, xdot0: float, m: float, zeta: float
) -> None:
    b = x0 * ratio
    d = float(exact_kappa(b, x0, xdot0, zeta=zeta)) * m
    k = d * d / (4 * m * zeta * zeta)
    sim = max(simulate_peak(d, m, k, x0, xdot0), simulate_peak(d, m, k, x0, -xdot0))
    assert sim <= b * (1 + 1e-9)
    assert sim >= b * (1 - 1e-6)  # the exact constraint is tight, not just safe


def test_bisection_agrees_with_lambert_w() -> None:
    rng = np.random.default_rng(2)
    x0 = rng.uniform(1e-4, 0.05, 50)
    b = x0 * rng.uniform(1.01, 30, 50)
    q = solve_box_peak(x0, b, 1.0)
    kappa_bisect = 2 * 0.3 / q
    np.testing.assert_allclose(kappa_bisect, exact_kappa(b, x0, 0.3), rtol=1e-12)
    assert np.isnan(solve_box_peak(0.05, 0.04, 0.7))


def test_linear_peak_bound_is_an_upper_bound_and_impulse_peaks() -> None:
    assert impulse_peak(1.0) == pytest.approx(1 / math.e, rel=1e-15)
    tau = np.linspace(0, 80, 800001)
    for zeta in (0.2, 0.8, 1.7):
        grid = float(np.abs(_analytic(tau, zeta, 0.0, 1.0, 1.0)).max())
        assert impulse_peak(zeta) == pytest.approx(grid, rel=1e-9)
        d = np.array([50.0, 200.0])
        peak = worst_case_peak(d, 30.0, 0.02, 0.2, zeta=zeta)
        assert np.all(peak <= linear_peak_bound(d, 30.0, 0.02, 0.2, zeta=zeta))


def test_plain_python_lambert_w_and_kappas() -> None:
    from impplan_cli.core.planning.peaks import (
        exact_kappa_scalar,
        lambertw0,
        lambertw0_scalar,
        linear_kappa_scalar,
    )

    rng = np.random.default_rng(4)
    z = -rng.uniform(0, 0.999 / math.e, 2000)
    got = np.array([lambertw0_scalar(v) for v in z])
    np.testing.assert_allclose(got, lambertw0(z), rtol=1e-14)
    assert lambertw0_scalar(0.0) == 0.0
    assert lambertw0_scalar(-1 / math.e) == pytest.approx(-1.0, abs=1e-7)
    x0 = rng.uniform(0, 0.05, 300)
    b = x0 * rng.uniform(1.001, 20, 300) + 1e-6
    xd = rng.uniform(0, 1, 300)
    for i in range(300):
        assert exact_kappa_scalar(b[i], x0[i], xd[i]) == pytest.approx(
            float(exact_kappa(b[i], x0[i], xd[i])), rel=1e-12
        )
        assert linear_kappa_scalar(b[i], x0[i], xd[i], impulse_peak(1.0), 1.0) == float(
            linear_kappa(b[i], x0[i], xd[i])
        )
    assert exact_kappa_scalar(0.01, 0.02, 0.1) == math.inf
    assert linear_kappa_scalar(0.01, 0.02, 0.1, 0.3, 1.0) == math.inf
