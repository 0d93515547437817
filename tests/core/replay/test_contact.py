"""A contact's surface and stiffness fitted from position and input (oracle: the hinge the
samples were made from, and a simulated obstacle of known stiffness)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.replay import replay_log
from impplan_cli.api.replay_notes import estimate_contact
from impplan_cli.api.simulate import simulate
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.core.replay.contact import fit_contact

TS = 0.0025


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_the_hinge_the_samples_were_made_from_is_found(side: float) -> None:
    rng = np.random.default_rng(3)
    n = 2000
    t = np.arange(n) * TS
    surface, stiffness = 0.46, 8000.0
    # the position wanders about the surface, in contact about half the time
    p = surface + 0.004 * np.sin(2 * np.pi * 1.3 * t) + 0.001 * rng.standard_normal(n)
    depth = np.maximum(side * (p - surface), 0.0)
    u = 3.0 - side * stiffness * depth + 5.0 * rng.standard_normal(n)
    fit = fit_contact(p, u, TS)
    assert fit is not None
    assert fit.side == side
    assert fit.stiffness == pytest.approx(stiffness, rel=0.05)
    assert fit.surface == pytest.approx(surface, abs=5e-4)
    assert fit.windows >= 5


def test_no_contact_is_none() -> None:
    rng = np.random.default_rng(4)
    p = 0.003 * rng.standard_normal(2000)
    assert fit_contact(p, 20.0 * rng.standard_normal(2000), TS) is None


def test_a_simulated_obstacle_gives_its_stiffness_back(tmp_path: Path) -> None:
    """An obstacle pressing the base down 2 cm below the reference, of a stiffness other than
    the default the hint falls back to; the reference bounces under it while it holds."""
    config = tmp_path / "push.yaml"
    config.write_text(
        "push:\n  step_forces: []\n  obstacles:\n"
        "    - {axis: z, start_s: 0.3, end_s: 2.3, stiffness: 8000.0, surface: 0.46, "
        "side: 1.0, ramp_s: 0.2}\n"
    )
    log = tmp_path / "push.mcap"
    simulate("push", log, duration_s=5.0, config=config)  # two halves, low then high gains
    d = np.array([230.0, 230.0, 230.0, 19.0, 36.0, 38.0])
    k = np.array([440.0, 440.0, 440.0, 200.0, 200.0, 200.0])
    m = np.array([30.0, 30.0, 30.0, 0.6, 1.6, 1.8])
    sched = Schedule(ts=TS, t=np.zeros(1), m=m[None], b=np.full((1, 6), 0.5), d=d[None], k=k[None])
    result = replay_log(log, sched, d_intrinsic=[50.4885, 64.4859, 75.6533, 0, 0, 0])
    assert result.data.position is not None
    for t0 in (0.0, 2.5):  # each half's obstacle, after its approach
        surface, stiffness = estimate_contact(result, 2, t0 + 0.5, t0 + 2.3, side=-1.0)
        assert stiffness == pytest.approx(8000.0, rel=0.25)
        # 0.46 m less the reference height 0.48 m (which bounces 6 mm)
        assert surface == pytest.approx(-0.02, abs=0.004)
