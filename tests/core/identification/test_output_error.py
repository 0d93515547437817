"""The output-error refinement: its evaluation against the closed forms column by column,
its minimisation against scipy's Levenberg-Marquardt on the same problem."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import optimize

from impplan_cli.core.dynamics.free_response import basis, basis_derivatives, response
from impplan_cli.core.identification.estimators import TrialData, TrialSet, fit_linear
from impplan_cli.core.identification.output_error import (
    evaluate,
    fit_output_error,
    levenberg_marquardt,
    predict,
)

FloatArray = NDArray[np.float64]


def trial_set(
    m: float, d: float, *, d_c: tuple[float, ...] = (0.0,), jitter: float = 0.0, seed: int = 0
) -> TrialSet:
    """Noisy trials at three k, two displacements, each d_c; sampled at about 400 Hz."""
    rng = np.random.default_rng(seed)
    trials = []
    for k in (800.0, 1000.0, 1200.0):
        for x0 in (0.01, 0.04):
            for dc in d_c:
                n = 500
                dt = np.full(n - 1, 1 / 400) * (1 + jitter * rng.uniform(-1, 1, n - 1))
                t = np.concatenate([[0.0], np.cumsum(dt)])
                x = response(m, d + dc, k, t, x0=x0, v0=0.02) + rng.normal(scale=3e-4, size=n)
                trials.append(TrialData(t, x, k, dc))
    return TrialSet(trials)


def numpy_reference(p: TrialSet, m: float, d: float) -> dict[str, FloatArray]:
    """The projected residual and Jacobian built from numpy's closed forms, column by column."""
    ids = p.seg.ids

    def solve2(h0: FloatArray, h1: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        g00, g01, g11 = p.seg.sums(h0 * h0), p.seg.sums(h0 * h1), p.seg.sums(h1 * h1)
        b0, b1 = p.seg.sums(h0 * y), p.seg.sums(h1 * y)
        det = g00 * g11 - g01 * g01
        return (g11 * b0 - g01 * b1) / det, (g00 * b1 - g01 * b0) / det

    h0, h1, h0m, h1m, h0d, h1d = basis_derivatives(m, d + p.dc, p.k, p.t)
    c0, c1 = solve2(h0, h1, p.x)
    fitted = c0[ids] * h0 + c1[ids] * h1
    cols = []
    for dh0, dh1 in ((h0m, h1m), (h0d, h1d)):
        deriv = c0[ids] * dh0 + c1[ids] * dh1
        al, be = solve2(h0, h1, deriv)
        cols.append(-(deriv - al[ids] * h0 - be[ids] * h1))
    jac = np.column_stack(cols)
    return {"c0": c0, "c1": c1, "fitted": fitted, "residual": p.x - fitted, "jac": jac}


@pytest.mark.parametrize(
    ("d", "d_c", "jitter"),
    [
        (50.0, (0.0,), 0.0),  # under-damped
        (2 * np.sqrt(1000.0 * 30.0), (0.0,), 0.0),  # critically damped at the middle k
        (600.0, (0.0,), 0.2),  # over-damped, irregular samples
        (0.0, (0.0,), 0.0),  # undamped
        (50.0, (20.0, 60.0), 0.0),  # controller damping per trial
    ],
)
def test_the_evaluation_equals_the_closed_forms_column_by_column(
    d: float, d_c: tuple[float, ...], jitter: float
) -> None:
    p = trial_set(30.0, d, d_c=d_c, jitter=jitter, seed=3)
    m_eval, d_eval = 31.0, d * 1.05 + 1.0  # away from the truth: nothing is zero by accident
    ref = numpy_reference(p, m_eval, d_eval)
    ev = evaluate(p, m_eval, d_eval, fitted=True)
    np.testing.assert_allclose(ev.coef[:, 0], ref["c0"], rtol=1e-10)
    np.testing.assert_allclose(ev.coef[:, 1], ref["c1"], rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(ev.fitted, ref["fitted"], rtol=0, atol=1e-13)
    r, jac = ref["residual"], ref["jac"]
    assert ev.cost == pytest.approx(float(r @ r), rel=1e-11)
    np.testing.assert_allclose(ev.normal[:, :2], jac.T @ jac, rtol=1e-10)
    np.testing.assert_allclose(ev.normal[:, 2], jac.T @ r, rtol=1e-8)
    np.testing.assert_allclose(ev.sums[:, 0], p.seg.sums(r * r), rtol=1e-11)
    np.testing.assert_allclose(
        ev.sums[:, 1:], np.column_stack([p.seg.sums(p.x), p.seg.sums(p.x**2)])
    )
    fixed = evaluate(p, m_eval, d_eval, fit_mass=False)  # the damping column alone
    np.testing.assert_allclose(fixed.normal[0, 0], jac[:, 1] @ jac[:, 1], rtol=1e-10)
    np.testing.assert_allclose(fixed.normal[0, 1], jac[:, 1] @ r, rtol=1e-8)
    assert fixed.fitted.size == 0


def test_predict_is_the_least_squares_response() -> None:
    p = trial_set(30.0, 50.0, seed=4)
    trials = [
        TrialData(t, x, k) for t, x, k in zip(p.split(p.t), p.split(p.x), p.k_trial, strict=True)
    ]
    (first, *_) = predict(trials, m=30.0, d_intrinsic=50.0)
    h0, h1 = basis(30.0, 50.0, 800.0, trials[0].t)
    coef, *_ = np.linalg.lstsq(np.column_stack([h0, h1]), trials[0].x, rcond=None)
    np.testing.assert_allclose(first, coef[0] * h0 + coef[1] * h1, rtol=0, atol=1e-13)


@pytest.mark.parametrize(
    ("d", "d_c", "mass"), [(50.0, (0.0,), None), (80.0, (30.0,), None), (50.0, (0.0,), 29.0)]
)
def test_the_minimum_is_scipys(d: float, d_c: tuple[float, ...], mass: float | None) -> None:
    """The refinement lands where scipy's MINPACK Levenberg-Marquardt, run to a tight
    tolerance on the same projected residual and Jacobian, lands."""
    p = trial_set(30.0, d, d_c=d_c, seed=5)
    trials = [
        TrialData(t, x, k, dc)
        for t, x, k, dc in zip(p.split(p.t), p.split(p.x), p.k_trial, p.dc_trial, strict=True)
    ]
    lin = fit_linear(trials, mass=mass)
    oe = fit_output_error(trials, start=lin, mass=mass)
    m_fixed = mass

    def unpack(theta: FloatArray) -> tuple[float, float]:
        if m_fixed is not None:
            return m_fixed, float(theta[0])
        return float(np.exp(theta[0])), float(theta[1])

    def residual(theta: FloatArray) -> FloatArray:
        return numpy_reference(p, *unpack(theta))["residual"]

    def jacobian(theta: FloatArray) -> FloatArray:
        m, _ = unpack(theta)
        jac = numpy_reference(p, *unpack(theta))["jac"]
        if m_fixed is not None:
            return jac[:, 1:]
        return jac * np.array([m, 1.0])

    theta0 = np.array([lin.d_intrinsic] if mass else [np.log(lin.m), lin.d_intrinsic])
    tight = {"ftol": 1e-15, "xtol": 1e-15, "gtol": 1e-15}
    sol = optimize.least_squares(residual, theta0, jac=jacobian, method="lm", **tight)
    m_ref, d_ref = unpack(sol.x)
    assert oe.m == pytest.approx(m_ref, rel=1e-9)
    assert oe.d_intrinsic == pytest.approx(d_ref, rel=1e-9)
    assert oe.nfev is not None
    assert oe.nfev <= 10
    # Its covariance is σ² (JᵀJ)⁻¹ at the optimum.
    jac = numpy_reference(p, oe.m, oe.d_intrinsic)["jac"]
    r = numpy_reference(p, oe.m, oe.d_intrinsic)["residual"]
    cov = float(r @ r) / oe.dof * np.linalg.inv(jac.T @ jac)
    if mass is None:
        np.testing.assert_allclose(np.array(oe.cov), cov, rtol=1e-6)
    else:
        assert oe.cov[1][1] == pytest.approx(float(r @ r) / oe.dof / (jac[:, 1] @ jac[:, 1]))


def test_levenberg_marquardt_on_rosenbrock() -> None:
    """A problem where plain Gauss-Newton steps overshoot: the damping finds the valley."""

    def at(theta: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        x, y = theta
        r = np.array([10.0 * (y - x * x), 1.0 - x])
        jac = np.array([[-20.0 * x, 10.0], [-1.0, 0.0]])
        return float(r @ r), jac.T @ jac, jac.T @ r

    theta, nfev = levenberg_marquardt(at, np.array([-1.2, 1.0]), x_scale=np.ones(2))
    np.testing.assert_allclose(theta, [1.0, 1.0], rtol=1e-9)
    assert nfev < 100


def test_levenberg_marquardt_stops_at_a_non_finite_start_and_after_its_budget() -> None:
    def bad(theta: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        return float("inf"), np.eye(1), np.zeros(1)

    theta, nfev = levenberg_marquardt(bad, np.array([1.0]), x_scale=np.ones(1))
    assert nfev == 1
    assert theta[0] == 1.0

    def slow(theta: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        # r = exp(θ): every step lowers the cost, none reaches the infimum at -inf.
        r = float(np.exp(theta[0]))
        return r * r, np.array([[r * r]]), np.array([r * r])

    _, nfev = levenberg_marquardt(slow, np.array([0.0]), x_scale=np.ones(1), max_nfev=7)
    assert nfev == 7


def test_a_start_without_a_damping_still_converges() -> None:
    p = trial_set(30.0, 50.0, seed=6)
    trials = [
        TrialData(t, x, k) for t, x, k in zip(p.split(p.t), p.split(p.x), p.k_trial, strict=True)
    ]
    lin = fit_linear(trials)
    nan_start = type(lin)(**{**lin.__dict__, "d_intrinsic": float("nan")})
    good = fit_output_error(trials, start=lin)
    oe = fit_output_error(trials, start=nan_start)
    assert oe.m == pytest.approx(good.m, rel=1e-8)
    assert oe.d_intrinsic == pytest.approx(good.d_intrinsic, rel=1e-8)


def test_a_response_that_overflows_is_an_infinite_cost_without_warnings() -> None:
    """A Levenberg-Marquardt step far off (a tiny mass, a negative damping) makes responses
    that overflow: the evaluation says so by an infinite cost, which the step is then
    rejected for, and warns of nothing."""
    import warnings

    p = trial_set(30.0, 50.0, seed=7)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ev = evaluate(p, 1e-3, -50.0)
    assert ev.cost == np.inf


def test_trials_too_short_for_the_refinement_give_estimates_not_an_error() -> None:
    """Every trial of 4 samples: 2 unknowns per trial leave almost nothing to fit, and the
    refinement may find no finite response near its start; both estimators still return
    (with intervals NaN where there is nothing to say), without warnings."""
    import warnings

    from impplan_cli.core.identification.fit import identify_axis

    rng = np.random.default_rng(8)
    t = np.arange(4) / 400.0
    trials = [
        TrialData(t, response(30.0, 50.0, k, t, x0=0.02) + rng.normal(scale=1e-4, size=4), k)
        for k in (800.0, 1200.0)
        for _ in range(3)
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for mass in (None, 30.0):
            res = identify_axis(trials, mass=mass)
            assert res.output_error.m > 0
            assert res.linear.dof >= 1
