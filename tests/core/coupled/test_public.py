"""``CoupledPlanner`` from its public path plans the gains the coupled design does."""

from __future__ import annotations

import numpy as np

from impplan_cli.core.coupled.design import design_gains
from tests.core.coupled.example import FREE, X0, XDOT0, B, base_inertia


def test_public_coupled_planner_steps_as_the_design() -> None:
    from impplan_cli.core.coupled import online
    from impplan_cli.core.planning import CoupledPlanner, Planner

    assert CoupledPlanner is online.CoupledPlanner
    assert Planner.__module__ == "impplan_cli.core.planning.online"
    lam = base_inertia()
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=0.0025, limits=FREE)
    K, D = planner.step(lam, B)
    g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE)
    np.testing.assert_allclose(K, g.K, rtol=1e-9)
    np.testing.assert_allclose(D, g.D, rtol=1e-9)
