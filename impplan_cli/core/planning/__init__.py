"""The gain-schedule planner: worst-case peaks (:mod:`.peaks`), actuation limits
(:mod:`.limits`), the stability rate limit (:mod:`.ratelimit`), the whole-schedule planner
(:mod:`.planner`), the one-step planner for a control loop (:mod:`.online`), the schedule
type (:mod:`.schedule`) and plausibility warnings (:mod:`.plausible`).

``impplan_cli.core.planning.Planner`` is the public name of the control-loop planner, and
``impplan_cli.core.planning.CoupledPlanner`` that of its counterpart for the full coupled 6x6
inertia (:class:`impplan_cli.core.coupled.online.CoupledPlanner`, imported when first used).

May import: :mod:`impplan_cli.naming`, :mod:`impplan_cli.errors`, numpy, scipy (and, for the
public ``CoupledPlanner`` only, :mod:`impplan_cli.core.coupled.online`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from impplan_cli.core.planning.online import Planner

if TYPE_CHECKING:
    from impplan_cli.core.coupled.online import CoupledPlanner

__all__ = ["CoupledPlanner", "Planner"]


def __getattr__(name: str) -> Any:
    """``CoupledPlanner``, imported on first use (:mod:`impplan_cli.core.coupled` builds on
    this package, so it cannot be imported while this package is)."""
    if name == "CoupledPlanner":
        from impplan_cli.core.coupled.online import CoupledPlanner

        return CoupledPlanner
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
