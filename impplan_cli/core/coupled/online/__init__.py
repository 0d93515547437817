"""The coupled planner one control step at a time: :class:`CoupledPlanner`.

- :mod:`.planner`: :class:`CoupledPlanner`, its state and the design it spreads over steps
  when a bound changes;
- :mod:`.step_kernels`: its compiled step (the inertia's check, the warm-started Newton
  iteration, the intrinsic floor, the rate limit);
- :mod:`.safe_kernels`: the scaled gains that keep a changed bound at once.

docs/method.md ("Online", "A bound change") has the derivations.

May import: numpy, numba, :mod:`impplan_cli.errors` and the other modules of
:mod:`impplan_cli.core.coupled` and ``impplan_cli.core``; never files, logs, signals,
report, api or cli.
"""

from __future__ import annotations

from impplan_cli.core.coupled.online.planner import CoupledPlanner

__all__ = ["CoupledPlanner"]
