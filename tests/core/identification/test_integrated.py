"""The integrated-form estimator's passes against their definitions.

The reference builds the same estimate from :class:`Integrator` (the cumulative integral
as a linear operator, with its adjoint, in compiled loops of their own), explicit per-window
affine projections, :func:`numpy.linalg.lstsq` and the closed-form free response; the
estimator's passes over all trials at once must agree with it to rounding, on uniform and
jittered sample times, with and without a fixed mass, for any damping ratio. The cubic rule
itself is checked against exact integrals of cubics and its adjoint against the transpose.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from impplan_cli.core.dynamics.free_response import Integrator, Segments, basis
from impplan_cli.core.identification.estimators import MIN_WINDOW, TrialData, TrialSet, fit_linear
from tests.core.identification.test_fit import trials_for


def _project(v: np.ndarray, t: np.ndarray, seg: Segments) -> tuple[np.ndarray, np.ndarray]:
    """``v`` minus its least-squares ``a + b (t - t_first)`` per segment; and the (a, b)."""
    out = np.empty_like(v)
    fits = []
    for s, n in zip(seg.starts, seg.counts, strict=True):
        tau = t[s : s + n] - t[s]
        basis_ = np.column_stack([np.ones(n), tau])
        ab, *_ = np.linalg.lstsq(basis_, v[s : s + n], rcond=None)
        out[s : s + n] = v[s : s + n] - basis_ @ ab
        fits.append(ab)
    return out, np.array(fits)


def _reference(trials: list, windows: Segments, mass: float | None) -> dict[str, object]:
    """The integrated-form estimate in numpy operators (docstring of :func:`fit_linear`)."""
    p = TrialSet(trials)
    integ = Integrator(p.t, p.seg)
    x1 = integ(p.x)
    x2 = integ(x1)
    c1, c2 = -x1, -p.k * x2
    y = p.x if mass is None else p.x - c2 / mass
    cols = [c1, c2] if mass is None else [c1]
    perp = [_project(c, p.t, windows)[0] for c in cols]
    a_perp = np.column_stack(perp)
    y_perp = _project(y, p.t, windows)[0]
    theta, *_ = np.linalg.lstsq(a_perp, y_perp, rcond=None)
    beta = theta[0]
    alpha = theta[1] if mass is None else 1.0 / mass
    m = 1.0 / alpha
    rest = p.x - beta * c1 - alpha * c2
    _, fits = _project(rest, p.t, windows)
    firsts = np.searchsorted(windows.starts, p.seg.starts)
    x0 = fits[firsts, 0]
    v0 = fits[firsts, 1] - beta * x0
    h0, h1 = basis(m, beta * m, p.k, p.t)
    fitted = x0[p.seg.ids] * h0 + v0[p.seg.ids] * h1
    dof = p.n - len(theta) - 2 * p.seg.n
    sigma2 = float(np.sum((p.x - fitted) ** 2)) / dof
    mt = np.column_stack(
        [c + integ.adjoint(beta * c + alpha * integ.adjoint(p.k * c)) for c in perp]
    )
    g_inv = np.linalg.inv(a_perp.T @ a_perp)
    cov_ab = sigma2 * g_inv @ (mt.T @ mt) @ g_inv
    if mass is None:
        jac = np.array([[0.0, -m * m], [m, -beta * m * m]])
        cov_d = (jac @ cov_ab @ jac.T)[1, 1]
    else:
        cov_d = cov_ab[0, 0] * m * m
    return {"m": m, "d": beta * m, "x0": x0, "v0": v0, "fitted": fitted, "var_d": cov_d}


@pytest.mark.parametrize("zeta", [0.05, 0.4, 1.0, 1.8])
@pytest.mark.parametrize("jitter", [0.0, 0.2])
@pytest.mark.parametrize("mass", [None, 31.0])
def test_whole_trials_match_the_operator_form(
    zeta: float, jitter: float, mass: float | None
) -> None:
    m, k = 30.0, (800.0, 1200.0)
    d = zeta * 2 * np.sqrt(k[0] * m)
    trials = trials_for(m, d, k, (0.02, 0.05), reps=2, noise=5e-4, jitter=jitter, v0=0.03)
    est = fit_linear(trials, mass=mass, window_periods=None)
    ref = _reference(trials, TrialSet(trials).seg, mass)
    assert est.m == pytest.approx(ref["m"], rel=1e-10)
    assert est.d_intrinsic == pytest.approx(ref["d"], rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(est.x0, ref["x0"], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(est.xdot0, ref["v0"], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(np.concatenate(est.fitted), ref["fitted"], rtol=0, atol=1e-10)
    assert est.cov[1][1] == pytest.approx(ref["var_d"], rel=1e-8)


@pytest.mark.parametrize("mass", [None, 30.0])
def test_windows_project_the_trial_integrals(mass: float | None) -> None:
    trials = trials_for(30.0, 50.0, (800.0, 1000.0, 1200.0), (0.02, 0.05), noise=5e-4, jitter=0.1)
    est = fit_linear(trials, mass=mass)
    p = TrialSet(trials)
    m_window = mass or fit_linear(trials, window_periods=None).m  # the first pass's mass
    windows, _ = p.windows(2 * np.pi * np.sqrt(m_window / p.k[p.seg.starts]))
    assert windows.n == 2 * p.seg.n  # periods of 1.0 to 1.2 s in trials of 2 s
    ref = _reference(trials, windows, mass)
    assert est.d_intrinsic == pytest.approx(ref["d"], rel=1e-9)
    assert est.cov[1][1] == pytest.approx(ref["var_d"], rel=1e-8)
    # Restarting the integrals at each window differs only by the integration rule at the
    # windows' edges (one-sided there): far below the estimate's uncertainty.
    restarted = Integrator(p.t, windows)
    x1 = restarted(p.x)
    c = np.column_stack([-x1, -p.k * restarted(x1)])
    a = np.column_stack([_project(col, p.t, windows)[0] for col in c.T])
    y = _project(p.x, p.t, windows)[0]
    theta, *_ = np.linalg.lstsq(
        a if mass is None else a[:, :1], y - (0 if mass is None else a[:, 1] / mass), rcond=None
    )
    m_restart = 1 / theta[1] if mass is None else mass
    assert theta[0] * m_restart == pytest.approx(est.d_intrinsic, rel=1e-5)


def _windows_by_rule(t: np.ndarray, length: float) -> list[int]:
    """The window rule of :meth:`TrialSet.windows`, for one trial, in plain Python."""
    n = len(t)
    if not (np.isfinite(length) and length > 0):
        return [n]
    edges = []
    i = 1
    while i * length < t[-1]:
        edges.append(int(np.searchsorted(t, i * length, side="left")))
        i += 1
    pieces = [b - a for a, b in pairwise([0, *edges, n]) if b > a]
    merged: list[int] = []
    for c in pieces:
        if merged and (c < MIN_WINDOW or c < 0.5 * pieces[0]):
            merged[-1] += c
        else:
            merged.append(c)
    if merged[0] < MIN_WINDOW and len(merged) > 1:
        head = merged.pop(0)  # (``merged[1] += merged.pop(0)`` would add to the third)
        merged[0] += head
    return merged


@settings(max_examples=60, deadline=None)
@given(
    counts=st.lists(st.integers(4, 300), min_size=1, max_size=4),
    lengths=st.lists(
        st.one_of(st.floats(1e-4, 3.0), st.just(float("nan")), st.just(0.0)),
        min_size=4,
        max_size=4,
    ),
    seed=st.integers(0, 100),
)
@example(counts=[4, 84, 23], lengths=[1.0, float("nan"), 0.021484375, 1.0], seed=96)
@example(counts=[4, 84, 15], lengths=[1.0, float("nan"), 0.021484375, 1.0], seed=96)
def test_windows_follow_the_rule(counts: list[int], lengths: list[float], seed: int) -> None:
    rng = np.random.default_rng(seed)
    trials = []
    for n in counts:
        t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, n - 1) / 400)])
        trials.append(type("T", (), {"t": t, "x": np.zeros(n), "k": 1.0})())
    p = TrialSet(trials)
    windows, firsts = p.windows(np.array(lengths[: len(counts)]))
    expected: list[int] = []
    want_firsts = []
    for tr, length in zip(trials, lengths, strict=False):
        want_firsts.append(len(expected))
        expected += _windows_by_rule(tr.t, length)
    assert windows.counts.tolist() == expected
    assert firsts.tolist() == want_firsts


@pytest.mark.parametrize("zeta", [0.0, 0.3, 1.0, 2.5])
def test_free_responses_follow_the_closed_form(zeta: float) -> None:
    m, k = 2.0, np.array([50.0, 200.0])
    d = zeta * 2 * np.sqrt(k[0] * m)
    rng = np.random.default_rng(3)
    ts = [
        np.arange(500) / 400.0,
        np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, 399) / 400)]),
    ]
    trials = [
        type("T", (), {"t": t, "x": np.sin(t), "k": kk})() for t, kk in zip(ts, k, strict=True)
    ]
    p = TrialSet(trials)
    x0, v0 = np.array([0.03, -0.01]), np.array([0.2, 0.5])
    fitted, sums = p.free_responses(m, d, x0, v0)
    h0, h1 = basis(m, d, p.k, p.t)
    exact = x0[p.seg.ids] * h0 + v0[p.seg.ids] * h1
    np.testing.assert_allclose(fitted, exact, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sums[:, 0], p.seg.sums((p.x - exact) ** 2), rtol=1e-9)
    np.testing.assert_allclose(sums[:, 1:], np.column_stack([p.seg.sums(p.x), p.seg.sums(p.x**2)]))


@pytest.mark.parametrize("zeta", [0.05, 0.4, 1.8])
@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_the_rough_mass_is_the_whole_trial_estimate(zeta: float, jitter: float) -> None:
    """The mass that sizes the windows is the estimate's over whole trials."""
    from impplan_cli.core.identification.estimators import _Integrated

    m, k = 30.0, (800.0, 1000.0, 1200.0)
    d = zeta * 2 * np.sqrt(k[0] * m)
    trials = trials_for(m, d, k, (0.02, 0.05), reps=2, noise=5e-4, jitter=jitter, v0=0.03)
    rough_mass = _Integrated(TrialSet(trials)).rough_mass()
    assert rough_mass == pytest.approx(fit_linear(trials, window_periods=None).m, rel=1e-12)
    assert rough_mass == pytest.approx(m, rel=0.1)  # (rough: the windows need a period)


