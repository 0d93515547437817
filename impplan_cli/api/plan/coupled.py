"""The coupled plan: the full 6x6 task-space inertia (docs/method.md, "Coupled inertia"),
its schedule carrying K, D and Lambda, and how it compares with the per-axis plan.
"""

from __future__ import annotations

from typing import Any

from impplan_cli.api.plan.options import FloatArray, PerAxis, warn
from impplan_cli.api.plan.result import PlanResult
from impplan_cli.core.planning.planner import Limits
from impplan_cli.errors import ConfigError


def refuse_mdot(mdot: PerAxis | None, *, from_log: bool) -> None:
    """Refuse a constant ``mdot``, which only a per-axis plan takes.

    Raises:
        ConfigError: ``mdot`` is given.
    """
    if mdot is None:
        return
    where = "an inertia log with matrices" if from_log else "--inertia-matrix"
    raise ConfigError(
        f"the coupled plan ({where}) takes no --mdot",
        hint="drop --mdot: the coupled plan bounds the rate of Lambda(t) itself",
    )


def plan_matrices(
    lam: FloatArray,
    b_rows: FloatArray,
    *,
    x0: FloatArray,
    xd: FloatArray,
    ts: float,
    t: FloatArray,
    limits: Limits,
    constraint: Any,
    zeta: float,
    margin: float,
    inputs: dict[str, Any],
    d_star: Any,
    d_intrinsic: FloatArray | None = None,
) -> PlanResult:
    """The coupled plan over ``lam`` ((6, 6) or (N, 6, 6)), its comparison with the per-axis
    plan among the warnings and in :attr:`PlanResult.coupled`; ``d_star(schedule)`` gives
    the per-axis damping before the limits. With ``d_intrinsic`` the plan is for the total
    damping and the controller commands the rest, kept positive definite."""
    from impplan_cli.core.coupled.to_schedule import compare_text, plan_coupled

    coupled = plan_coupled(
        lam,
        b_rows,
        x0_max=x0,
        xdot0_max=xd,
        ts=ts,
        t=t,
        limits=limits,
        constraint=constraint,
        zeta=zeta,
        margin=margin,
        inputs=inputs,
        d_intrinsic=d_intrinsic,
    )
    warn(inputs, compare_text(coupled.compare))
    return PlanResult(coupled.schedule, d_star(coupled.schedule), coupled=coupled.compare)
