"""The ``identify`` scenario: the paper's identification procedure (Sec. V-A), by protocol.

Every (axis, k, x0) trial is repeated; each gives a free response
``m x'' + (d_intrinsic + d_c) x' + k x = 0`` recorded for ``free_s``. How the response is
started depends on ``protocol``:

- ``hold`` (the paper's): the damping gain is zero on the translational axes and their
  stiffness the trial's ``k``; the base is moved to ``x0`` (a raised-cosine ramp), held
  there, and released at rest. The axes that are not held move freely all along (they only
  carry what is left of earlier trials).
- ``damped``: as ``hold``, with the controller's damping gain ``d_c`` on the translational
  axes taken in turn from ``controller_damping`` (one value per repetition).
- ``step``: under stiff ``holding_gains`` the robot tracks a reference displaced by ``x0``
  (a raised-cosine ramp, then a hold); at the release the reference steps back and, at the
  same sample, the axis's gains switch to ``(k, d = 0)``: the error jumps from about 0 to
  about ``x0``. The other axes keep the holding gains.
- ``push``: after settling under the holding gains, the axis's gains switch to
  ``(k, d = 0)``; at rest, a short push (a raised-sine force of ``push_s``, sized for an
  amplitude of about ``x0``) sets it moving; the free response starts when the push ends.

Events: ``trial_start`` at each release (at the push's start for ``push``, as a lab's script
writes it when it triggers the push) and ``trial_end`` at the end of each free response.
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

PROTOCOLS = ("hold", "step", "push", "damped")
"""The protocols the scenario simulates."""

PUSH_SUBSTEPS = 20
"""Integration sub-steps per sample while a push acts."""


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
    protocol = str(cfg["protocol"])
    period_ns = round(1e9 / float(cfg["rate_hz"]))
    ts = period_ns * 1e-9
    n_ramp = max(round(float(cfg["ramp_s"]) / ts), 1)
    n_hold = round(float(cfg["hold_s"]) / ts)
    n_free = max(round(float(cfg["free_s"]) / ts), 1)
    n_push = max(round(float(cfg["push_s"]) / ts), 1) if protocol == "push" else 0
    length = n_ramp + n_hold + n_push + n_free
    plan = trial_plan(cfg)
    if cfg["duration_s"] is None:
        n = len(plan) * length + 1
    else:
        n = max(round(float(cfg["duration_s"]) / ts), 1) + 1
    plan = plan[: (n - 1) // length]

    m = six(cfg["robot"]["m"])
    d_int = six(cfg["robot"]["d_intrinsic"])
    base_gains = np.concatenate([six(cfg["gains"]["k"]), six(cfg["gains"]["d"])])
    holding = base_gains.copy()
    holding[0:3] = float(cfg["holding_gains"]["k"])
    holding[6:9] = float(cfg["holding_gains"]["d"])
    d_cs = [float(v) for v in cfg["controller_damping"]] if protocol == "damped" else [0.0]
    states = np.zeros((n, len(AXES), 2))
    states[0] = initial_state(cfg)
    offset = np.zeros((n, len(AXES), 2)) if protocol == "step" else None
    if protocol in ("hold", "damped"):
        first = _trial_gains(base_gains, plan[0][1] if plan else None, d_cs[0])
    else:
        first = holding
    changes: list[tuple[int, Any]] = [(0, first)]
    events: list[Event] = []
    trials_truth = []
    for j, (axis, k, x0) in enumerate(plan):
        s0 = j * length
        d_c = d_cs[j % len(d_cs)]
        if protocol in ("hold", "damped"):
            gains = _trial_gains(base_gains, k, d_c)
            changes.append((s0, gains))
            s_rel = _hold_trial(states, s0, n_ramp, n_hold, axis, x0, m, gains, d_int, ts)
            s_event = s_rel
        elif protocol == "step":
            assert offset is not None
            gains = _axis_gains(holding, axis, k)
            changes.append((s0, holding))
            s_rel = s0 + n_ramp + n_hold
            changes.append((s_rel, gains))
            _step_approach(states, offset, s0, n_ramp, n_hold, axis, x0, m, holding, d_int, ts)
            s_event = s_rel
        else:
            gains = _axis_gains(holding, axis, k)
            changes.append((s0, holding))
            changes.append((s0 + n_ramp, gains))
            s_event = s0 + n_ramp + n_hold
            s_rel = s_event + n_push
            _free(states, s0, s0 + n_ramp, m, holding, d_int, ts)
            _free(states, s0 + n_ramp, s_rel, m, gains, d_int, ts)  # the push's axis: below
            _push(states, s_event, n_push, axis, x0, m[axis], d_int[axis], k, ts)
        s_end = s_rel + n_free
        _free(states, s_rel, s_end, m, gains, d_int, ts)
        number = j + 1
        name = AXES[axis]
        events.append(
            Event(
                s_event, {"event": "trial_start", "axis": name, "k": k, "x0": x0, "trial": number}
            )
        )
        events.append(Event(s_end, {"event": "trial_end", "axis": name, "trial": number}))
        trials_truth.append(
            {
                "trial": number,
                "axis": name,
                "k": k,
                "d": d_c,
                "x0": x0,
                "protocol": protocol,
                "start_s": s_rel * ts,
                "end_s": s_end * ts,
                "zeta": (d_int[axis] + d_c) / (2.0 * math.sqrt(k * m[axis])),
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
    truth["protocol"] = protocol
    truth["d_gain"] = 0.0 if protocol != "damped" else None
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
        reference_offset=None
        if offset is None
        else ErrorTrajectory(
            x=np.ascontiguousarray(offset[:, :, 0]), xdot=np.ascontiguousarray(offset[:, :, 1])
        ),
    )


def _hold_trial(
    states: FloatArray,
    s0: int,
    n_ramp: int,
    n_hold: int,
    axis: int,
    x0: float,
    m: FloatArray,
    gains: FloatArray,
    d_int: FloatArray,
    ts: float,
) -> int:
    """Move ``axis`` to ``x0`` (a raised-cosine ramp) and hold it; returns the release sample."""
    s_rel = s0 + n_ramp + n_hold
    _free(states, s0, s_rel, m, gains, d_int, ts)
    x_a = states[s0, axis, 0]
    tau = np.arange(n_ramp + 1) / n_ramp
    ramp_t = n_ramp * ts
    states[s0 : s0 + n_ramp + 1, axis, 0] = x_a + (x0 - x_a) * 0.5 * (1 - np.cos(np.pi * tau))
    states[s0 : s0 + n_ramp + 1, axis, 1] = (x0 - x_a) * 0.5 * np.pi / ramp_t * np.sin(np.pi * tau)
    states[s0 + n_ramp : s_rel + 1, axis] = (x0, 0.0)
    return s_rel


def _step_approach(
    states: FloatArray,
    offset: FloatArray,
    s0: int,
    n_ramp: int,
    n_hold: int,
    axis: int,
    x0: float,
    m: FloatArray,
    holding: FloatArray,
    d_int: FloatArray,
    ts: float,
) -> None:
    """The reference moves to ``x0`` and holds under the holding gains; the error follows
    ``m e'' + (d_h + d_intrinsic) e' + k_h e = -m r''``. At the release sample the reference
    is back at 0 (``offset`` there is 0) and the error is ``x0`` more."""
    s_rel = s0 + n_ramp + n_hold
    _free(states, s0, s_rel, m, holding, d_int, ts)
    ramp_t = n_ramp * ts
    tau = np.arange(n_ramp + 1) / n_ramp
    offset[s0 : s0 + n_ramp + 1, axis, 0] = x0 * 0.5 * (1 - np.cos(np.pi * tau))
    offset[s0 : s0 + n_ramp + 1, axis, 1] = x0 * 0.5 * np.pi / ramp_t * np.sin(np.pi * tau)
    offset[s0 + n_ramp : s_rel, axis] = (x0, 0.0)
    # The reference's acceleration over each step (its velocity change), held over it.
    accel = np.zeros(s_rel - s0)
    accel[:n_ramp] = np.diff(offset[s0 : s0 + n_ramp + 1, axis, 1]) / ts
    phi, gamma = discretize(m[axis], holding[6 + axis] + d_int[axis], holding[axis], ts)
    steps = s_rel - s0
    a = np.broadcast_to(phi, (steps, 2, 2))
    b = gamma[None, :] * (-m[axis] * accel)[:, None]
    states[s0 : s_rel + 1, axis] = scan_affine(a, b, states[s0, axis])
    states[s_rel, axis, 0] += x0


def _push(
    states: FloatArray,
    start: int,
    n_push: int,
    axis: int,
    x0: float,
    m: float,
    d: float,
    k: float,
    ts: float,
) -> None:
    """A raised-sine push ``F sin²(π t / T)`` over ``n_push`` samples from ``start``, sized so
    that the free response after it swings to about ``x0``; the axis's state in place."""
    duration = n_push * ts
    force = 2.0 * m * math.sqrt(k / m) * x0 / duration  # impulse F T / 2 = m omega x0
    h = ts / PUSH_SUBSTEPS
    phi, gamma = discretize(m, d, k, h)
    state = states[start, axis].copy()
    for i in range(n_push):
        for j in range(PUSH_SUBSTEPS):
            t_mid = (i * PUSH_SUBSTEPS + j + 0.5) * h
            u = force * math.sin(math.pi * t_mid / duration) ** 2
            state = phi @ state + gamma * u
        states[start + i + 1, axis] = state


def _trial_gains(base: FloatArray, k: float | None, d_c: float = 0.0) -> FloatArray:
    """Gains during a held trial: translational stiffness ``k`` and damping ``d_c``."""
    gains: FloatArray = base.copy()
    if k is not None:
        gains[0:3] = k
        gains[6:9] = d_c
    return gains


def _axis_gains(holding: FloatArray, axis: int, k: float) -> FloatArray:
    """The holding gains with ``axis`` at the trial's ``(k, d = 0)``."""
    gains: FloatArray = holding.copy()
    gains[axis] = k
    gains[6 + axis] = 0.0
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
