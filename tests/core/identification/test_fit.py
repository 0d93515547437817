"""Joint least-squares identification of m and d_intrinsic on closed-form free responses."""

from __future__ import annotations

import numpy as np
import pytest

from impplan_cli.core.dynamics.free_response import damping_ratio, natural_frequency, response
from impplan_cli.core.identification.fit import (
    TrialData,
    distinct_k,
    fit_linear,
    fit_output_error,
    fit_percent,
    identify_axis,
    predict,
)
from impplan_cli.errors import InputError

PAPER_K = (800.0, 1000.0, 1200.0)
PAPER = {
    "x": (30.0, 50.4885, (0.010, 0.020, 0.035, 0.050)),
    "y": (30.0, 64.4859, (0.010, 0.020, 0.035, 0.050)),
    "z": (30.0, 75.6533, (0.050, 0.100, 0.150, 0.170)),
}
ROTATIONAL = {
    "roll": (1.2, 4.0, (200.0, 300.0, 400.0), (0.02, 0.05, 0.1)),
    "yaw": (2.5, 9.0, (200.0, 300.0, 400.0), (0.02, 0.05, 0.1)),
}


def trials_for(
    m: float,
    d: float,
    ks: tuple[float, ...],
    x0s: tuple[float, ...],
    *,
    reps: int = 3,
    noise: float = 0.0,
    seed: int = 0,
    duration: float = 2.0,
    fs: float = 400.0,
    jitter: float = 0.0,
    v0: float = 0.0,
) -> list[TrialData]:
    rng = np.random.default_rng(seed)
    out = []
    for k in ks:
        for x0 in x0s:
            for _ in range(reps):
                n = int(duration * fs)
                dt = np.full(n - 1, 1 / fs) * (1 + jitter * rng.uniform(-1, 1, n - 1))
                t = np.concatenate([[0.0], np.cumsum(dt)])
                x = response(m, d, k, t, x0=x0, v0=v0) + rng.normal(scale=noise, size=n)
                out.append(TrialData(t, x, k))
    return out


def inside(ci: tuple[float, float], value: float) -> bool:
    return ci[0] <= value <= ci[1]


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_noise_free_recovers_the_truth(axis: str) -> None:
    m, d, x0s = PAPER[axis]
    result = identify_axis(trials_for(m, d, PAPER_K, x0s), axis=axis)
    for est in (result.linear, result.output_error):
        assert est.m == pytest.approx(m, rel=1e-6)
        assert est.d_intrinsic == pytest.approx(d, rel=1e-6)
        assert est.fit_percent > 99.99
        assert est.cv is not None
        assert est.cv.fit_percent > 99.99
        assert [k for k, *_ in est.cv.by_k] == list(PAPER_K)
    assert result.k_values == PAPER_K


@pytest.mark.parametrize(("axis", "seed"), [("x", 11), ("y", 12), ("z", 13)])
def test_seeded_noise_within_two_percent_and_ci_contains_truth(axis: str, seed: int) -> None:
    m, d, x0s = PAPER[axis]
    trials = trials_for(m, d, PAPER_K, x0s, noise=5e-4, seed=seed)
    result = identify_axis(trials, axis=axis)
    for est in (result.linear, result.output_error):
        assert est.m == pytest.approx(m, rel=0.02)
        assert est.d_intrinsic == pytest.approx(d, rel=0.02)
        assert inside(est.m_ci95, m), (est.method, est.m_ci95)
        assert inside(est.d_intrinsic_ci95, d), (est.method, est.d_intrinsic_ci95)
        assert est.sigma == pytest.approx(5e-4, rel=0.05)
    # The refinement is the more precise of the two.
    lin, oe = result.linear, result.output_error
    assert (
        oe.d_intrinsic_ci95[1] - oe.d_intrinsic_ci95[0]
        < lin.d_intrinsic_ci95[1] - (lin.d_intrinsic_ci95[0])
    )


