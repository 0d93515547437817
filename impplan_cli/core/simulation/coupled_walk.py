"""``walk-coupled``: walking with the base frame away from the centre of mass, so that the
task-space inertia couples translation and rotation, simulated with the full 6x6 model.

The torso is a rigid body of mass ``m`` and principal moments ``I_c`` about its centre of
mass, which sits at ``c(t)`` from the base frame (the frame the errors are taken in). With
``[c]x v = c x v`` its inertia there is (kg, kg m, kg m^2)

    Lambda = [[m I, -m [c]x], [m [c]x, I_c - m [c]x^2]],

symmetric positive definite for any ``c`` (its Schur complement is ``I_c``). ``c`` moves
from ``com_offset_m`` to ``com_shift.offset_m`` with a raised cosine over
``com_shift.duration_s`` from ``com_shift.start_s`` (a payload shifting). The error follows

    Lambda(t) x'' + (D + diag(d_intrinsic)) x' + K x = -F_ext(t),

with the controller's per-axis (diagonal) gains ``K``, ``D`` and the walking disturbances
of the other scenarios, sampled exactly with everything held over each step
(:func:`impplan_cli.core.coupled.replay_step.simulate`); an ideal impulse ``J`` changes the
velocity by ``-Lambda^-1 J``. The inertia topic carries ``Lambda`` row-major (36 values: a
profile's ``inertia`` with ``layout: full``).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from impplan_cli.core.dynamics.sampled import DEFAULT_BLOCK
from impplan_cli.core.simulation.plant import ErrorTrajectory, Plant, StepSeries
from impplan_cli.core.simulation.scenarios import (
    Config,
    FloatArray,
    ScenarioData,
    sample_grid,
    walking,
)
from impplan_cli.naming import AXES

N = len(AXES)


def skew(c: ArrayLike) -> FloatArray:
    """``[c]x`` (3, 3): ``skew(c) @ v == cross(c, v)``."""
    x, y, z = (float(v) for v in np.asarray(c, np.float64))
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rigid_body_inertia(mass: float, inertia_com: ArrayLike, offset: ArrayLike) -> FloatArray:
    """The (6, 6) inertia of a rigid body at a frame ``offset`` (m) from its centre of mass.

    Args:
        mass: kg.
        inertia_com: (3,) principal moments about the centre of mass (along the frame's
            axes), or its (3, 3) inertia there, kg m^2.
        offset: (3,) the centre of mass seen from the frame, m.
    """
    i_c = np.asarray(inertia_com, np.float64)
    i_c = np.diag(i_c) if i_c.ndim == 1 else i_c
    s = skew(offset)
    lam = np.empty((N, N))
    lam[:3, :3] = mass * np.eye(3)
    lam[:3, 3:] = -mass * s
    lam[3:, :3] = mass * s
    lam[3:, 3:] = i_c - mass * s @ s
    return lam


def offsets(cfg: Config, n: int, ts: float) -> list[tuple[int, FloatArray]]:
    """``(sample, c)``: the centre of mass's offset from the base frame where it changes, m."""
    body, shift = cfg["body"], cfg["com_shift"]
    c0 = np.asarray(body["com_offset_m"], np.float64)
    c1 = np.asarray(shift["offset_m"], np.float64)
    i1 = round(float(shift["start_s"]) / ts)
    i2 = round((float(shift["start_s"]) + float(shift["duration_s"])) / ts)
    changes: list[tuple[int, FloatArray]] = [(0, c0)]
    if np.array_equal(c0, c1):
        return changes
    for i in range(max(i1, 1), min(i2, n - 1) + 1):
        tau = (i - i1) / max(i2 - i1, 1)
        changes.append((i, c0 + (c1 - c0) * 0.5 * (1.0 - math.cos(math.pi * tau))))
    return changes


def inertia_series(cfg: Config, n: int, ts: float) -> StepSeries:
    """Lambda(t) on the sample grid, row-major (width 36)."""
    body = cfg["body"]
    mass, i_c = float(body["mass_kg"]), body["inertia_com"]
    return StepSeries.from_changes(
        [(i, rigid_body_inertia(mass, i_c, c).ravel()) for i, c in offsets(cfg, n, ts)]
    )


def coupled_errors(
    plant: Plant,
    n: int,
    ts: float,
    *,
    x0: ArrayLike | None = None,
    coordinate: Any = None,
    substeps: int = 1,
    block: int = DEFAULT_BLOCK,
) -> ErrorTrajectory:
    """Simulate ``Lambda x'' + (D + diag(d_intrinsic)) x' + K x = -F_ext`` at ``n`` samples.

    ``plant.m`` holds ``Lambda`` row-major (width 36), ``plant.gains`` the diagonal gains
    (``k`` then ``d``). The arguments are those of
    :func:`~impplan_cli.core.simulation.plant.simulate_errors`; ``coordinate`` and
    ``substeps`` serve obstacles, which this model has none of.
    """
    from impplan_cli.core.coupled.replay_step import simulate

    if plant.obstacles:
        raise ValueError("the coupled model has no obstacles")
    states = np.empty((n, N, 2))
    states[0] = 0.0 if x0 is None else np.asarray(x0, np.float64)
    diag = np.arange(N)
    for b0 in range(0, n - 1, block):
        b1 = min(b0 + block, n - 1)
        lam = plant.m.dense(b0, b1).reshape(-1, N, N)
        gains = plant.gains.dense(b0, b1)
        K = np.zeros_like(lam)
        D = np.zeros_like(lam)
        K[:, diag, diag] = gains[:, :N]
        D[:, diag, diag] = gains[:, N:] + plant.d_intrinsic
        u = -plant.forcing.forces(b0, b1)
        kicks = plant.forcing.kicks(b0, b1)
        hits = np.flatnonzero(np.any(kicks != 0.0, axis=1))
        cuts = [0, *hits.tolist(), b1 - b0]
        for s0, s1 in itertools.pairwise(cuts):
            if s1 <= s0:
                continue
            start = states[b0 + s0].copy()
            if kicks[s0].any():  # an ideal impulse at the step's start
                start[:, 1] -= np.linalg.solve(lam[s0], kicks[s0])
            part = simulate(lam[s0:s1], K[s0:s1], D[s0:s1], u[s0:s1], start, ts)
            states[b0 + s0 + 1 : b0 + s1 + 1] = part[1:]
    return ErrorTrajectory(
        x=np.ascontiguousarray(states[:, :, 0]), xdot=np.ascontiguousarray(states[:, :, 1])
    )


def walk_coupled(cfg: Config) -> ScenarioData:
    """Walking on rough terrain with a base frame offset from the centre of mass."""
    n, _, ts = sample_grid(cfg)
    lam = inertia_series(cfg, n, ts)
    data = walking(cfg, "walk-coupled", inertia=lam, obstacles=(), errors_of=coupled_errors)
    first, last = lam.values[0].reshape(N, N), lam.values[-1].reshape(N, N)
    data.truth["m"] = np.diagonal(first).tolist()
    changes = offsets(cfg, n, ts)
    data.truth["inertia_matrix"] = {
        "layout": "full",
        "start": first.tolist(),
        "end": last.tolist(),
        "com_offset_m": {"start": changes[0][1].tolist(), "end": changes[-1][1].tolist()},
        "shift_s": ([changes[1][0] * ts, changes[-1][0] * ts] if len(changes) > 1 else None),
    }
    return data
