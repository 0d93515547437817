"""Replay speed: the simulation core on a 1-hour, 400 Hz, six-axis time-varying schedule, and
``impplan replay`` end to end against ``impplan errors`` on the same simulated log.

Targets: the core under 0.7 s; the command within 1.5x of ``impplan errors``. ``replay -o``
against ``replay`` on the sample logs: ``bench_replay_report.py``.
``IMPPLAN_BENCH_SCALE`` scales the duration (default 1.0 = 3600 s).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path("bench_output")
IMPPLAN = [sys.executable, "-m", "impplan_cli"]
PLAN_ARGS = [
    *("--x0-max", "0.02,0.02,0.01,0.02,0.01,0.01"),
    *("--xdot0-max", "0.2,0.15,0.08,0.4,0.15,0.15"),
    *("--b", "0.04,0.04,0.04,0.5236,0.5236,0.5236"),
]


def _core(n: int) -> tuple[float, float]:
    """Seconds of the disturbance reconstruction and of the closed-loop simulation."""
    from impplan_cli.core.replay.model import reconstruct_savgol, replay

    rng = np.random.default_rng(0)
    ts = 0.0025
    m = (
        np.array([30.0, 30.0, 30.0, 0.6, 1.6, 1.8])
        * (1 + 0.2 * np.sin(np.arange(n) * ts / 30))[:, None]
    )
    d = 230.0 + 100.0 * (np.sin(np.arange(n) * ts / 7)[:, None] > 0)
    k = d**2 / (4 * m)
    x = np.cumsum(rng.normal(scale=1e-5, size=(n, 6)), axis=0)
    start = time.perf_counter()
    u = reconstruct_savgol(x, m, d, k, ts, window=21, held=True)
    mid = time.perf_counter()
    replay(u, m[:-1], d[:-1], k[:-1], np.zeros((6, 2)), ts)
    return mid - start, time.perf_counter() - mid


def _timed(args: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "impplan_cli", *args], check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    """Print the figures."""
    scale = float(os.environ.get("IMPPLAN_BENCH_SCALE", "1.0"))
    duration = 3600.0 * scale
    n = int(duration * 400)
    runs = [_core(n) for _ in range(3)]
    recon, sim = min(r[0] for r in runs), min(r[1] for r in runs)
    core = min(r[0] + r[1] for r in runs)
    print(
        f"   replay core, {n} samples x 6 axes, time-varying m, d, k: exact ZOH simulation "
        f"{sim:.3f} s (target < 0.7 s at 1.44 M); Savitzky–Golay reconstruction {recon:.3f} s; "
        f"both {core:.3f} s (best of 3)"
    )
    figures: dict[str, float] = {"simulation_s": sim, "reconstruction_s": recon}
    for scenario in ("crawl", "walk-rough"):
        figures.update(_command(scenario, duration))
    print("   " + json.dumps(figures))


def _command(scenario: str, duration: float) -> dict[str, float]:
    """``impplan replay`` against ``impplan errors`` on one simulated log and its plan.

    ``crawl`` walks, changes its configuration and crawls: the inertia, and with it the
    planned d and k, change over time (a time-varying schedule, as the issue asks).
    ``walk-rough`` has a constant inertia, so its plan is one value per axis.
    """
    OUT.mkdir(exist_ok=True)
    log = OUT / f"{scenario}-{int(duration)}s.mcap"
    if not log.exists():
        print(f"   generating {log} ...", flush=True)
        subprocess.run(
            [*IMPPLAN, "simulate", scenario, "-o", str(log), "--duration", str(duration)],
            check=True,
            capture_output=True,
        )
    from impplan_cli.files.schedule_read import read_schedule

    reads: dict[str, tuple[float, float]] = {}
    for suffix in ("json", "npz"):
        path = OUT / f"{scenario}-schedule-{int(duration)}s.{suffix}"
        if not path.exists() or path.stat().st_mtime < log.stat().st_mtime:
            plan = [*IMPPLAN, "plan", "--inertia-log", str(log), *PLAN_ARGS]
            subprocess.run([*plan, "-o", str(path), "--force"], check=True, capture_output=True)
        start = time.perf_counter()
        schedule = read_schedule(path)
        reads[suffix] = (time.perf_counter() - start, path.stat().st_size / 1e6)
    changes = int(np.count_nonzero(np.any(np.diff(schedule.d, axis=0) != 0, axis=1)))
    kind = f"time-varying d, k ({changes} changes of d)" if changes else "constant"
    print(
        f"   {scenario}: schedule of {len(schedule)} samples, {kind}; read_schedule: "
        + ", ".join(f".{sfx} {sec:.2f} s ({mb:.0f} MB)" for sfx, (sec, mb) in reads.items()),
        flush=True,
    )
    sched = OUT / f"{scenario}-schedule-{int(duration)}s.npz"
    # Interleaved, so that both see the machine in the same states; best and median of 6.
    errors_runs, replay_runs = [], []
    for _ in range(6):
        errors_runs.append(_timed(["errors", str(log), "--json"]))
        replay_runs.append(
            _timed(["replay", str(log), "--schedule", str(sched), "--json", "--fail-on", "none"])
        )
    t_errors, t_replay = min(errors_runs), min(replay_runs)
    med_errors, med_replay = float(np.median(errors_runs)), float(np.median(replay_runs))
    print(f"   impplan errors {log.name}: best {t_errors:.2f} s, median {med_errors:.2f} s")
    print(
        f"   impplan replay {log.name} (no report): best {t_replay:.2f} s, median "
        f"{med_replay:.2f} s = {t_replay / t_errors:.2f}x errors (best), "
        f"{med_replay / med_errors:.2f}x (median) (target <= 1.5x)",
        flush=True,
    )
    return {f"{scenario}_errors_s": t_errors, f"{scenario}_replay_s": t_replay}


if __name__ == "__main__":
    main()
