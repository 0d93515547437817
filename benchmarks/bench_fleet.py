"""Many logs at once: ``impplan errors DIR`` with ``--jobs 1`` and ``--jobs 2`` against a plain
loop over the logs, the per-log cost over a fleet of 1 000 short logs, and the client's memory
as the fleet grows.

Targets (issue): on a folder of at least 10 logs, ``--jobs 2`` at most 0.6x the time of
``--jobs 1`` on a 2-core machine, ``--jobs 1`` within 1.1x of a plain loop; per-log overhead
under 50 ms over 1 000 short logs; the client's memory flat in the number of logs.
``IMPPLAN_BENCH_SCALE`` scales the logs' duration (default 1.0: 10 logs of 600 s at 400 Hz).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

OUT = Path("bench_output") / "fleet"
LONG_LOGS = 10
SHORT_LOGS = 1000

LOOP = """
import sys, time
from pathlib import Path
from impplan_cli.api.errors import compute_errors
from impplan_cli.logs.discover import find_logs
start = time.perf_counter()
for log in find_logs([sys.argv[1]]).logs:
    compute_errors(log).to_json()
print(time.perf_counter() - start)
"""

MEMORY = """
import resource, sys
from impplan_cli.api.fleet.errors import compute_errors_many
result = compute_errors_many([sys.argv[1]], jobs=int(sys.argv[2]))
assert len(result.logs) == int(sys.argv[3]), len(result.logs)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
"""


def _run(args: list[str]) -> tuple[float, str]:
    start = time.perf_counter()
    done = subprocess.run(args, check=True, capture_output=True, text=True)
    return time.perf_counter() - start, done.stdout


def _errors(folder: Path, jobs: int) -> float:
    """Best of two wall times of ``impplan errors FOLDER --jobs N --json``, s."""
    cmd = [sys.executable, "-m", "impplan_cli", "errors", str(folder), "--jobs", str(jobs)]
    return min(_run([*cmd, "--json"])[0] for _ in range(2))


def _loop(folder: Path) -> float:
    """Best of two wall times of a plain Python loop of ``compute_errors`` over the logs
    (with the interpreter's start and imports, as the command has), s."""
    return min(_run([sys.executable, "-c", LOOP, str(folder)])[0] for _ in range(2))


def _fleet(folder: Path, count: int, seconds: float, seed0: int) -> None:
    from impplan_cli.api.simulate import simulate

    folder.mkdir(parents=True, exist_ok=True)
    for i in range(count):
        simulate("walk-rough", folder / f"walk-{i:04d}.mcap", seed=seed0 + i, duration_s=seconds)


def _copies(source: Path, folder: Path, count: int) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(count):
        shutil.copy(source, folder / f"walk-{i:04d}.mcap")


def main() -> None:
    """Print the figures."""
    scale = float(os.environ.get("IMPPLAN_BENCH_SCALE", "1.0"))
    seconds = 600.0 * scale
    shutil.rmtree(OUT, ignore_errors=True)
    long_dir = OUT / "long"
    _fleet(long_dir, LONG_LOGS, seconds, 100)
    size = sum(p.stat().st_size for p in long_dir.iterdir()) / 1e6
    loop = _loop(long_dir)
    one = _errors(long_dir, 1)
    two = _errors(long_dir, 2)
    print(
        f"   {LONG_LOGS} logs of {seconds:g} s at 400 Hz ({size:.0f} MB MCAP): plain loop "
        f"{loop:.2f} s, --jobs 1 {one:.2f} s ({one / loop:.2f}x the loop, target <= 1.1x), "
        f"--jobs 2 {two:.2f} s ({two / one:.2f}x --jobs 1, target <= 0.6x)"
    )

    short_dir = OUT / "short"
    _fleet(OUT / "one", 1, 0.5, 7)
    _copies(OUT / "one" / "walk-0000.mcap", short_dir, SHORT_LOGS)
    loop = _loop(short_dir)
    one = _errors(short_dir, 1)
    two = _errors(short_dir, 2)
    print(
        f"   {SHORT_LOGS} logs of 0.5 s: plain loop {loop:.2f} s; per log over the loop: "
        f"--jobs 1 {(one - loop) / SHORT_LOGS * 1e3:.1f} ms, --jobs 2 "
        f"{(2 * two - loop) / SHORT_LOGS * 1e3:.1f} ms of worker time (target < 50 ms); "
        f"--jobs 2 wall {two:.2f} s ({two / SHORT_LOGS * 1e3:.1f} ms a log)"
    )

    rss = {}
    for count in (100, SHORT_LOGS):
        folder = OUT / f"mem{count}"
        folder.mkdir(parents=True, exist_ok=True)
        for i, log in enumerate(sorted(short_dir.iterdir())[:count]):
            os.link(log, folder / f"w{i:04d}.mcap")
        _, out = _run([sys.executable, "-c", MEMORY, str(folder), "2", str(count)])
        rss[count] = int(out.split()[-1])
    growth = (rss[SHORT_LOGS] - rss[100]) / (SHORT_LOGS - 100)
    one_log = len(json.dumps(_one_result(short_dir)))
    print(
        f"   client peak memory: {rss[100] / 1e6:.0f} MB for 100 logs, "
        f"{rss[SHORT_LOGS] / 1e6:.0f} MB for {SHORT_LOGS} ({growth / 1e3:.1f} kB a log; "
        f"a log's result is {one_log / 1e3:.1f} kB of JSON, its series "
        f"{(OUT / 'one' / 'walk-0000.mcap').stat().st_size / 1e3:.0f} kB of MCAP)"
    )
    shutil.rmtree(OUT, ignore_errors=True)


def _one_result(folder: Path) -> dict[str, object]:
    from impplan_cli.api.errors import compute_errors

    return compute_errors(next(iter(sorted(folder.iterdir())))).to_json()
