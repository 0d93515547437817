"""Compile the numba loops ahead of the first run: ``python -m impplan_cli.cli.precompile``.

The loops are compiled on first use and cached on disk (numba's ``cache=True``: beside the
sources when that folder is writable, else in the user's cache folder). Compiling them all
takes tens of seconds, which the first ``identify`` or ``replay`` after an install would
otherwise spend. This runs the chain once on short simulated logs in a temporary folder, so
every loop the commands use is compiled with the argument types they pass, and cached;
``make`` runs it right after installing. Run it again after upgrading numba or impplan.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

SCENARIOS: tuple[tuple[str, float | None], ...] = (
    ("identify", None),
    ("push", None),
    ("walk-rough", 2.0),
)
"""The logs the chain runs on, with their lengths (s; None: the scenario's own)."""


def precompile() -> float:
    """Run simulate, errors, identify, plan and replay once on short logs; seconds taken."""
    from impplan_cli.api.errors import compute_errors
    from impplan_cli.api.identify import identify
    from impplan_cli.api.plan import plan
    from impplan_cli.api.replay import replay_log
    from impplan_cli.api.simulate import simulate

    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="impplan-precompile-") as tmp:
        logs = {}
        for name, seconds in SCENARIOS:
            logs[name] = Path(tmp) / f"{name}.mcap"
            simulate(name, logs[name], duration_s=seconds, seed=1)
        errors = compute_errors(logs["walk-rough"])
        ident = identify(logs["identify"])
        schedule = Path(tmp) / "schedule.json"
        plan(
            errors=errors,
            inertia_log=logs["push"],
            b=[0.04, 0.04, 0.04, 0.5236, 0.5236, 0.5236],
            identified=ident,
        ).write(schedule)
        for name in ("push", "walk-rough"):
            replay_log(logs[name], schedule, compare=["low", "high"])
    return time.perf_counter() - start


def main() -> None:
    """Compile, and say how long it took."""
    print(f"impplan: compiled the numba loops in {precompile():.0f} s (cached for later runs)")


if __name__ == "__main__":
    main()
