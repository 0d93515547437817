"""Writing a 1-hour schedule: `impplan plan --duration 3600 -o s.FORMAT` for every format.

Each command runs in a fresh process (constant inputs, 400 Hz, 1.44 M samples); its wall
time, CPU time and peak resident memory are measured (best of 3 wall times; the memory of
that run). The ratios are to the NPZ command of the same run; the targets: MCAP within 3x,
CSV and JSON within 5x, and peak memory at most 2x the schedule's arrays for every format.
``IMPPLAN_BENCH_SCALE`` scales the duration.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCALE = float(os.environ.get("IMPPLAN_BENCH_SCALE", "1.0"))
ARGS = [
    "plan",
    "--x0-max", "0.0218,0.016,0.0057,0.0192,0.0097,0.0301",
    "--xdot0-max", "0.1729,0.124,0.0635,0.4331,0.2396,0.1633",
    "--inertia", "30,30,30,1.2,2.5,2.8",
    "--b", "0.04,0.04,0.04,0.5236,0.5236,0.5236",
]  # fmt: skip
FORMATS = ("npz", "mcap", "csv", "json")


def run(out: Path) -> tuple[float, float, int]:
    """Wall s, CPU s and peak RSS bytes of one `impplan plan ... -o out`."""
    cmd = [sys.executable, "-m", "impplan_cli", *ARGS, "--duration", f"{3600 * SCALE:g}"]
    start = time.perf_counter()
    proc = subprocess.Popen(
        [*cmd, "-o", str(out), "--force"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    if status != 0:
        raise SystemExit(f"impplan plan -o {out.name} failed ({status})")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss * 1024


def arrays_bytes(npz: Path) -> tuple[int, int]:
    """Samples, and bytes of the schedule's arrays as a command holds them in memory."""
    from impplan_cli.files.schedule_read import read_schedule

    schedule = read_schedule(npz)
    names = ("t", "m", "b", "d", "k", "d_total", "mdot", "limit", "feasible", "peak")
    held = [getattr(schedule, n) for n in names if getattr(schedule, n, None) is not None]
    return len(schedule.t), sum(a.nbytes for a in held)


def main() -> None:
    best: dict[str, tuple[float, float, int]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        best["npz"] = min(run(Path(tmp) / "s.npz") for _ in range(3))
        samples, arrays = arrays_bytes(Path(tmp) / "s.npz")
        print(f"   {samples} samples; the schedule's arrays: {arrays / 1e6:.0f} MB")
        for fmt in FORMATS:
            if fmt != "npz":
                best[fmt] = min(run(Path(tmp) / f"s.{fmt}") for _ in range(3))
            size = (Path(tmp) / f"s.{fmt}").stat().st_size
            wall, cpu, rss = best[fmt]
            ratio = wall / best["npz"][0]
            print(
                f"   -o s.{fmt:<4}  {wall:6.2f} s wall  {cpu:6.2f} s CPU  "
                f"{ratio:4.1f}x npz  peak {rss / 1e9:.2f} GB ({rss / arrays:.1f}x arrays)  "
                f"{size / 1e6:.0f} MB"
            )
