"""External disturbances on the torso: force pulses, impulses and obstacle contacts.

All disturbances live on the sample grid of the log (step ``i`` spans samples ``i`` to
``i + 1``) so that the zero-order-hold discretisation integrates them exactly:

- a :class:`Forcing` is a set of rectangular force pulses (touchdown pushes of a finite
  length, step forces such as the paper's 170 N) and ideal impulses (velocity jumps);
- an :class:`Obstacle` is a stiff one-sided spring along one axis, active over a time window;
  it depends on the state and is integrated on a finer step by
  :mod:`impplan_cli.core.simulation.plant`.

Forces are the model's ``F_ext`` in ``m x'' + d x' + k x = -F_ext`` (N, or N m on rotational
axes); impulses are in N s (N m s).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _empty_int() -> IntArray:
    return np.zeros(0, dtype=np.int64)


def _empty_rows() -> FloatArray:
    return np.zeros((0, len(AXES)))


@dataclass(frozen=True)
class Forcing:
    """Force pulses and impulses on the six axes.

    Attributes:
        start: First step of each pulse, (P,).
        length: Steps of each pulse, (P,), positive.
        force: ``F_ext`` of each pulse, (P, 6) N / N m.
        kick_index: Sample at which each ideal impulse acts, (Q,).
        kick: Impulse of each, (Q, 6) N s / N m s; it changes the velocity by ``-kick / m``.
    """

    start: IntArray = field(default_factory=_empty_int)
    length: IntArray = field(default_factory=_empty_int)
    force: FloatArray = field(default_factory=_empty_rows)
    kick_index: IntArray = field(default_factory=_empty_int)
    kick: FloatArray = field(default_factory=_empty_rows)

    def __add__(self, other: Forcing) -> Forcing:
        return Forcing(
            start=np.concatenate([self.start, other.start]),
            length=np.concatenate([self.length, other.length]),
            force=np.concatenate([self.force, other.force]),
            kick_index=np.concatenate([self.kick_index, other.kick_index]),
            kick=np.concatenate([self.kick, other.kick]),
        )

    def shifted(self, steps: int) -> Forcing:
        """The same disturbances ``steps`` samples later."""
        return Forcing(
            start=self.start + steps,
            length=self.length,
            force=self.force,
            kick_index=self.kick_index + steps,
            kick=self.kick,
        )

    def forces(self, start: int, stop: int) -> FloatArray:
        """``F_ext`` held over steps ``start`` to ``stop`` (exclusive), shape (stop-start, 6)."""
        n = stop - start
        diff = np.zeros((n + 1, len(AXES)))
        end = self.start + self.length
        hit = (self.start < stop) & (end > start)
        if np.any(hit):
            lo = np.maximum(self.start[hit], start) - start
            hi = np.minimum(end[hit], stop) - start
            np.add.at(diff, lo, self.force[hit])
            np.add.at(diff, hi, -self.force[hit])
        return np.cumsum(diff[:-1], axis=0)

    def kicks(self, start: int, stop: int) -> FloatArray:
        """Impulses acting at samples ``start`` to ``stop`` (exclusive), shape (stop-start, 6)."""
        out = np.zeros((stop - start, len(AXES)))
        hit = (self.kick_index >= start) & (self.kick_index < stop)
        if np.any(hit):
            np.add.at(out, self.kick_index[hit] - start, self.kick[hit])
        return out


def pulse(start: int, length: int, force: FloatArray) -> Forcing:
    """One rectangular pulse of ``force`` (6,) over ``length`` steps from step ``start``."""
    return Forcing(
        start=np.array([start], dtype=np.int64),
        length=np.array([length], dtype=np.int64),
        force=np.asarray(force, dtype=np.float64).reshape(1, len(AXES)),
    )


def trot_touchdowns(
    n: int,
    ts: float,
    *,
    frequency_hz: float,
    impulse: FloatArray,
    pattern: FloatArray,
    duration_s: float,
    rng: np.random.Generator,
    start_s: float = 0.0,
) -> Forcing:
    """Pushes at the touchdowns of a trot on rough terrain.

    A trot lands a diagonal leg pair twice per stride, at ``(j + 1/2) / (2 f)`` seconds.
    Each touchdown pushes every axis with an impulse ``impulse * (pattern * s + (1 - pattern)
    * xi)``, where ``s`` alternates in sign with the pair and ``xi`` is uniform in [-1, 1]
    (the terrain's randomness).

    Args:
        n: Samples in the log.
        ts: Sampling time, s.
        frequency_hz: Stride frequency, Hz.
        impulse: Largest impulse per axis, (6,) N s / N m s.
        pattern: Share of the impulse that follows the gait's alternation, (6,) in [0, 1].
        duration_s: Length of each push, s; 0 for ideal impulses (velocity jumps).
        rng: The random generator (seeded by the caller).
        start_s: Time of the first stride, s.

    Returns:
        The pushes (pulses of at least one step, or kicks for ``duration_s == 0``).
    """
    impulse = np.asarray(impulse, dtype=np.float64)
    pattern = np.asarray(pattern, dtype=np.float64)
    period = 0.5 / frequency_hz
    count = max(int(np.ceil((n * ts - start_s) / period)) + 1, 0)
    times = start_s + (np.arange(count) + 0.5) * period
    sign = np.where(np.arange(count) % 2 == 0, 1.0, -1.0)[:, None]
    xi = rng.uniform(-1.0, 1.0, size=(count, len(AXES)))
    amplitude = impulse * (pattern * sign + (1.0 - pattern) * xi)
    index = np.round(times / ts).astype(np.int64)
    keep = index < n - 1
    index, amplitude = index[keep], amplitude[keep]
    if duration_s <= 0.0:
        return Forcing(kick_index=index, kick=amplitude)
    length = max(1, round(duration_s / ts))
    return Forcing(
        start=index,
        length=np.full(index.size, length, dtype=np.int64),
        force=amplitude / (length * ts),
    )


@dataclass(frozen=True)
class Obstacle:
    """An unseen obstacle: a stiff one-sided spring along one axis over a time window.

    The obstacle's surface is at ``surface`` in the reference's coordinate along the axis
    (position in m for x y z; the reference's Euler angle in rad for roll pitch yaw). In
    error coordinates the surface is at ``g(t) = surface - r(t)`` (after the approach ramp,
    see ``ramp``); while the error is beyond
    it (``side * (x - g) > 0``) the obstacle pushes back with ``F_ext = stiffness * (x - g)``.

    Attributes:
        axis: Axis index, 0-5.
        start: First sample of the window.
        stop: Sample the window ends (exclusive).
        stiffness: Contact stiffness, N/m (N m/rad).
        surface: Surface position, m (rad).
        side: +1 if the obstacle is on the positive side of the axis, -1 if negative.
        ramp: Samples over which the surface comes from the reference's coordinate at
            ``start`` to ``surface`` (the robot walking into the obstacle); 0 for at once.
    """

    axis: int
    start: int
    stop: int
    stiffness: float
    surface: float
    side: float = 1.0
    ramp: int = 0

    def gap(self, coordinate: FloatArray) -> FloatArray:
        """The surface in error coordinates, ``g = surface(t) - r(t)``, at samples ``start``
        onwards, given the reference's coordinate ``r`` at those samples."""
        r = np.asarray(coordinate, dtype=np.float64)
        if self.ramp <= 0:
            return self.surface - r
        tau = np.clip(np.arange(r.size) / self.ramp, 0.0, 1.0)
        surface = r[0] + (self.surface - r[0]) * 0.5 * (1.0 - np.cos(np.pi * tau))
        out: FloatArray = surface - r
        return out

    def shifted(self, steps: int) -> Obstacle:
        """The same obstacle ``steps`` samples later."""
        return Obstacle(
            axis=self.axis,
            start=self.start + steps,
            stop=self.stop + steps,
            stiffness=self.stiffness,
            surface=self.surface,
            side=self.side,
            ramp=self.ramp,
        )
