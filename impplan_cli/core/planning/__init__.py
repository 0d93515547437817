"""The gain-schedule planner: worst-case peaks (:mod:`.peaks`), actuation limits
(:mod:`.limits`), the stability rate limit (:mod:`.ratelimit`), the whole-schedule planner
(:mod:`.planner`), the one-step planner for a control loop (:mod:`.online`), the schedule
type (:mod:`.schedule`) and plausibility warnings (:mod:`.plausible`).

``impplan_cli.core.planning.Planner`` is the public name of the control-loop planner.

May import: :mod:`impplan_cli.naming`, :mod:`impplan_cli.errors`, numpy, scipy.
"""

from __future__ import annotations

from impplan_cli.core.planning.online import Planner

__all__ = ["Planner"]
