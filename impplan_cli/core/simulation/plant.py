"""The torso error as six decoupled mass-spring-dampers, simulated on the log's sample grid.

Per axis ``m(t) x'' + (d(t) + d_intrinsic) x' + k(t) x = -F_ext(t)``, with ``m``, the gains
and the forces held over each sampling step. Away from obstacles the recursion is exact
(:func:`impplan_cli.core.dynamics.sampled.discretize`) and runs block by block. Inside an
obstacle's window the contact switches with the state, so that axis is integrated on a
finer step (``substeps`` per sample), exactly on each sub-step with the contact on or off.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.dynamics.sampled import DEFAULT_BLOCK, discretize, scan_affine
from impplan_cli.core.simulation.disturbances import Forcing, Obstacle
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

Coordinate = Callable[[int, int, int], FloatArray]
"""``coordinate(axis, start, stop)``: the reference's coordinate along ``axis`` at samples."""


@dataclass(frozen=True)
class StepSeries:
    """A piecewise-constant vector signal on the sample grid.

    Attributes:
        index: First sample of each value, (M,), increasing, starting at 0.
        values: The values, (M, width).
    """

    index: IntArray
    values: FloatArray

    def __post_init__(self) -> None:
        if self.index.ndim != 1 or self.index.size == 0 or self.index[0] != 0:
            raise ValueError("a StepSeries needs an increasing index starting at sample 0")
        if np.any(np.diff(self.index) <= 0) or self.values.shape[0] != self.index.size:
            raise ValueError("StepSeries index must increase, one row of values per index")

    @classmethod
    def constant(cls, values: ArrayLike) -> StepSeries:
        """The same ``values`` at every sample."""
        row = np.asarray(values, dtype=np.float64).reshape(1, -1)
        return cls(index=np.zeros(1, dtype=np.int64), values=row)

    @classmethod
    def from_changes(cls, changes: list[tuple[int, ArrayLike]]) -> StepSeries:
        """From ``(sample, values)`` pairs in increasing sample order; a later pair at the
        same sample replaces the earlier one."""
        merged: dict[int, FloatArray] = {}
        for index, values in changes:
            merged[int(index)] = np.asarray(values, dtype=np.float64)
        keys = sorted(merged)
        return cls(
            index=np.asarray(keys, dtype=np.int64),
            values=np.stack([merged[k] for k in keys]),
        )

    @property
    def width(self) -> int:
        """Number of values per sample."""
        return int(self.values.shape[1])

    def dense(self, start: int, stop: int) -> FloatArray:
        """The values at samples ``start`` to ``stop`` (exclusive), (stop-start, width)."""
        rows = np.searchsorted(self.index, np.arange(start, stop), side="right") - 1
        return self.values[rows]

    def at(self, sample: int) -> FloatArray:
        """The values at one sample."""
        row: FloatArray = self.dense(sample, sample + 1)[0]
        return row


@dataclass(frozen=True)
class Plant:
    """The six axes' parameters and disturbances.

    Attributes:
        m: Task-space inertia diagonal, width 6, kg (kg m^2).
        gains: Controller gains, width 12: ``k`` for the six axes, then ``d``.
        d_intrinsic: The robot's intrinsic damping, (6,) N s/m (N m s/rad).
        forcing: Force pulses and impulses.
        obstacles: Obstacle contacts (at most one at a time per axis).
    """

    m: StepSeries
    gains: StepSeries
    d_intrinsic: FloatArray
    forcing: Forcing = field(default_factory=Forcing)
    obstacles: tuple[Obstacle, ...] = ()


@dataclass(frozen=True)
class ContactTrace:
    """What an obstacle did: its contact force at each sample of its window.

    Attributes:
        obstacle: The obstacle.
        force: ``F_ext`` from the obstacle at samples ``obstacle.start`` to ``stop``, N (N m).
        penetration: How far the error was beyond the surface, m (rad), same samples.
    """

    obstacle: Obstacle
    force: FloatArray
    penetration: FloatArray


@dataclass(frozen=True)
class ErrorTrajectory:
    """The noise-free tracking error at every sample.

    Attributes:
        x: Position/orientation error, (n, 6) m / rad.
        xdot: Its rate, (n, 6) m/s / rad/s.
        contacts: One trace per obstacle.
    """

    x: FloatArray
    xdot: FloatArray
    contacts: tuple[ContactTrace, ...] = ()