def test_confidence_intervals_cover_the_truth_about_95_percent_of_the_time() -> None:
    m, d = 30.0, 50.4885
    hits = {"linear": [0, 0], "output_error": [0, 0]}
    runs = 40
    for seed in range(runs):
        trials = trials_for(m, d, PAPER_K, (0.01, 0.03), reps=1, noise=3e-4, seed=100 + seed)
        lin = fit_linear(trials)
        oe = fit_output_error(trials, start=lin)
        for est in (lin, oe):
            hits[est.method][0] += inside(est.m_ci95, m)
            hits[est.method][1] += inside(est.d_intrinsic_ci95, d)
    for method, (hm, hd) in hits.items():
        # 95 % nominal; with 40 runs, fewer than 33 hits would be very unlikely (p < 0.2 %).
        assert hm >= 33, (method, hm)
        assert hd >= 33, (method, hd)


@pytest.mark.parametrize("axis", ["roll", "yaw"])
def test_rotational_axes(axis: str) -> None:
    m, d, ks, x0s = ROTATIONAL[axis]
    exact = identify_axis(trials_for(m, d, ks, x0s), axis=axis)
    noisy = identify_axis(trials_for(m, d, ks, x0s, noise=2e-4, seed=7), axis=axis)
    for est in (exact.linear, exact.output_error):
        assert est.m == pytest.approx(m, rel=1e-6)
        assert est.d_intrinsic == pytest.approx(d, rel=1e-6)
    for est in (noisy.linear, noisy.output_error):
        assert est.m == pytest.approx(m, rel=0.02)
        assert est.d_intrinsic == pytest.approx(d, rel=0.02)
        assert inside(est.m_ci95, m)
        assert inside(est.d_intrinsic_ci95, d)


@pytest.mark.parametrize("zeta", [0.0, 0.5, 1.0, 1.8])
def test_any_damping_ratio_and_initial_velocity(zeta: float) -> None:
    m = 30.0
    d = zeta * 2 * np.sqrt(1000.0 * m)
    trials = trials_for(m, d, PAPER_K, (0.01, 0.05), reps=1, v0=0.05)
    result = identify_axis(trials, cross_validate=False)
    for est in (result.linear, result.output_error):
        assert est.m == pytest.approx(m, rel=1e-6)
        assert est.d_intrinsic == pytest.approx(d, rel=1e-6, abs=1e-6)
        np.testing.assert_allclose(est.xdot0, 0.05, rtol=1e-5)


def test_non_uniform_sampling() -> None:
    trials = trials_for(30.0, 50.4885, PAPER_K, (0.02,), reps=2, jitter=0.3, seed=4)
    result = identify_axis(trials, cross_validate=False)
    for est in (result.linear, result.output_error):
        assert est.m == pytest.approx(30.0, rel=1e-6)
        assert est.d_intrinsic == pytest.approx(50.4885, rel=1e-6)


def test_initial_conditions_and_fitted_responses() -> None:
    trials = trials_for(30.0, 50.4885, PAPER_K, (0.01, 0.05), reps=1)
    result = identify_axis(trials)
    oe = result.output_error
    np.testing.assert_allclose(oe.x0, [tr.x[0] for tr in trials], rtol=1e-9)
    np.testing.assert_allclose(oe.xdot0, 0.0, atol=1e-9)
    for tr, fitted, resid in zip(trials, oe.fitted, oe.residuals(trials), strict=True):
        np.testing.assert_allclose(fitted, tr.x, rtol=0, atol=1e-10)
        assert np.max(np.abs(resid)) < 1e-10
    assert len(oe.trial_fit_percent) == len(trials)
    assert np.all(oe.trial_fit_percent > 99.999)


def test_output_error_converges_from_a_poor_start() -> None:
    trials = trials_for(30.0, 50.4885, PAPER_K, (0.02,), reps=1, noise=1e-4, seed=5)
    lin = fit_linear(trials)
    poor = type(lin)(**{**lin.__dict__, "m": 12.0, "d_intrinsic": 0.0})
    oe = fit_output_error(trials, start=poor)
    good = fit_output_error(trials, start=lin)
    assert oe.m == pytest.approx(good.m, rel=1e-6)
    assert oe.d_intrinsic == pytest.approx(good.d_intrinsic, rel=1e-6)


