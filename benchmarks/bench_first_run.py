"""The first run of every command on the sample logs: with nothing compiled, right after an
install (which runs ``python -m impplan_cli.cli.precompile``), and warm.

numba's cache goes to a fresh folder (``NUMBA_CACHE_DIR``) so the project's own cache is left
alone: "no cache" runs each command with an empty one; "after install" precompiles into it
once (its time is shown), then runs each command for the first time; "warm" runs it again.
Target: the first run after an install at most 1.5x the warm run, for every command.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

B = "0.04,0.04,0.04,0.5236,0.5236,0.5236"


def commands(out: Path) -> dict[str, list[str]]:
    """Each command on the sample logs, writing into ``out``."""
    return {
        "inspect": ["inspect", "sample_logs/walk-rough.mcap"],
        "errors": ["errors", "sample_logs/walk-rough.mcap", "-o", f"{out}/e.json", "--force"],
        "identify": ["identify", "sample_logs/identify.mcap", "-o", f"{out}/i.json", "--force"],
        "plan": ["plan", "--errors", f"{out}/e.json", "--inertia-log",
                 "sample_logs/push-ros2-mcap", "--b", B, "-o", f"{out}/s.json", "--force"],
        "replay": ["replay", "sample_logs/push-ros2-mcap", "--schedule", f"{out}/s.json",
                   "--compare", "low", "--json"],
        "simulate": ["simulate", "walk-rough", "-o", f"{out}/w.mcap", "--duration", "5",
                     "--force"],
    }  # fmt: skip


def timed(args: list[str], env: dict[str, str]) -> float:
    """Wall time of one command, s; exit 0 or 1 (a replay's verdict "fail" is a result)."""
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "impplan_cli", *args],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    if done.returncode not in (0, 1):
        sys.exit(f"impplan {' '.join(args)}: exit {done.returncode}: {done.stderr.strip()}")
    return time.perf_counter() - start


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out, cache = Path(tmp) / "out", Path(tmp) / "cache"
        out.mkdir()
        env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
        cold = {}
        for name, args in commands(out).items():
            shutil.rmtree(cache, ignore_errors=True)
            cold[name] = timed(args, env)
        shutil.rmtree(cache, ignore_errors=True)
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "impplan_cli.cli.precompile"],
            env=env,
            check=True,
            stdout=subprocess.DEVNULL,
        )
        print(f"   precompile (at install): {time.perf_counter() - start:.1f} s")
        for name, args in commands(out).items():
            first = timed(args, env)
            warm = min(timed(args, env) for _ in range(2))
            print(
                f"   {name:<9} no cache {cold[name]:6.2f} s   after install {first:6.2f} s   "
                f"warm {warm:6.2f} s   first/warm {first / warm:4.2f}x"
            )