def _step_maps(
    plant: Plant, start: int, stop: int, ts: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Transition matrices (B, 6, 2, 2) and offsets (B, 6, 2) of steps ``start`` to ``stop``,
    and the per-step masses (B, 6)."""
    m = plant.m.dense(start, stop)
    gains = plant.gains.dense(start, stop)
    k, c = gains[:, :6], gains[:, 6:] + plant.d_intrinsic
    params = np.concatenate([m, c, k], axis=1)
    # Discretise each run of equal parameters once.
    new = np.ones(params.shape[0], dtype=bool)
    new[1:] = np.any(params[1:] != params[:-1], axis=1)
    first = np.flatnonzero(new)
    run = np.cumsum(new) - 1
    phi_u, gamma_u = discretize(m[first], c[first], k[first], ts)
    phi, gamma = phi_u[run], gamma_u[run]
    u = -plant.forcing.forces(start, stop)
    dv = -plant.forcing.kicks(start, stop) / m
    offset = gamma * u[..., None] + phi[..., :, 1] * dv[..., None]
    return phi, offset, m


def simulate_errors(
    plant: Plant,
    n: int,
    ts: float,
    *,
    x0: ArrayLike | None = None,
    coordinate: Coordinate | None = None,
    substeps: int = 10,
    block: int = DEFAULT_BLOCK,
) -> ErrorTrajectory:
    """Simulate the error of every axis at ``n`` samples ``ts`` apart.

    Args:
        plant: Parameters and disturbances.
        n: Number of samples.
        ts: Sampling time, s.
        x0: Initial ``(x, xdot)`` per axis, (6, 2); zero when None.
        coordinate: The reference's coordinate along an axis (needed for obstacles).
        substeps: Sub-steps per sample inside obstacle windows.
        block: Samples per block of per-step maps (working memory).

    Returns:
        The error at samples ``0 .. n-1``; sample ``i`` is at ``i * ts`` seconds.
    """
    nax = len(AXES)
    states = np.empty((n, nax, 2))
    states[0] = 0.0 if x0 is None else np.asarray(x0, dtype=np.float64)
    bounds = {0, max(n - 1, 0)}
    for ob in plant.obstacles:
        bounds.update(min(max(v, 0), max(n - 1, 0)) for v in (ob.start, ob.stop))
    edges = sorted(bounds)
    traces: dict[int, list[tuple[int, FloatArray, FloatArray]]] = {}
    for seg_start, seg_stop in itertools.pairwise(edges):
        for b0 in range(seg_start, seg_stop, block):
            b1 = min(b0 + block, seg_stop)
            phi, offset, _ = _step_maps(plant, b0, b1, ts)
            states[b0 : b1 + 1] = scan_affine(phi, offset, states[b0])
        for index, ob in enumerate(plant.obstacles):
            if ob.start <= seg_start and seg_stop <= ob.stop and seg_stop > seg_start:
                if coordinate is None:
                    raise ValueError("obstacles need the reference coordinate")
                force, pen = _contact_axis(
                    plant, ob, seg_start, seg_stop, ts, substeps, states, coordinate
                )
                traces.setdefault(index, []).append((seg_start, force, pen))
    contacts = []
    for index, ob in enumerate(plant.obstacles):
        parts = traces.get(index, [])
        force = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0)
        pen = np.concatenate([p[2] for p in parts]) if parts else np.zeros(0)
        contacts.append(ContactTrace(obstacle=ob, force=force, penetration=pen))
    return ErrorTrajectory(
        x=np.ascontiguousarray(states[:, :, 0]),
        xdot=np.ascontiguousarray(states[:, :, 1]),
        contacts=tuple(contacts),
    )


def _contact_axis(
    plant: Plant,
    ob: Obstacle,
    start: int,
    stop: int,
    ts: float,
    substeps: int,
    states: FloatArray,
    coordinate: Coordinate,
) -> tuple[FloatArray, FloatArray]:
    """Re-integrate ``ob.axis`` over steps ``start`` to ``stop`` with the contact.

    Overwrites ``states[start+1 : stop+1, axis]`` and returns the obstacle's force and the
    penetration at samples ``start+1 .. stop``.
    """
    a = ob.axis
    others = [o for o in plant.obstacles if o.axis == a and o is not ob]
    if any(o.start < stop and o.stop > start for o in others):
        raise ValueError(f"obstacles overlap in time on axis {AXES[a]}")
    h = ts / substeps
    m = plant.m.dense(start, stop)[:, a]
    gains = plant.gains.dense(start, stop)
    k = gains[:, a]
    c = gains[:, 6 + a] + plant.d_intrinsic[a]
    phi_off, gam_off = discretize(m, c, k, h)
    phi_on, gam_on = discretize(m, c, k + ob.stiffness, h)
    f_ext = plant.forcing.forces(start, stop)[:, a]
    dv = -plant.forcing.kicks(start, stop)[:, a] / m
    # The gap over the whole window, so that the approach ramp starts at the window's start.
    gap = ob.gap(coordinate(a, ob.start, stop + 1))[start - ob.start :]
    ko, side = ob.stiffness, ob.side
    x, v = (float(s) for s in states[start, a])
    po, go, pn, gn = phi_off.tolist(), gam_off.tolist(), phi_on.tolist(), gam_on.tolist()
    fl, dvl, gl = f_ext.tolist(), dv.tolist(), gap.tolist()
    out = np.empty((stop - start, 2))
    force = np.empty(stop - start)
    pen = np.empty(stop - start)
    for i in range(stop - start):
        v += dvl[i]
        g0, g1 = gl[i], gl[i + 1]
        for j in range(substeps):
            g = g0 + (g1 - g0) * (j / substeps)
            if side * (x - g) > 0.0:
                (p00, p01), (p10, p11) = pn[i]
                g_x, g_v = gn[i]
                u = -fl[i] + ko * g
            else:
                (p00, p01), (p10, p11) = po[i]
                g_x, g_v = go[i]
                u = -fl[i]
            x, v = p00 * x + p01 * v + g_x * u, p10 * x + p11 * v + g_v * u
        out[i] = x, v
        depth = max(side * (x - g1), 0.0)
        pen[i] = depth
        force[i] = ko * side * depth
    states[start + 1 : stop + 1, a] = out
    return force, pen