def test_implied_damping_ratio_and_natural_frequency() -> None:
    m, d = 30.0, 50.4885
    hits = 0
    runs = 30
    for seed in range(runs):
        trials = trials_for(m, d, PAPER_K, (0.02,), reps=1, noise=3e-4, seed=300 + seed)
        est = identify_axis(trials, cross_validate=False).output_error
        for k in PAPER_K:
            implied = est.implied(k)
            assert implied.zeta == pytest.approx(damping_ratio(est.m, est.d_intrinsic, k))
            assert implied.omega_n == pytest.approx(natural_frequency(est.m, k))
            hits += inside(implied.zeta_ci95, damping_ratio(m, d, k))
            hits += inside(implied.omega_n_ci95, natural_frequency(m, k))
    assert hits >= 0.85 * runs * 2 * len(PAPER_K)


def test_single_stiffness_is_not_identifiable_without_a_mass() -> None:
    trials = trials_for(30.0, 50.4885, (1000.0,), (0.01, 0.05))
    with pytest.raises(InputError, match=r"not separately identifiable.*single stiffness"):
        identify_axis(trials, axis="y")


def test_single_stiffness_with_a_fixed_mass_fits_the_damping() -> None:
    trials = trials_for(30.0, 50.4885, (1000.0,), (0.01, 0.05), noise=3e-4, seed=18)
    result = identify_axis(trials, mass=30.0)
    for est in (result.linear, result.output_error):
        assert est.m_fixed
        assert est.m == 30.0
        assert est.m_ci95 == (30.0, 30.0)
        assert est.d_intrinsic == pytest.approx(50.4885, rel=0.02)
        assert inside(est.d_intrinsic_ci95, 50.4885)
        assert est.cv is None  # nothing to hold out
    exact = identify_axis(trials_for(30.0, 50.4885, (1000.0,), (0.02,)), mass=30.0)
    assert exact.output_error.d_intrinsic == pytest.approx(50.4885, rel=1e-6)


def test_fixed_mass_with_several_stiffness_values_cross_validates() -> None:
    trials = trials_for(30.0, 50.4885, PAPER_K, (0.02,), reps=1)
    result = identify_axis(trials, mass=30.0)
    assert result.output_error.cv is not None
    assert result.output_error.cv.fit_percent > 99.99


def test_a_wrong_mass_shows_in_the_fit() -> None:
    trials = trials_for(30.0, 50.4885, PAPER_K, (0.02,), reps=1)
    right = identify_axis(trials, mass=30.0, cross_validate=False).output_error
    wrong = identify_axis(trials, mass=20.0, cross_validate=False).output_error
    assert right.fit_percent > 99.99
    assert wrong.fit_percent < 80.0


def test_cross_validation_predicts_held_out_stiffness() -> None:
    trials = trials_for(30.0, 50.4885, PAPER_K, (0.02, 0.04), reps=1, noise=2e-4, seed=9)
    est = identify_axis(trials).output_error
    assert est.cv is not None
    assert est.cv.fit_percent <= est.fit_percent + 0.05
    assert est.cv.fit_percent > est.fit_percent - 1.0
    for k, fit, m, d in est.cv.by_k:
        assert k in PAPER_K
        assert fit > 90
        assert m == pytest.approx(30.0, rel=0.02)
        assert d == pytest.approx(50.4885, rel=0.05)


def test_predict_uses_least_squares_initial_conditions() -> None:
    trials = trials_for(30.0, 50.4885, (800.0,), (0.03,), reps=1, v0=0.02)
    (pred,) = predict(trials, m=30.0, d_intrinsic=50.4885)
    np.testing.assert_allclose(pred, trials[0].x, rtol=0, atol=1e-12)


def test_fit_percent() -> None:
    y = np.sin(np.linspace(0, 6, 100))
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0)
    assert np.isnan(fit_percent(np.ones(5), np.ones(5)))


def test_distinct_k_groups_nearly_equal_values() -> None:
    trials = [TrialData(np.arange(5.0), np.ones(5), k) for k in (800.0, 800.0 + 1e-7, 1000.0)]
    assert distinct_k(trials) == (800.0, 1000.0)


