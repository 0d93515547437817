"""Many logs at once: ``impplan errors DIR`` with ``--jobs 1`` and ``--jobs 2`` against a plain
loop over the logs, the per-log cost over a fleet of 1 000 short logs, and the client's memory
as the fleet grows.

Targets: on a folder of at least 10 logs, ``--jobs 2`` at most 0.6x the time of ``--jobs 1``
on a 2-core machine, ``--jobs 1`` within 1.1x of a plain loop; per-log overhead under 50 ms
over 1 000 short logs; the client's memory flat in the number of logs.

Local workers cost a fixed time to start (Dask's import, the forkserver importing impplan,
the workers joining, then shutting down): printed first. Against it, ``--jobs 2`` wins
only once a folder's work in one process is several times longer, so the ratio is given
for folders of 10 logs of 60 s, 600 s and 3 600 s at 400 Hz (each folder one simulated log
and nine copies). ``IMPPLAN_BENCH_SCALE`` scales the logs' durations.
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


START = """
import time
from impplan_cli.api.fleet.engine import open_pool
start = time.perf_counter()
with open_pool(jobs=2, items=2, preload=("impplan_cli.api.errors",)) as pool:
    up = time.perf_counter()
print(up - start, time.perf_counter() - up)
"""


def _errors(folder: Path, jobs: int, runs: int = 2) -> float:
    """Best of ``runs`` wall times of ``impplan errors FOLDER --jobs N --json``, s."""
    cmd = [sys.executable, "-m", "impplan_cli", "errors", str(folder), "--jobs", str(jobs)]
    return min(_run([*cmd, "--json"])[0] for _ in range(runs))


def _loop(folder: Path) -> float:
    """Best of two wall times of a plain Python loop of ``compute_errors`` over the logs
    (with the interpreter's start and imports, as the command has), s."""
    return min(_run([sys.executable, "-c", LOOP, str(folder)])[0] for _ in range(2))


def _start() -> tuple[float, float]:
    """Best of three: a local cluster of two workers started and shut down, s each."""
    runs = [tuple(map(float, _run([sys.executable, "-c", START])[1].split())) for _ in range(3)]
    return min(r[0] for r in runs), min(r[1] for r in runs)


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
    shutil.rmtree(OUT, ignore_errors=True)
    up, down = _start()
    print(f"   a local cluster of 2 workers: {up:.2f} s to start, {down:.2f} s to shut down")
    for seconds in (60.0 * scale, 600.0 * scale, 3600.0 * scale):
        source, folder = OUT / f"source-{seconds:g}", OUT / f"long-{seconds:g}"
        _fleet(source, 1, seconds, 100)
        _copies(source / "walk-0000.mcap", folder, LONG_LOGS)
        size = sum(p.stat().st_size for p in folder.iterdir()) / 1e6
        runs = 1 if seconds > 1000 else 2
        one = _errors(folder, 1, runs)
        two = _errors(folder, 2, runs)
        line = f"   {LONG_LOGS} logs of {seconds:g} s ({size:.0f} MB MCAP): "
        if seconds <= 1000:
            loop = _loop(folder)
            line += f"plain loop {loop:.2f} s, --jobs 1 {one:.2f} s ({one / loop:.2f}x, <= 1.1x), "
        else:
            line += f"--jobs 1 {one:.2f} s, "
        print(line + f"--jobs 2 {two:.2f} s ({two / one:.2f}x --jobs 1, target <= 0.6x)")
        shutil.rmtree(folder)
        shutil.rmtree(source)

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
