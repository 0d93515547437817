"""Stability while the coupled gains change: the Lyapunov function decreases over every
step of planned schedules, checked on the matrices and on simulated trajectories."""

from __future__ import annotations

import numpy as np

from impplan_cli.core.coupled.replay_step import simulate
from impplan_cli.core.coupled.series import plan_series
from impplan_cli.core.coupled.stability import (
    lyapunov_decrease,
    lyapunov_rates,
    lyapunov_weight,
)
from impplan_cli.core.planning.ratelimit import eq24_slack
from tests.core.coupled.example import FREE, X0, XDOT0, B, schedule_inputs

TS = 0.0025


def test_schedule_keeps_the_lyapunov_function_decreasing() -> None:
    lam, b = schedule_inputs()
    s = plan_series(lam, b, x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    targets_K = np.stack([d.K for d in s.designs])[s.design_index]
    targets_D = np.stack([d.D for d in s.designs])[s.design_index]
    # the planned targets alone would let V grow where the bounds loosen ...
    assert lyapunov_decrease(s.lam, targets_K, targets_D, TS, s.eps).max() > 0.0
    # ... the schedule never does
    change = lyapunov_decrease(s.lam, s.K, s.D, TS, s.eps)
    assert change.max() < 0.0
    assert s.limited[90]
    assert not s.limited[:40].any()
    assert not s.unmet.any()
    # raised samples are stiffer than planned (Loewner order) and still within the bounds
    for i in np.flatnonzero(s.limited):
        assert np.linalg.eigvalsh(s.K[i] - targets_K[i]).min() >= -1e-9 * np.abs(s.K[i]).max()
    assert s.feasible.all()
    # one design per distinct (Lambda, b)
    distinct = {(lam[i].tobytes(), b[i].tobytes()) for i in range(len(lam))}
    assert len(s.designs) == len(distinct)
    # the continuous form (difference quotients) agrees wherever the limit is not binding
    rates = lyapunov_rates(s.lam, s.K, s.D, TS, s.eps)
    assert rates[~s.limited[1:]].max() < 0.0


def test_simulated_trajectories_lose_lyapunov_value_at_every_step() -> None:
    lam, b = schedule_inputs()
    s = plan_series(lam, b, x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    W = lyapunov_weight(s.lam, s.K, s.eps)
    rng = np.random.default_rng(7)
    n = len(lam)
    for _ in range(5):
        s0 = rng.normal(size=12) * np.r_[X0, XDOT0]
        states = simulate(s.lam, s.K, s.D, np.zeros((n, 6)), s0, TS)
        z = np.concatenate([states[:, :, 0], states[:, :, 1]], axis=1)[:n]
        V = np.einsum("na,nab,nb->n", z, W, z)
        assert np.all(np.diff(V) < 0.0)


def test_diagonal_decreases_are_no_faster_than_the_papers_eq24() -> None:
    m = np.array([30.0, 31.0, 29.0, 1.2, 2.5, 2.8])
    n = 120
    b = np.tile(B, (n, 1))
    b[:30] *= 0.7  # tight, then loose: every axis' damping falls
    s = plan_series(np.diag(m), b, x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    assert s.limited.sum() > 5
    d = np.diagonal(s.D, axis1=1, axis2=2)
    assert np.abs(s.D - np.einsum("ni,ij->nij", d, np.eye(6))).max() < 1e-9 * np.abs(s.D).max()
    assert eq24_slack(d, m, np.zeros(6), TS).min() > 0.0
    assert lyapunov_decrease(s.lam, s.K, s.D, TS, s.eps).max() < 0.0


def test_an_inertia_growing_too_fast_is_reported() -> None:
    """Where the inertia grows faster than ``2 eps K`` absorbs, no stiffness keeps the
    decrease; those steps are flagged (and keep their targets)."""
    lam, b = schedule_inputs(80, change=0.3, samples=30)
    s = plan_series(lam, b, x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    change = lyapunov_decrease(s.lam, s.K, s.D, TS, s.eps)
    assert s.unmet.any()
    assert np.all(change[~s.unmet[1:]] < 0.0)
