"""The compiled integrated-form estimator against its definition in numpy operators.

The reference builds the same estimate from :class:`Integrator` (the cumulative integral
as a linear operator, with its adjoint), explicit per-window affine projections,
:func:`numpy.linalg.lstsq` and the closed-form free response; the compiled loops must
agree with it to rounding, on uniform and jittered sample times, with and without a fixed
mass, for any damping ratio.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from impplan_cli.core.dynamics.free_response import Integrator, Segments, basis
from impplan_cli.core.identification.estimators import MIN_WINDOW, TrialSet, fit_linear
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
    """The mass that sizes the windows, from moments in one pass, is the whole-trial
    estimate's to a few digits fewer than rounding."""
    from impplan_cli.core.identification.estimators import _Integrated

    m, k = 30.0, (800.0, 1000.0, 1200.0)
    d = zeta * 2 * np.sqrt(k[0] * m)
    trials = trials_for(m, d, k, (0.02, 0.05), reps=2, noise=5e-4, jitter=jitter, v0=0.03)
    work = _Integrated(TrialSet(trials))
    rough_mass = work.rough_mass()
    rough = work.rough.copy()
    exact = fit_linear(trials, window_periods=None).m
    work.solve(work.p.seg, mass=None)
    scale = np.sqrt(np.outer(np.diag(work.gram), np.diag(work.gram)))
    np.testing.assert_allclose(rough[:2] / scale[:2], work.gram[:2] / scale[:2], rtol=0, atol=1e-9)
    assert rough_mass == pytest.approx(exact, rel=1e-8)


@settings(max_examples=40, deadline=None)
@given(
    counts=st.lists(st.integers(4, 120), min_size=1, max_size=5),
    irregular=st.lists(st.booleans(), min_size=5, max_size=5),
    seed=st.integers(0, 1000),
)
def test_regular_trials_share_their_weights_exactly(
    counts: list[int], irregular: list[bool], seed: int
) -> None:
    """Trials sampled at one rate keep one set of interior weights; the integrals and the
    sandwich are then the very numbers the per-interval weights give."""
    from impplan_cli.core.dynamics.kernels import interval_weights
    from impplan_cli.core.identification import linear_kernels as lk
    from impplan_cli.core.identification.estimators import _Integrated

    rng = np.random.default_rng(seed)
    trials = []
    for n, bad in zip(counts, irregular, strict=False):
        t = np.arange(n) / 400.0  # what the ns-rounded times from a release look like
        if bad and n > 6:
            t[n // 2 :] += 1e-5  # one longer interval
        trials.append(type("T", (), {"t": t, "x": rng.normal(size=n), "k": 900.0})())
    p = TrialSet(trials)
    work = _Integrated(p)
    want_regular = [
        n >= 5 and not (bad and n > 6) for n, bad in zip(counts, irregular, strict=False)
    ]
    assert work.regular.tolist() == want_regular
    # Every interval's own weights; the irregular path reuses the last ones within 1e-12.
    own = np.zeros((p.n, 4))
    for s, n in zip(p.seg.starts, p.seg.counts, strict=True):
        for i in range(s + 1, s + n):
            own[i] = interval_weights(p.t, i, s, s + n)[1:]
    full = work.w.copy()  # what the irregular path would have for every interval
    for g, (s, n) in enumerate(zip(p.seg.starts, p.seg.counts, strict=True)):
        if work.regular[g]:  # the first interior interval's, and the two edges' own
            np.testing.assert_array_equal(work.w[s], own[s + 2])
            np.testing.assert_array_equal(work.w[[s + 1, s + n - 1]], own[[s + 1, s + n - 1]])
            full[s + 2 : s + n - 1] = work.w[s]
        np.testing.assert_allclose(full[s + 1 : s + n], own[s + 1 : s + n], rtol=1e-11)
    integ = Integrator(p.t, p.seg)
    np.testing.assert_allclose(work.x1, integ(p.x), rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(work.x2, integ(integ(p.x)), rtol=1e-10, atol=1e-16)
    for seg in (p.seg, p.windows(np.full(p.seg.n, 0.04))[0]):  # whole trials, and windows
        beta, alpha = work.solve(seg, mass=None)
        meat = work.sandwich(beta, alpha)
        general = np.empty((2, 2))
        lk.sandwich_into(
            p.t,
            p.k_trial,
            work.x1,
            work.x2,
            p.seg.starts,
            p.seg.counts,
            full,
            np.zeros(p.seg.n, np.bool_),
            seg.starts,
            seg.counts,
            work.coef,
            beta,
            alpha,
            general,
            np.zeros(p.seg.n),
        )
        np.testing.assert_array_equal(meat, general)  # bit for bit


def test_a_fixed_mass_on_trials_without_motion_gives_nan_not_an_error() -> None:
    t = np.arange(400) / 400.0
    trials = [type("T", (), {"t": t, "x": np.zeros(400), "k": k})() for k in (800.0, 1200.0)]
    est = fit_linear(trials, mass=30.0)
    assert est.m == 30.0
    assert np.isnan(est.d_intrinsic)
    assert np.isnan(est.d_intrinsic_ci95).all()


@pytest.mark.parametrize("n", [5, 6, 7, 50, 333])
def test_regular_integrals_are_the_per_interval_sums_bit_for_bit(n: int) -> None:
    """The one-pass integrals of a regular trial: each running sum term by term as the
    two separate passes make it (one set of interior weights, the edges' own)."""
    from impplan_cli.core.dynamics.kernels import interval_weights
    from impplan_cli.core.identification.estimators import _Integrated

    t = np.arange(n) / 400.0
    x = np.random.default_rng(n).normal(size=n)
    work = _Integrated(TrialSet([type("T", (), {"t": t, "x": x, "k": 900.0})()]))
    assert work.regular.tolist() == [True]
    inner = work.w[0]
    weights = [None] + [
        interval_weights(t, i, 0, n)[1:] if i in (1, n - 1) else tuple(inner) for i in range(1, n)
    ]
    x1, x2 = np.zeros(n), np.zeros(n)
    for v, out in ((x, x1), (x1, x2)):
        acc = 0.0
        for i in range(1, n):
            f = min(max(i - 2, 0), n - 4)
            w0, w1, w2, w3 = weights[i]
            if out is x1:
                acc += w0 * v[f] + w1 * v[f + 1] + w2 * v[f + 2] + w3 * v[f + 3]
            else:
                acc += w0 * v[f] + w1 * v[f + 1]
                acc += w2 * v[f + 2] + w3 * v[f + 3]
            out[i] = acc
    np.testing.assert_array_equal(work.x1, x1)
    np.testing.assert_array_equal(work.x2, x2)
