"""``impplan plan`` as a library function: :func:`plan` returns a :class:`PlanResult`.

Inputs come from files or values: the disturbance box from an ``impplan errors`` JSON, a
walking log or values; the inertia from a log's inertia signal (resampled at ``ts``) or
constant, per axis or the full 6x6 matrix; the bounds from a bounds YAML, a log's ``bounds``
events or constant; the limits from a YAML file or
:class:`~impplan_cli.core.planning.planner.Limits`; the intrinsic damping from an
``impplan identify`` JSON.

- :mod:`.run`: :func:`plan` itself, the inputs read then the per-axis plan;
- :mod:`.coupled`: the plan for the full 6x6 inertia;
- :mod:`.options`, :mod:`.inputs`, :mod:`.inertia`: the options checked, the disturbance,
  limits, intrinsic damping and bounds, the inertia and the grid it sets;
- :mod:`.result`: :class:`PlanResult`, what the schedule says and its JSON.
"""

from __future__ import annotations

from impplan_cli.api.plan.options import LogOptions, PerAxis, json_of
from impplan_cli.api.plan.result import PlanResult
from impplan_cli.api.plan.run import plan

__all__ = ["LogOptions", "PerAxis", "PlanResult", "json_of", "plan"]
