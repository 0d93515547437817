"""Coupled-inertia speed: the design, the series planner, the exact 12-state replay of a
1-hour 400 Hz schedule, and the one-step planner.

Inputs (generated): a 30 kg torso whose base frame is 6 cm from its centre of mass, the
paper's simulated disturbances, bounds of 4 cm and 0.1 rad switched every 30 s with tighter
ones (every switch back is a rate-limited decrease), no actuation limits.
``IMPPLAN_BENCH_SCALE`` (default 1.0) scales the duration.

Figures (best of a few runs; wall and CPU time, the machine may be shared):

- ``design_gains``: one design from scratch, and warm-started from a nearby inertia;
- ``plan_series`` on the switching schedule (two distinct designs, the rate-limited
  transitions, their guaranteed peaks);
- ``replay_step.simulate`` and ``reconstruct`` on that schedule (target: 1 h at 400 Hz in at
  most 5 s), and the per-sample cost when every sample's matrices differ;
- ``CoupledPlanner.step`` on a slowly changing inertia with the bounds switched every 2 s:
  microseconds per call (target <= 100 us; median, 90th and 99th percentile, best of three
  passes per step) for the warm-started steps, the rate-limited ones, the steps where a
  bound changes, the safe steps while the design for it is computed, and any full design
  in the loop; the first design is made by ``CoupledPlanner.start`` before the loop, timed
  on its own; and one pass with 8 MB of other memory written between the steps (the caches
  a control loop's other work leaves).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable

import numpy as np

from impplan_cli.core.coupled.design import design_gains
from impplan_cli.core.coupled.online import CoupledPlanner
from impplan_cli.core.coupled.replay_step import reconstruct, simulate
from impplan_cli.core.coupled.series import plan_series
from impplan_cli.core.planning.limits import Limits

TS = 0.0025
TARGET_US = 100.0
X0 = np.array([0.0218, 0.0160, 0.0057, 0.0192, 0.0097, 0.0301])
XDOT0 = np.array([0.1729, 0.1240, 0.0635, 0.4331, 0.2396, 0.1633])
B = np.array([0.04, 0.04, 0.04, 0.1, 0.1, 0.1])
B_TIGHT = B * np.array([0.8, 0.8, 1.0, 0.7, 0.7, 1.0])
FREE = Limits(l_d=(0.0,) * 6, u_d=(math.inf,) * 6, l_k=(0.0,) * 6, u_k=(math.inf,) * 6)
OFFSET = 0.06 * np.array([1.0, 1.0, -2.0]) / math.sqrt(6.0)
INERTIA = 30.0 / 12.0 * np.diag([0.3**2 + 0.2**2, 0.6**2 + 0.2**2, 0.6**2 + 0.3**2])


def base_inertia(scale: float = 1.0) -> np.ndarray:
    """Spatial inertia of the 30 kg body at a frame ``scale * OFFSET`` from its centre of mass."""
    c = OFFSET * scale
    s = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
    lam = np.zeros((6, 6))
    lam[:3, :3] = 30.0 * np.eye(3)
    lam[:3, 3:], lam[3:, :3] = -30.0 * s, 30.0 * s
    lam[3:, 3:] = INERTIA - 30.0 * s @ s
    return lam


def best_wall_cpu(func: Callable[[], object], runs: int = 3) -> tuple[float, float]:
    """Best wall and best CPU time of ``runs`` calls, s."""
    walls, cpus = [], []
    for _ in range(runs):
        start, cpu = time.perf_counter(), time.process_time()
        func()
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
    return min(walls), min(cpus)


def _designs() -> None:
    lam = base_inertia()
    first = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE)
    near = base_inertia(1.01)

    def cold() -> object:
        return design_gains(near, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)

    def warm() -> object:
        return design_gains(
            near, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False, start=first
        )

    t_cold, _ = best_wall_cpu(cold, runs=5)
    t_warm, _ = best_wall_cpu(warm, runs=5)
    print(
        f"   design_gains: {t_cold * 1e3:.1f} ms from scratch, {t_warm * 1e3:.1f} ms warm-started"
    )
    assert first.axis_peak is not None
    print("     per-axis plan on the coupled loop, peak / b:  " + _row(first.axis_peak / B))
    print("     coupled plan, peak / b:                       " + _row(first.peak / B))
    print("     coupled / per-axis, diagonal of K:            " + _row(first.k_ratio))
    print("     coupled / per-axis, diagonal of D:            " + _row(first.d_ratio))
    print(f"     trace(K) coupled / per-axis: {first.trace_ratio:.3f}")


def _row(values: np.ndarray) -> str:
    return " ".join(f"{v:6.3f}" for v in values)


def _replay(seconds: float) -> None:
    n = round(seconds / TS)
    t = np.arange(n) * TS
    b = np.where((np.floor(t / 30.0) % 2 == 1)[:, None], B_TIGHT, B)
    start = time.perf_counter()
    sched = plan_series(base_inertia(), b, x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    t_plan = time.perf_counter() - start
    runs = int(np.count_nonzero(np.any(sched.K[1:] != sched.K[:-1], axis=(1, 2)))) + 1
    print(
        f"   schedule: {seconds:.0f} s at {1 / TS:.0f} Hz = {n} samples, {len(sched.designs)} "
        f"designs, {int(sched.limited.sum())} rate-limited samples, {runs} runs of equal gains"
    )
    print(f"   plan_series:                     {t_plan:.2f} s wall")
    rng = np.random.default_rng(0)
    u = rng.normal(scale=[20, 20, 20, 2, 2, 2], size=(n, 6))
    s0 = np.zeros((6, 2))
    lam = sched.lam
    wall, cpu = best_wall_cpu(lambda: simulate(lam, sched.K, sched.D, u, s0, TS))
    print(f"   simulate (12 states):            {wall:.2f} s wall, {cpu:.2f} s CPU (target <= 5 s)")
    states = simulate(lam, sched.K, sched.D, u, s0, TS)
    x, xd = np.ascontiguousarray(states[:, :, 0]), np.ascontiguousarray(states[:, :, 1])
    wall, cpu = best_wall_cpu(lambda: reconstruct(x, xd, lam, sched.K, sched.D, TS))
    back = reconstruct(x, xd, lam, sched.K, sched.D, TS)
    err = float(np.abs(back - u).max() / np.abs(u).max())
    print(
        f"   reconstruct:                     {wall:.2f} s wall, {cpu:.2f} s CPU "
        f"(input recovered to {err:.1e} relative)"
    )
    few = min(n, 40_000)
    scale = 1.0 + 0.1 * np.sin(np.arange(few) * 1e-3)
    K_var = sched.K[:few] * scale[:, None, None]
    D_var = sched.D[:few] * np.sqrt(scale)[:, None, None]
    wall, cpu = best_wall_cpu(lambda: simulate(lam[:few], K_var, D_var, u[:few], s0, TS))
    print(
        f"   simulate, matrices changing at every sample: {wall / few * 1e6:.1f} us per sample "
        f"({wall / few * 1.44e6:.0f} s for 1 h at 400 Hz)"
    )


def _online(seconds: float) -> None:
    n = round(seconds / TS)
    t = np.arange(n) * TS
    lams = [base_inertia(1.0 + 0.03 * math.sin(2 * math.pi * ti / 4.0)) for ti in t]
    b = np.where((np.floor(t / 2.0) % 2 == 1)[:, None], B_TIGHT, B)
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE)
    for i in range(min(n, 50)):  # compile and warm up
        planner.step(lams[i], b[i])
    best = np.full(n, np.inf)
    kinds = np.zeros(n, dtype=np.int8)
    passes = []
    starts = []
    for _ in range(3):
        start = time.perf_counter()
        planner.start(lams[0], b[0])  # the first design, before the loop
        starts.append(time.perf_counter() - start)
        wall, cpu = time.perf_counter(), time.process_time()
        for i in range(1, n):
            start = time.perf_counter()
            planner.step(lams[i], b[i])
            best[i] = min(best[i], time.perf_counter() - start)
            kinds[i] = _kind(planner)
        passes.append((time.perf_counter() - wall, time.process_time() - cpu))
    best, kinds = best[1:], kinds[1:]
    wall, cpu = min(passes)
    print(
        f"   CoupledPlanner.start (the first design, before the loop): {min(starts) * 1e3:.1f} ms"
    )
    print(f"   CoupledPlanner, {n - 1} steps: {wall:.2f} s wall, {cpu:.2f} s CPU (best pass)")
    us = best * 1e6
    names = (
        "warm-started",
        "rate-limited",
        "bound change",
        "safe (design under way)",
        "full design",
    )
    for kind, name in enumerate(names):
        sel = us[kinds == kind]
        if len(sel):
            p50, p90, p99 = np.percentile(sel, [50, 90, 99])
            verdict = ", ".join(
                f"{label} {'met' if value <= TARGET_US else 'NOT met'}"
                for label, value in (
                    ("median", p50),
                    ("90 %", p90),
                    ("99 %", p99),
                    ("max", sel.max()),
                )
            )
            print(
                f"   CoupledPlanner.step, {name + ':':24s} median {p50:7.1f} us, "
                f"90 % {p90:7.1f} us, 99 % {p99:7.1f} us, max {sel.max():8.1f} us "
                f"({len(sel)} of {len(us)} steps; {verdict})"
            )
    _cold(planner, lams, b)
    full = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=TS, limits=FREE, incremental=False)
    changes = []
    for i in range(n):
        start = time.perf_counter()
        full.step(lams[i], b[i])
        if full.full_design and i > 0:
            changes.append(time.perf_counter() - start)
    if changes:
        ms = np.asarray(changes) * 1e3
        print(
            f"   the same with incremental=False, a bound change (the full design): median "
            f"{np.median(ms):.2f} ms, max {ms.max():.2f} ms ({len(ms)} changes)"
        )
    print(
        f"     (target <= {TARGET_US:.0f} us per call; the full design runs in start(), before "
        "the loop; a bound change returns scaled gains and spreads the design over later steps)"
    )


def _cold(planner: CoupledPlanner, lams: list[np.ndarray], b: np.ndarray) -> None:
    """One pass with 8 MB of other memory written between the steps, as a control loop's
    other work would: the step then starts with its code and data out of the caches."""
    other = np.ones(1 << 20)
    planner.start(lams[0], b[0])
    us = np.empty(len(lams) - 1)
    for i in range(1, len(lams)):
        other += 1.0
        start = time.perf_counter()
        planner.step(lams[i], b[i])
        us[i - 1] = (time.perf_counter() - start) * 1e6
    p50, p90, p99 = np.percentile(us, [50, 90, 99])
    print(
        f"   CoupledPlanner.step, caches flushed between steps (one pass, every kind): median "
        f"{p50:.1f} us, 90 % {p90:.1f} us, 99 % {p99:.1f} us, max {us.max():.1f} us"
    )


def _kind(planner: CoupledPlanner) -> int:
    """0 warm-started, 1 rate-limited, 2 the step of a bound change, 3 a safe step while the
    design for a changed bound is computed (or followed to the inertia), 4 a full design."""
    if planner.full_design:
        return 4
    if planner.bound_changed:
        return 2
    if planner.safe:
        return 3
    return 1 if planner.limited else 0


def main() -> None:
    scale = float(os.environ.get("IMPPLAN_BENCH_SCALE", "1.0"))
    print(f"   load average before: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    _designs()
    _online(20.0 * scale)
    _replay(3600.0 * scale)


if __name__ == "__main__":
    main()
