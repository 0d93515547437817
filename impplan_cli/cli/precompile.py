"""Compile the numba loops ahead of the first run: ``python -m impplan_cli.cli.precompile``.

The loops are compiled on first use and cached on disk (numba's ``cache=True``: beside the
sources when that folder is writable, else in the user's cache folder). Compiling them all
takes tens of seconds, which the first ``simulate``, ``plan`` or ``replay`` after an install
would otherwise spend (``identify`` uses none). A cached loop is compiled again when any
source it is compiled from changes (:mod:`impplan_cli.jitcache`). This runs the chain once on
short simulated logs in a temporary folder, so every loop the commands use is compiled with
the argument types they pass, and cached; ``make`` runs it right after installing. Run it
again after upgrading numba or impplan.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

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
        _coupled(errors, logs["walk-rough"], Path(tmp))
    return time.perf_counter() - start


def _coupled(errors: Any, log: Path, tmp: Path) -> None:
    """The coupled chain: a plan with a full inertia, its 12-state replay, and the online
    planner (its compiled step, :mod:`impplan_cli.core.coupled.online.step_kernels`) over a
    changing inertia and a bound decrease, with and without intrinsic damping."""
    import numpy as np

    from impplan_cli.api.errors import compute_errors
    from impplan_cli.api.plan import plan
    from impplan_cli.api.replay import replay_log
    from impplan_cli.core.coupled.online import CoupledPlanner
    from impplan_cli.core.simulation.coupled_walk import rigid_body_inertia

    lam = rigid_body_inertia(30.0, [0.3, 0.9, 1.1], [0.03, 0.03, -0.04])
    b = np.array([0.04, 0.04, 0.04, 0.5236, 0.5236, 0.5236])
    schedule = tmp / "coupled.json"
    plan(errors=errors, inertia_matrix=lam, b=b).write(schedule)
    replay_log(log, schedule)
    for d_int in (None, np.array([20.0, 20.0, 20.0, 1.0, 1.0, 1.0])):
        planner = CoupledPlanner(
            x0_max=errors.x0_max, xdot0_max=errors.xdot0_max, ts=0.0025, d_intrinsic=d_int
        )
        for step in range(8):
            planner.step(lam * (1.0 + 0.01 * step), b * (0.8 if 2 <= step < 5 else 1.0))
    # Lambda(t) read from a log (its arrays read-only, as a reader gives them).
    from impplan_cli.api.plan import LogOptions
    from impplan_cli.api.simulate import simulate

    coupled_log = tmp / "walk-coupled.mcap"
    shift = {"walk-coupled": {"com_shift": {"start_s": 0.5, "duration_s": 0.1}}}
    simulate("walk-coupled", coupled_log, duration_s=1.0, seed=1, overrides=shift)
    profile = tmp / "coupled.yaml"
    profile.write_text("inertia: {topic: /impedance/inertia, layout: full}\n")
    varying = tmp / "coupled-varying.json"
    plan(
        errors=compute_errors(coupled_log),
        inertia_log=coupled_log,
        b=b,
        log_options=LogOptions(profile),
    ).write(varying)
    replay_log(coupled_log, varying, profile=profile)


def main() -> None:
    """Compile, and say how long it took."""
    print(f"impplan: compiled the numba loops in {precompile():.0f} s (cached for later runs)")


if __name__ == "__main__":
    main()
