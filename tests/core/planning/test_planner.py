"""The planner: paper numbers, limits, Remark 2, intrinsic offset, zeta, online == offline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from impplan_cli.core.planning.peaks import critical_peak, exact_kappa, worst_case_peak
from impplan_cli.core.planning.planner import Limits, Planner, estimate_mdot, plan_schedule
from impplan_cli.core.planning.ratelimit import eq24_slack
from impplan_cli.core.planning.schedule import LIMIT_CODES, LIMIT_NAMES
from impplan_cli.errors import ConfigError

X0 = np.array([0.0218, 0.0160, 0.0057, 0.0192, 0.0097, 0.0301])
XDOT0 = np.array([0.1729, 0.1240, 0.0635, 0.4331, 0.2396, 0.1633])
B = np.array([0.04] * 3 + [math.pi / 6] * 3)
M = np.array([30.0, 30.0, 30.0, 1.2, 2.5, 2.8])


def test_paper_numbers_with_the_paper_limits() -> None:
    linear = plan_schedule(
        M, B, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, constraint="linear", keep_d_star=True
    )
    exact = plan_schedule(M, B, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, keep_d_star=True)
    assert linear.d_star[0, 0] == pytest.approx(209.69, abs=0.005)  # type: ignore[index]
    assert exact.d_star[0, 0] == pytest.approx(167.23, abs=0.005)  # type: ignore[index]
    for sched in (linear, exact):
        assert sched.d[0, 0] == 230.0  # clipped to l_d
        assert LIMIT_NAMES[sched.limit[0, 0]] == "l_d"  # type: ignore[index]
        assert sched.k[0, 0] == pytest.approx(230.0**2 / (4 * 30.0))
        assert sched.feasible.all()  # type: ignore[union-attr]
        assert np.all(sched.peak <= sched.b)  # type: ignore[operator]
    assert len(exact) == 1
    assert exact.is_constant()


def test_stiffness_limits_act_as_damping_limits() -> None:
    limits = Limits(l_d=[1.0] * 6, u_d=[1e4] * 6, l_k=[500.0] * 6, u_k=[600.0] * 6)
    m = np.array([30.0, 30, 30, 1, 1, 1])
    b_loose = np.array([10.0] * 6)  # tiny target: the stiffness floor binds
    low = plan_schedule(m, b_loose, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, limits=limits)
    np.testing.assert_allclose(low.k[0], 500.0)
    np.testing.assert_allclose(low.d[0], 2 * np.sqrt(500.0 * m))
    assert {LIMIT_NAMES[c] for c in low.limit[0]} == {"l_k"}  # type: ignore[index]
    b_tight = X0 * 1.001  # huge target: the stiffness ceiling binds, infeasible
    high = plan_schedule(m, b_tight, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, limits=limits)
    np.testing.assert_allclose(high.k[0], 600.0)
    assert {LIMIT_NAMES[c] for c in high.limit[0]} == {"u_k"}  # type: ignore[index]
    assert not high.feasible.any()  # type: ignore[union-attr]
    np.testing.assert_allclose(
        high.peak[0],  # type: ignore[index]
        critical_peak(high.d[0], m, X0, XDOT0),
    )
    assert np.all(high.peak[0] > b_tight)  # type: ignore[index]


def test_remark2_marks_and_guaranteed_peak() -> None:
    b = B.copy()
    b[0] = 0.02  # below x0_max: no damping guarantees it
    b[1] = 0.0161  # d* far above u_d
    # On z the stiffness floor 2 sqrt(l_k m) = 490 lies above u_d = 450: empty intersection.
    limits = Limits(l_k=(300, 300, 2000, 200, 200, 200), u_k=(1800, 1800, 3000, 400, 400, 400))
    sched = plan_schedule(M, b, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, limits=limits)
    feasible = sched.feasible[0]  # type: ignore[index]
    assert list(feasible) == [False, False, False, True, True, True]
    assert sched.d[0, 0] == 450.0
    assert sched.d[0, 1] == 450.0
    assert sched.d[0, 2] == 450.0  # empty intersection: the upper limit wins
    assert LIMIT_NAMES[sched.limit[0, 2]] == "u_d"  # type: ignore[index]
    peak = sched.peak[0]  # type: ignore[index]
    assert peak[0] > b[0]
    assert peak[1] > b[1]
    assert peak[2] <= b[2]  # the bound itself is met, only the limits are not
    np.testing.assert_allclose(peak, worst_case_peak(sched.d[0], M, X0, XDOT0))


def test_intrinsic_damping_offset() -> None:
    d_int = np.array([50.4885, 64.4859, 75.6533, 0.0, 0.0, 0.0])
    sched = plan_schedule(M, B, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, d_intrinsic=d_int)
    assert sched.d_total is not None
    np.testing.assert_allclose(sched.d_total[0, :3], 230.0)
    np.testing.assert_allclose(sched.d[0], sched.d_total[0] - d_int)
    assert np.all(sched.d[0, :3] < 230.0)  # below l_d, as in the paper's Fig. 7
    np.testing.assert_allclose(sched.k[0], sched.d_total[0] ** 2 / (4 * M))
    # An intrinsic damping above the plan floors the commanded damping at zero, even
    # above the upper limits (the intersection is then empty: not feasible).
    for d_big, feasible in ((300.0, True), (600.0, False)):
        big = plan_schedule(
            M, B, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, d_intrinsic=[d_big] + [0] * 5
        )
        assert big.d[0, 0] == 0.0
        assert big.d_total is not None
        assert big.d_total[0, 0] == d_big
        assert LIMIT_NAMES[big.limit[0, 0]] == "d_intrinsic"  # type: ignore[index]
        assert big.feasible[0, 0] == feasible  # type: ignore[index]


def test_zeta_sets_the_stiffness_and_keeps_the_bound() -> None:
    limits = Limits(l_d=[0.0] * 6, u_d=[math.inf] * 6, l_k=[0.0] * 6, u_k=[math.inf] * 6)
    for zeta in (0.6, 1.0, 1.8):
        sched = plan_schedule(M, B, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, zeta=zeta, limits=limits)
        np.testing.assert_allclose(sched.k[0], sched.d[0] ** 2 / (4 * M * zeta**2), rtol=1e-14)
        np.testing.assert_allclose(sched.peak[0], B, rtol=1e-9)  # type: ignore[index]
        assert np.all(sched.limit == LIMIT_CODES["none"])


def test_limits_validation() -> None:
    with pytest.raises(ConfigError, match="l_d > u_d on axis x"):
        Limits(l_d=[500.0] * 6)
    with pytest.raises(ConfigError, match="needs 6 values, got 5"):
        Limits(u_k=[1.0] * 5)
    with pytest.raises(ConfigError, match=">= 0"):
        Limits(l_k=[-1.0] * 6)
    assert Limits().to_json()["u_d"] == [450.0, 450.0, 450.0, 34.0, 85.0, 69.0]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"ts": 0.0}, "ts must be > 0"),
        ({"ts": -1.0}, "ts must be > 0"),
        ({"m": np.array([30.0] * 5 + [0.0])}, "m must be > 0"),
        ({"b": np.array([0.04] * 5 + [-0.1])}, "b must be > 0"),
        ({"b": np.array([0.04] * 5)}, "6 columns"),
        ({"zeta": -1.0}, "zeta"),
        ({"mdot": [1.0] * 5}, "mdot needs 6 values"),
    ],
)
def test_bad_inputs(kwargs: dict[str, object], message: str) -> None:
    args: dict[str, object] = {"m": M, "b": B, "ts": 0.0025}
    args.update(kwargs)
    with pytest.raises(ConfigError, match=message):
        plan_schedule(x0_max=X0, xdot0_max=XDOT0, **args)  # type: ignore[arg-type]


def varying_inputs(seed: int, n: int, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Inertia that changes with the configuration and bounds switched like Fig. 5/7."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None] * ts
    m = M * (1 + 0.3 * np.sin(2 * np.pi * t / rng.uniform(0.5, 5.0, 6) + rng.uniform(0, 6, 6)))
    b = np.tile(B, (n, 1))
    for start in rng.integers(0, n, 6):
        b[start : start + rng.integers(10, n // 3 + 11)] *= rng.uniform(0.45, 0.9, 6)
    return m, b


def test_online_planner_equals_the_offline_schedule() -> None:
    ts = 0.0025
    m, b = varying_inputs(1, 6000, ts)
    for kwargs in (
        {},
        {"constraint": "linear"},
        {"zeta": 0.8, "d_intrinsic": [50.0, 60.0, 70.0, 1.0, 2.0, 3.0]},
    ):
        offline = plan_schedule(m, b, x0_max=X0, xdot0_max=XDOT0, ts=ts, **kwargs)  # type: ignore[arg-type]
        assert offline.mdot is not None
        planner = Planner(x0_max=X0, xdot0_max=XDOT0, ts=ts, **kwargs)  # type: ignore[arg-type]
        d_on = np.empty_like(m)
        k_on = np.empty_like(m)
        for n in range(len(m)):
            d, k = planner.step(m[n].tolist(), b[n].tolist(), offline.mdot[n].tolist())
            d_on[n], k_on[n] = d, k
        np.testing.assert_allclose(d_on, offline.d, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(k_on, offline.k, rtol=1e-12)
        exact = np.mean(d_on == offline.d)
        assert exact > 0.9  # identical wherever the rate limit is not active
        assert (offline.limit == LIMIT_CODES["rate"]).any()  # type: ignore[union-attr]


def test_planner_with_constant_mdot_and_reset() -> None:
    ts = 0.0025
    m, b = varying_inputs(4, 800, ts)
    offline = plan_schedule(m, b, x0_max=X0, xdot0_max=XDOT0, ts=ts, mdot=2.0)
    planner = Planner(x0_max=X0, xdot0_max=XDOT0, ts=ts, mdot=2.0)
    for _ in range(2):
        planner.reset()
        out = np.array([planner.step(m[n], b[n])[0] for n in range(len(m))])
        np.testing.assert_allclose(out, offline.d, rtol=1e-12)
    np.testing.assert_allclose(planner.d_total, offline.d[-1], rtol=1e-12)
    with pytest.raises(ConfigError, match="m must be > 0"):
        planner.step([0.0] * 6, B)
    with pytest.raises(ConfigError, match="b must be > 0"):
        planner.step(M, [0.0] * 6)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 4000),
    constraint=st.sampled_from(["exact", "linear"]),
    zeta=st.sampled_from([0.7, 1.0, 1.4]),
    mdot=st.sampled_from([None, 0.0, 5.0]),
)
def test_every_schedule_satisfies_eq23_24(
    seed: int, n: int, constraint: str, zeta: float, mdot: float | None
) -> None:
    ts = 0.0025
    m, b = varying_inputs(seed, n, ts)
    sched = plan_schedule(
        m,
        b,
        x0_max=X0,
        xdot0_max=XDOT0,
        ts=ts,
        constraint=constraint,
        zeta=zeta,
        mdot=mdot,  # type: ignore[arg-type]
    )
    assert sched.mdot is not None
    slack = eq24_slack(sched.closed_loop_damping, sched.m, sched.mdot, ts)
    assert np.all(slack > 0.0)
    # Continuous form (eq. 23) with the difference quotient as d'.
    ddot = np.diff(sched.closed_loop_damping, axis=0) / ts
    d = sched.closed_loop_damping[:-1]
    assert np.all(ddot > -(d**2) / sched.m[:-1] + d * sched.mdot[:-1] / sched.m[:-1])
    feasible = sched.feasible
    assert feasible is not None
    assert sched.peak is not None
    assert np.all(sched.peak[feasible] <= sched.b[feasible] * (1 + 1e-9))


@settings(max_examples=40, deadline=None)
@given(
    x0=st.lists(st.floats(1e-4, 0.05), min_size=6, max_size=6),
    xdot0=st.lists(st.floats(1e-3, 0.5), min_size=6, max_size=6),
    ratio=st.floats(1.01, 10.0),
    m=st.floats(0.5, 80.0),
)
def test_planned_gains_keep_the_worst_corner_within_b(
    x0: list[float], xdot0: list[float], ratio: float, m: float
) -> None:
    x0a, xda = np.array(x0), np.array(xdot0)
    b = x0a * ratio
    sched = plan_schedule(np.full(6, m), b, x0_max=x0a, xdot0_max=xda, ts=0.0025)
    d, k = sched.d[0], sched.k[0]
    t = np.linspace(0.0, 20 * 2 * m / d.min(), 200001)[:, None]
    # Exact solution of m x'' + d x' + k x = 0 (critically damped) from the worst corner.
    a = d / (2 * m)
    x = (x0a + (xda + a * x0a) * t) * np.exp(-a * t)
    np.testing.assert_allclose(k, d**2 / (4 * m))
    feasible = sched.feasible[0]  # type: ignore[index]
    assert np.all(x.max(axis=0)[feasible] <= b[feasible] * (1 + 1e-9))
    free = sched.limit[0] == LIMIT_CODES["none"]  # type: ignore[index]
    np.testing.assert_allclose(d[free], exact_kappa(b, x0a, xda)[free] * m)


def test_estimate_mdot() -> None:
    ts = 0.0025
    t = np.arange(4000) * ts
    ramp = np.column_stack([30 + 2.0 * t] * 6)
    np.testing.assert_allclose(estimate_mdot(ramp, ts), 2.0, rtol=1e-8)
    np.testing.assert_array_equal(estimate_mdot(np.full((1, 6), 3.0), ts), 0.0)
    np.testing.assert_allclose(estimate_mdot(np.full((5, 6), 3.0), ts), 0.0)
    noisy = ramp + np.random.default_rng(0).normal(scale=0.05, size=ramp.shape)
    raw = np.gradient(noisy, ts, axis=0)
    smooth = estimate_mdot(noisy, ts, window_s=0.25)
    assert np.std(smooth[200:-200] - 2.0) < 0.1 * np.std(raw - 2.0)


def reference_clip(
    d_star: np.ndarray, m: np.ndarray, l_d: float, u_d: float, l_k: float, u_k: float, d_int: float
) -> tuple[np.ndarray, list[str], np.ndarray]:
    """The clipping rule written out sample by sample (the oracle for the vectorised one)."""
    d_out, names, feasible = [], [], []
    for ds, mm in zip(d_star.tolist(), m.tolist(), strict=True):
        lo_k, hi_k = 2 * math.sqrt(l_k) * math.sqrt(mm), 2 * math.sqrt(u_k) * math.sqrt(mm)
        lo, lo_name = (lo_k, "l_k") if lo_k > l_d else (l_d, "l_d")
        hi, hi_name = (hi_k, "u_k") if hi_k < u_d else (u_d, "u_d")
        d, name, ok = ds, "none", True
        if ds < lo:
            d, name = lo, lo_name
        if ds > hi or lo > hi:
            d, name, ok = hi, hi_name, False
        if d < d_int:
            d, name = d_int, "d_intrinsic"
        if hi < d_int:
            ok = False
        d_out.append(d)
        names.append(name)
        feasible.append(ok)
    return np.array(d_out), names, np.array(feasible)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    m_lo=st.floats(0.1, 50.0),
    spread=st.floats(1.0, 3.0),
    d_int=st.sampled_from([0.0, 20.0, 300.0]),
)
def test_clip_matches_the_rule_sample_by_sample(
    seed: int, m_lo: float, spread: float, d_int: float
) -> None:
    from impplan_cli.core.planning.limits import clip_axis

    rng = np.random.default_rng(seed)
    l_d, u_d = sorted(rng.uniform(0, 500, 2))
    l_k, u_k = sorted(rng.uniform(0, 3000, 2))
    m = rng.uniform(m_lo, m_lo * spread, 500)
    d_star = rng.uniform(0, 700, 500)
    d_star[::17] = np.inf
    lim = Limits(l_d=[l_d] * 6, u_d=[u_d] * 6, l_k=[l_k] * 6, u_k=[u_k] * 6).axis(
        0, d_intrinsic=d_int
    )
    d, code, feasible = clip_axis(d_star, m, lim)
    ref_d, ref_names, ref_ok = reference_clip(d_star, m, l_d, u_d, l_k, u_k, d_int)
    np.testing.assert_array_equal(d, ref_d)
    assert [LIMIT_NAMES[c] for c in code] == ref_names
    np.testing.assert_array_equal(feasible, ref_ok)


def test_d_star_range_without_the_array() -> None:
    from impplan_cli.core.planning.planner import d_star_range

    m, b = varying_inputs(9, 3000, 0.0025)
    sched = plan_schedule(m, b, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, keep_d_star=True)
    assert sched.d_star is not None
    lo, hi = d_star_range(b, m, X0, XDOT0, "exact", 1.0)
    np.testing.assert_allclose(lo, sched.d_star.min(axis=0), rtol=1e-15)
    np.testing.assert_allclose(hi, sched.d_star.max(axis=0), rtol=1e-15)
    assert plan_schedule(m, b, x0_max=X0, xdot0_max=XDOT0, ts=0.0025).d_star is None