def _trials(counts: list[int], kind: str, seed: int) -> TrialSet:
    """Trials of the given lengths at about 400 Hz: ``regular`` (i / 400), ``ns`` (stamps
    rounded to the nanosecond, as logs give them), ``jitter`` (intervals 0.5 to 1.5 of the
    period) or ``gap`` (regular with one longer interval)."""
    rng = np.random.default_rng(seed)
    trials = []
    for n in counts:
        t = np.arange(n) / 400.0
        if kind == "ns":
            t = np.round((t + rng.uniform(0, 1e-3)) * 1e9) / 1e9
            t -= t[0]
        elif kind == "jitter":
            t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, n - 1) / 400)])
        elif kind == "gap" and n > 6:
            t[n // 2 :] += 1e-3
        x = np.sin(7.0 * t + seed) * np.exp(-t) + rng.normal(scale=1e-3, size=n)
        trials.append(TrialData(t, x, 900.0))
    return TrialSet(trials)


@pytest.mark.parametrize("kind", ["regular", "ns", "jitter", "gap"])
def test_the_cubic_rule_is_exact_for_cubics(kind: str) -> None:
    """On any sample times, the running integral of a cubic is its antiderivative (trials of
    4 samples included: a single cubic through all of them)."""
    from impplan_cli.core.identification.integrated import CubicRule

    p = _trials([4, 5, 6, 37, 400], kind, seed=1)
    rule = CubicRule.on(p.t, p.seg)
    coef = np.array([0.3, -2.0, 5.0, -7.0])  # c0 + c1 t + c2 t² + c3 t³
    f = np.polynomial.polynomial.polyval(p.t, coef)
    exact = np.polynomial.polynomial.polyval(p.t, np.polynomial.polynomial.polyint(coef))
    np.testing.assert_allclose(rule.integrate(f), exact, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("kind", ["regular", "ns", "jitter", "gap"])
def test_the_cubic_rule_is_the_compiled_operator_and_its_adjoint_the_transpose(kind: str) -> None:
    from impplan_cli.core.identification.integrated import CubicRule

    p = _trials([4, 5, 9, 120, 4, 333], kind, seed=2)
    rule = CubicRule.on(p.t, p.seg)
    reference = Integrator(p.t, p.seg)
    rng = np.random.default_rng(3)
    f, v = rng.normal(size=p.n), rng.normal(size=p.n)
    lf, ltv = rule.integrate(f), rule.adjoint(v)
    np.testing.assert_allclose(lf, reference(f), rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(ltv, reference.adjoint(v), rtol=1e-11, atol=1e-14)
    assert float(lf @ v) == pytest.approx(float(f @ ltv), rel=1e-12)  # <L f, v> = <f, Lᵀ v>
    assert (lf[p.seg.starts] == 0.0).all()


def test_running_sums_restart_at_every_segment() -> None:
    from impplan_cli.core.identification.integrated import running_sums

    seg = Segments.from_counts([1, 4, 2, 7])
    v = np.random.default_rng(4).normal(size=14)
    pieces = zip(seg.starts, seg.counts, strict=True)
    want = np.concatenate([np.cumsum(v[s : s + n]) for s, n in pieces])
    np.testing.assert_allclose(running_sums(v, seg), want, rtol=1e-14, atol=1e-15)


def test_a_fixed_mass_on_trials_without_motion_gives_nan_not_an_error() -> None:
    t = np.arange(400) / 400.0
    trials = [type("T", (), {"t": t, "x": np.zeros(400), "k": k})() for k in (800.0, 1200.0)]
    est = fit_linear(trials, mass=30.0)
    assert est.m == 30.0
    assert np.isnan(est.d_intrinsic)
    assert np.isnan(est.d_intrinsic_ci95).all()
