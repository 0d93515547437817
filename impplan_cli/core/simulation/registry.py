"""The scenarios by name: :func:`build` runs the builder of one of :data:`SCENARIOS`."""

from __future__ import annotations

from collections.abc import Callable

from impplan_cli.core.simulation.coupled_walk import walk_coupled
from impplan_cli.core.simulation.identification_trials import identify_scenario
from impplan_cli.core.simulation.scenarios import (
    Config,
    ScenarioData,
    bound_change,
    crawl,
    push,
    walk_rough,
)

BUILDERS: dict[str, Callable[[Config], ScenarioData]] = {
    "walk-rough": walk_rough,
    "identify": identify_scenario,
    "crawl": crawl,
    "bound-change": bound_change,
    "push": push,
    "walk-coupled": walk_coupled,
}


def build(name: str, cfg: Config) -> ScenarioData:
    """Simulate scenario ``name`` with the effective parameters ``cfg``.

    Raises:
        KeyError: Unknown scenario (the command line checks names first).
    """
    return BUILDERS[name](cfg)
