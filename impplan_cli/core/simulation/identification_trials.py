"""The ``identify`` scenario: the paper's identification procedure (Sec. V-A).

The controller's damping gain is zero on the translational axes and their stiffness is set
to each tested value ``k``; the base is moved to a displacement ``x0`` on one axis (a
raised-cosine ramp), held there, released at rest, and its free response
``m x'' + d_intrinsic x' + k x = 0`` recorded. Every (axis, k, x0) trial is repeated. The
axes that are not held move freely all along (they only carry what is left of earlier
trials). Events mark each release (``trial_start``) and the end of each free response
(``trial_end``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from impplan_cli.core.dynamics.sampled import discretize, scan_affine
from impplan_cli.core.simulation.plant import ErrorTrajectory, StepSeries
from impplan_cli.core.simulation.scenarios import (
    Config,
    Event,
    FloatArray,
    ScenarioData,
    base_truth,
    initial_state,
    noise_from,
    six,
)
from impplan_cli.core.simulation.walking import Blend, Gait, WalkReference
from impplan_cli.naming import AXES, TRANSLATIONAL


def trial_plan(cfg: Config) -> list[tuple[int, float, float]]:
    """The trials in the order they run: ``(axis index, k, x0)``, repetitions adjacent."""
    trials = []
    for axis in TRANSLATIONAL:
        for k in cfg["stiffness"]:
            for x0 in cfg["displacements"][axis]:
                for _ in range(int(cfg["repetitions"])):
                    trials.append((AXES.index(axis), float(k), float(x0)))
    return trials


def identify_scenario(cfg: Config) -> ScenarioData:
    """Simulate the identification procedure with the parameters ``cfg``."""
    period_ns = round(1e9 / float(cfg["rate_hz"]))
    ts = period_ns * 1e-9
    n_ramp = max(round(float(cfg["ramp_s"]) / ts), 1)
    n_hold = round(float(cfg["hold_s"]) / ts)
    n_free = max(round(float(cfg["free_s"]) / ts), 1)
    length = n_ramp + n_hold + n_free
    plan = trial_plan(cfg)
    if cfg["duration_s"] is None:
        n = len(plan) * length + 1
    else:
        n = max(round(float(cfg["duration_s"]) / ts), 1) + 1
    plan = plan[: (n - 1) // length]

    m = six(cfg["robot"]["m"])
    d_int = six(cfg["robot"]["d_intrinsic"])
    base_gains = np.concatenate([six(cfg["gains"]["k"]), six(cfg["gains"]["d"])])
    states = np.zeros((n, len(AXES), 2))
    states[0] = initial_state(cfg)
    changes: list[tuple[int, Any]] = [(0, _trial_gains(base_gains, plan[0][1] if plan else None))]
    events: list[Event] = []
    trials_truth = []
    for j, (axis, k, x0) in enumerate(plan):
        s0 = j * length
        s_rel = s0 + n_ramp + n_hold
        s_end = s_rel + n_free
        gains = _trial_gains(base_gains, k)
        changes.append((s0, gains))
        _free(states, s0, s_rel, m, gains, d_int, ts)
        x_a = states[s0, axis, 0]
        tau = np.arange(n_ramp + 1) / n_ramp
        ramp_t = n_ramp * ts
        states[s0 : s0 + n_ramp + 1, axis, 0] = x_a + (x0 - x_a) * 0.5 * (1 - np.cos(np.pi * tau))
        states[s0 : s0 + n_ramp + 1, axis, 1] = (
            (x0 - x_a) * 0.5 * np.pi / ramp_t * np.sin(np.pi * tau)
        )
        states[s0 + n_ramp : s_rel + 1, axis] = (x0, 0.0)
        _free(states, s_rel, s_end, m, gains, d_int, ts)
        number = j + 1
        name = AXES[axis]
        events.append(
            Event(s_rel, {"event": "trial_start", "axis": name, "k": k, "x0": x0, "trial": number})
        )
        events.append(Event(s_end, {"event": "trial_end", "axis": name, "trial": number}))
        trials_truth.append(
            {
                "trial": number,
                "axis": name,
                "k": k,
                "x0": x0,
                "start_s": s_rel * ts,
                "end_s": s_end * ts,
                "zeta": d_int[axis] / (2.0 * math.sqrt(k * m[axis])),
            }
        )
    last = len(plan) * length
    if last < n - 1:
        _free(states, last, n - 1, m, changes[-1][1], d_int, ts)

    errors = ErrorTrajectory(
        x=np.ascontiguousarray(states[:, :, 0]), xdot=np.ascontiguousarray(states[:, :, 1])
    )
    height = float(cfg["walk"]["height_m"])
    reference = WalkReference(
        n,
        ts,
        gait=Gait(frequency_hz=1.0),
        speed=(Blend(0.0, 0.0, 0.0, 0.0),),
        height=(Blend(0.0, 0.0, height, height),),
    )
    truth = base_truth(cfg, "identify", errors, n, period_ns)
    truth["trials"] = trials_truth
    truth["d_gain"] = 0.0
    return ScenarioData(
        name="identify",
        seed=int(cfg["seed"]),
        n=n,
        period_ns=period_ns,
        start_time_ns=int(cfg["start_time_ns"]),
        reference=reference,
        errors=errors,
        gains=StepSeries.from_changes(changes),
        inertia=StepSeries.constant(m),
        events=tuple(events),
        noise=noise_from(cfg),
        truth=truth,
    )


def _trial_gains(base: FloatArray, k: float | None) -> FloatArray:
    """Gains during a trial: translational stiffness ``k`` and damping 0; rotational as set."""
    gains: FloatArray = base.copy()
    if k is not None:
        gains[0:3] = k
        gains[6:9] = 0.0
    return gains


def _free(
    states: FloatArray,
    start: int,
    stop: int,
    m: FloatArray,
    gains: FloatArray,
    d_int: FloatArray,
    ts: float,
) -> None:
    """Advance every axis freely (no force) from sample ``start`` to ``stop``, in place."""
    steps = stop - start
    if steps <= 0:
        return
    phi, _ = discretize(m, gains[6:] + d_int, gains[:6], ts)
    a = np.broadcast_to(phi, (steps, *phi.shape))
    b = np.zeros((steps, len(AXES), 2))
    states[start : stop + 1] = scan_affine(a, b, states[start])