def test_nan_and_no_trials_are_errors() -> None:
    trials = trials_for(30.0, 50.4885, PAPER_K, (0.02,), reps=1)
    trials[1].x[10] = np.nan
    with pytest.raises(InputError, match="NaN"):
        identify_axis(trials)
    with pytest.raises(InputError, match="no accepted trials on axis z"):
        identify_axis([], axis="z")
    with pytest.raises(InputError, match="mass must be positive"):
        identify_axis(trials_for(30.0, 50.0, (800.0,), (0.02,), reps=1), mass=-1.0)


def test_the_finite_check_survives_an_overflowing_sum() -> None:
    from impplan_cli.core.identification.estimators import _all_finite

    assert _all_finite(np.array([1e308, 1e308, -1e308]))  # the sum overflows; all finite
    assert not _all_finite(np.array([1.0, np.nan, 2.0]))
    assert not _all_finite(np.array([np.inf, -np.inf]))
    assert not _all_finite(np.array([1e308, 1e308, np.inf]))


def damped_trials(
    m: float, d: float, d_cs: tuple[float, ...], *, noise: float, seed: int, fixed: bool = False
) -> list[TrialData]:
    """Trials of the paper's design, each repetition at its own controller damping d_c."""
    rng = np.random.default_rng(seed)
    t = np.arange(800) / 400.0
    out = []
    for k in PAPER_K:
        for x0 in (0.01, 0.02, 0.035, 0.05):
            for d_c in d_cs:
                x = response(m, d + d_c, k, t, x0=x0) + rng.normal(scale=noise, size=len(t))
                out.append(TrialData(t, x, k, d_c))
    return out


def test_controller_damping_is_subtracted_from_the_total_exactly() -> None:
    """Noise-free: m x'' + (d_intrinsic + d_c) x' + k x = 0 with d_c of 0, 40 and 120 N s/m
    gives back d_intrinsic itself from both estimators, a fixed mass too."""
    trials = damped_trials(30.0, 50.4885, (0.0, 40.0, 120.0), noise=0.0, seed=0)
    result = identify_axis(trials)
    for est in (result.linear, result.output_error):
        assert est.m == pytest.approx(30.0, rel=1e-6)
        assert est.d_intrinsic == pytest.approx(50.4885, rel=1e-6)
        assert est.fit_percent > 99.99
    fixed = identify_axis(trials, mass=30.0)
    assert fixed.output_error.d_intrinsic == pytest.approx(50.4885, rel=1e-6)
    assert fixed.linear.d_intrinsic == pytest.approx(50.4885, rel=1e-6)
    # Ignoring d_c would have fitted a much larger damping.
    ignored = identify_axis([TrialData(tr.t, tr.x, tr.k) for tr in trials])
    assert ignored.output_error.d_intrinsic > 80.0


def test_controller_damping_intervals_cover_the_truth() -> None:
    hits = {"linear": 0, "output_error": 0}
    for seed in range(40):
        trials = damped_trials(30.0, 50.0, (20.0, 60.0), noise=5e-4, seed=100 + seed)
        res = identify_axis(trials, cross_validate=False)
        for est in (res.linear, res.output_error):
            both = inside(est.m_ci95, 30.0) and inside(est.d_intrinsic_ci95, 50.0)
            hits[est.method] += both
            assert est.d_intrinsic == pytest.approx(50.0, rel=0.01)
    assert min(hits.values()) >= 34, hits  # ~95 % of 40 (joint coverage of two ~95 % intervals)


def test_output_error_stopped_at_its_cap_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    from impplan_cli.core.identification import output_error

    trials = trials_for(30.0, 50.4885, PAPER_K, (0.02,), reps=1, noise=1e-4, seed=5)
    lin = fit_linear(trials)
    poor = type(lin)(**{**lin.__dict__, "m": 12.0, "d_intrinsic": 0.0})
    assert fit_output_error(trials, start=poor).converged
    monkeypatch.setattr(output_error, "MAX_EVALUATIONS", 2)
    capped = fit_output_error(trials, start=poor)
    assert not capped.converged
    assert capped.nfev is not None
    assert capped.nfev <= 3
