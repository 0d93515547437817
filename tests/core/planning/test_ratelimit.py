"""The eq. 24 rate limiter against its sequential definition, and eq. 23/24 at every step."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from impplan_cli.core.planning.ratelimit import (
    eq24_slack,
    rate_limit,
    rate_limit_mask,
    step_coefficients,
)


def sequential(
    target: np.ndarray, m: np.ndarray, mdot: np.ndarray, ts: float, margin: float = 1e-3
) -> np.ndarray:
    """The recursion d[n+1] = max(target[n+1], h_n(d[n])) one sample at a time (the oracle)."""
    a_coef, b_coef = step_coefficients(m, mdot, ts, margin=margin)
    out = np.empty_like(target)
    out[0] = target[0]
    for n in range(1, len(target)):
        out[n] = np.maximum(target[n], 1.0 / (a_coef[n - 1] / out[n - 1] + b_coef[n - 1]))
    return out


def random_case(seed: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None]
    m = rng.uniform(0.5, 40, 3) * (1 + 0.2 * np.sin(t * rng.uniform(1e-4, 1e-2, 3)))
    mdot = np.gradient(m, 0.0025, axis=0) if n > 1 else np.zeros_like(m)
    levels = rng.uniform(20, 500, (n // 300 + 1, 3))
    target = np.repeat(levels, 300, axis=0)[:n] * m / m.mean(axis=0)
    return target, m, mdot


@pytest.mark.parametrize("n", [1, 2, 300, 5000, 9000])
def test_matches_the_sequential_recursion(n: int) -> None:
    target, m, mdot = random_case(n, n)
    got, mask = rate_limit_mask(target, m, mdot, 0.0025)
    ref = sequential(target, m, mdot, 0.0025)
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    assert np.array_equal(mask, ref > target * (1 + 1e-9)) or n < 3
    if n > 1000:
        assert mask.any()  # the case exercises the limiter


def test_long_run_in_one_direction_crosses_blocks() -> None:
    """A slow fall of the target that stays rate-limited for tens of thousands of samples."""
    n = 60000
    m = np.full((n, 1), 5000.0)
    target = np.full((n, 1), 10.0)
    target[0] = 400.0
    got = rate_limit(target, m, np.zeros_like(m), 0.0025)
    ref = sequential(target, m, np.zeros_like(m), 0.0025)
    np.testing.assert_allclose(got, ref, rtol=1e-11)
    assert (got > target).mean() > 0.9


def test_increases_are_free_and_one_dimensional_input() -> None:
    target = np.linspace(10, 400, 100)
    out = rate_limit(target, 20.0, 0.0, 0.0025)
    np.testing.assert_array_equal(out, target)
    assert out.shape == (100,)


def test_continuation_with_d_prev_equals_one_pass() -> None:
    target, m, mdot = random_case(3, 4000)
    whole = rate_limit(target, m, mdot, 0.0025)
    head = rate_limit(target[:1700], m[:1700], mdot[:1700], 0.0025)
    # The first sample of the tail uses the predecessor's coefficients in the whole pass;
    # give the tail the predecessor's row so that they agree exactly in the model.
    tail = rate_limit(target[1699:], m[1699:], mdot[1699:], 0.0025, d_prev=head[-2])
    np.testing.assert_allclose(np.vstack([head[:-1], tail]), whole, rtol=1e-12)


def test_implausible_inertia_rate_is_refused() -> None:
    with pytest.raises(ValueError, match="falls faster"):
        rate_limit(np.ones((3, 1)) * 100, np.ones((3, 1)), np.full((3, 1), -1000.0), 0.0025)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 3000),
    ts=st.sampled_from([0.001, 0.0025, 0.01]),
    margin=st.sampled_from([0.0, 1e-3, 0.05]),
)
def test_every_step_satisfies_eq24_strictly(seed: int, n: int, ts: float, margin: float) -> None:
    rng = np.random.default_rng(seed)
    m = rng.uniform(0.3, 50.0, (n, 2)) if rng.random() < 0.3 else np.full((n, 2), 10.0)
    mdot = rng.uniform(-5.0, 5.0, (n, 2))
    mdot = np.maximum(mdot, -0.5 * m / ts)
    target = rng.uniform(1.0, 600.0, (n, 2))
    target[rng.random((n, 2)) < 0.5] = 1.0  # many drops
    d = rate_limit(target, m, mdot, ts, margin=margin)
    slack = eq24_slack(d, m, mdot, ts)
    assert np.all(slack > 0.0)
    assert np.all(d >= target)


def test_eq24_min_slack_is_the_minimum_over_all_steps_in_blocks() -> None:
    from impplan_cli.core.planning.ratelimit import eq24_min_slack, eq24_slack

    rng = np.random.default_rng(3)
    n = 1000
    d = rng.uniform(100, 300, size=(n, 6))
    m = rng.uniform(1, 30, size=(n, 6))
    mdot = rng.normal(size=(n, 6))
    want = eq24_slack(d, m, mdot, 0.0025).min(axis=0)
    for block in (1, 7, 999, 5000):
        np.testing.assert_array_equal(eq24_min_slack(d, m, mdot, 0.0025, block=block), want)
    assert np.all(eq24_min_slack(d[:1], m[:1], mdot[:1], 0.0025) == np.inf)


def test_eq24_slack_of_a_huge_damping_holds_without_a_warning() -> None:
    import warnings

    from impplan_cli.core.planning.ratelimit import eq24_slack

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        slack = eq24_slack(np.array([1e308, 1e308]), np.array([30.0, 30.0]), np.zeros(2), 0.0025)
    assert slack.tolist() == [np.inf]
