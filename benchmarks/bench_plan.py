"""Planning speed: a 1-hour, 400 Hz, six-axis schedule with rate limiting, and the online step.

Inputs (generated, seeded): inertia that changes with the configuration (a slow walk to
crawl cycle plus gait ripple), bounds switched every 30 s between the paper's Fig. 5
values (every switch to looser bounds is a rate-limited decrease), the paper's
disturbances and limits. ``IMPPLAN_BENCH_SCALE`` (default 1.0) scales the duration.

Figures (best of 5 runs each):

- ``plan_schedule`` end to end with mdot estimated from the inertia series (target < 0.5 s),
  and with a constant worst-case mdot;
- the rate limiter alone, and how many samples it limited;
- ``Planner.step``: microseconds per call for six axes (target <= 20 us), with bounds
  constant between calls, and with the bounds changing at every call (the constraint's
  coefficient is then recomputed); and that the online gains equal the offline schedule.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable

import numpy as np

from impplan_cli.core.planning.planner import (
    Limits,
    Planner,
    clip_to_limits,
    estimate_mdot,
    plan_schedule,
    row_kappa,
)
from impplan_cli.core.planning.ratelimit import rate_limit_mask
from impplan_cli.core.planning.schedule import LIMIT_CODES

TS = 0.0025
X0 = np.array([0.0218, 0.0160, 0.0057, 0.0192, 0.0097, 0.0301])
XDOT0 = np.array([0.1729, 0.1240, 0.0635, 0.4331, 0.2396, 0.1633])
B_LOOSE = np.array([0.06, 0.055, 0.05, math.pi / 6, math.pi / 6, math.pi / 6])
B_TIGHT = np.array([0.025, 0.04, 0.04, 0.2, 0.2, 0.2])
M0 = np.array([30.0, 30.0, 30.0, 1.2, 2.5, 2.8])


def inputs(seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """(N, 6) inertia and bounds for ``seconds`` at 400 Hz."""
    n = round(seconds / TS)
    t = np.arange(n)[:, None] * TS
    rng = np.random.default_rng(0)
    phase = rng.uniform(0, 2 * np.pi, 6)
    m = M0 * (1 + 0.25 * np.sin(2 * np.pi * t / 90.0 + phase) + 0.02 * np.sin(2 * np.pi * 2 * t))
    tight = (np.floor(t[:, 0] / 30.0) % 2).astype(bool)
    b = np.where(tight[:, None], B_TIGHT, B_LOOSE)
    return np.ascontiguousarray(m), np.ascontiguousarray(b)


def best(func: Callable[[], object], runs: int = 5) -> float:
    """Best wall time of ``runs`` calls, s."""
    return best_wall_cpu(func, runs)[0]


def best_wall_cpu(func: Callable[[], object], runs: int = 5) -> tuple[float, float]:
    """Best wall and best CPU time of ``runs`` calls, s (CPU time: the machine may be shared)."""
    walls, cpus = [], []
    for _ in range(runs):
        start, cpu = time.perf_counter(), time.process_time()
        func()
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
    return min(walls), min(cpus)


def main() -> None:
    scale = float(os.environ.get("IMPPLAN_BENCH_SCALE", "1.0"))
    seconds = 3600.0 * scale
    m, b = inputs(seconds)
    n = len(m)
    print(f"   schedule: {seconds:.0f} s at {1 / TS:.0f} Hz = {n} samples x 6 axes")
    print(f"   load average before: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    plan_schedule(m[:100], b[:100], x0_max=X0, xdot0_max=XDOT0, ts=TS)  # imports, warm-up

    def offline() -> object:
        return plan_schedule(m, b, x0_max=X0, xdot0_max=XDOT0, ts=TS)

    sched = plan_schedule(m, b, x0_max=X0, xdot0_max=XDOT0, ts=TS)
    assert sched.limit is not None
    limited = int(np.count_nonzero(sched.limit == LIMIT_CODES["rate"]))
    t_plan, c_plan = best_wall_cpu(offline)
    t_const, c_const = best_wall_cpu(
        lambda: plan_schedule(m, b, x0_max=X0, xdot0_max=XDOT0, ts=TS, mdot=0.5)
    )
    print(
        f"   plan_schedule, mdot estimated:      {t_plan:.3f} s wall, {c_plan:.3f} s CPU "
        "(target < 0.5 s)"
    )
    print(f"   plan_schedule, constant mdot:       {t_const:.3f} s wall, {c_const:.3f} s CPU")

    mdot = estimate_mdot(m, TS)
    d_star = row_kappa(b, X0, XDOT0, "exact", 1.0) * m
    d_clip, _, _ = clip_to_limits(d_star, m, Limits(), 1.0, np.zeros(6))
    # Axis by axis on contiguous arrays, as plan_schedule runs it.
    d_t, m_t, mdot_t = (np.ascontiguousarray(a.T) for a in (d_clip, m, mdot))
    t_rate = best(lambda: [rate_limit_mask(d_t[j], m_t[j], mdot_t[j], TS) for j in range(6)])
    t_mdot = best(lambda: [estimate_mdot(m_t[j], TS) for j in range(6)])
    print(f"   rate limiter alone:                 {t_rate:.3f} s ({limited} samples limited)")
    print(f"   mdot estimate alone:                {t_mdot:.3f} s")

    steps = min(n, 200_000)
    m_list, b_list, md_list = m[:steps].tolist(), b[:steps].tolist(), mdot[:steps].tolist()
    planner = Planner(x0_max=X0, xdot0_max=XDOT0, ts=TS)
    online = np.empty((steps, 6))

    def run_online() -> None:
        planner.reset()
        step = planner.step
        for i in range(steps):
            online[i] = step(m_list[i], b_list[i], md_list[i])[0]

    t_step = best(run_online, runs=3) / steps
    worst = float(np.max(np.abs(online / sched.d[:steps] - 1.0)))
    same = float(np.mean(online == sched.d[:steps]))
    print(
        f"   Planner.step (six axes):            {t_step * 1e6:.2f} us per call (target <= 20 us)"
    )
    print(
        f"     online vs offline over {steps} steps: max relative difference {worst:.1e}, "
        f"{100 * same:.2f} % of gains bit-identical"
    )
    wobble = (np.asarray(b_list) * (1 + 1e-6 * (np.arange(steps) % 7))[:, None]).tolist()
    few = min(steps, 20_000)

    def run_changing() -> None:
        planner.reset()
        for i in range(few):
            planner.step(m_list[i], wobble[i], md_list[i])

    t_change = best(run_changing, runs=3) / few
    print(f"   Planner.step, b changing every call: {t_change * 1e6:.1f} us per call")
