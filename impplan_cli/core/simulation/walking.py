"""The reference motion of a walking torso, and the measured state built on it.

The reference is a smooth, realistic walk: a forward speed along a heading that changes by
constant-rate turns, lateral sway and roll at the stride frequency, vertical bounce and pitch
at twice the stride frequency (a trot has two touchdowns per stride), and optional smooth
changes of speed and height (e.g. lowering into a crawl). Orientation is ``Rz(yaw) Ry(pitch)
Rx(roll)``; the angular velocity is the exact world-frame rate of that rotation.

The measured state is the reference plus the tracking error (plus sensor noise):
``p = p_ref + x[:3]``, ``R = exp(x[3:]) R_ref`` (rotation vector in the world frame),
world velocities ``v = v_ref + xdot[:3]`` and ``w = w_ref + xdot[3:]``, and the twist is
reported in the body frame, ``R^T v`` and ``R^T w`` (REP 105 odometry).

Units: m, rad, s, m/s, rad/s. Quaternions are ``(x, y, z, w)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_GAUSS_NODES = np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)])
_GAUSS_WEIGHTS = np.array([5.0, 8.0, 5.0]) / 9.0


@dataclass(frozen=True)
class Blend:
    """A smooth (raised-cosine) change of a value from ``before`` to ``after``.

    Attributes:
        start_s: Time the change starts, s.
        duration_s: Length of the change, s (0 for a jump).
        before: Value before.
        after: Value after.
    """

    start_s: float
    duration_s: float
    before: float
    after: float

    def value(self, t: FloatArray) -> FloatArray:
        """The value at times ``t`` (s)."""
        return self.before + (self.after - self.before) * self._shape(t)[0]

    def rate(self, t: FloatArray) -> FloatArray:
        """The time derivative at ``t`` (unit per s)."""
        return (self.after - self.before) * self._shape(t)[1]

    def _shape(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        t = np.asarray(t, dtype=np.float64)
        if self.duration_s <= 0.0:
            return (t >= self.start_s).astype(np.float64), np.zeros_like(t)
        tau = np.clip((t - self.start_s) / self.duration_s, 0.0, 1.0)
        inside = (t > self.start_s) & (t < self.start_s + self.duration_s)
        rate = np.where(inside, 0.5 * np.pi / self.duration_s * np.sin(np.pi * tau), 0.0)
        return 0.5 * (1.0 - np.cos(np.pi * tau)), rate


@dataclass(frozen=True)
class Gait:
    """Periodic body motion of the gait, amplitudes in m and rad.

    Attributes:
        frequency_hz: Stride frequency, Hz.
        sway_m: Lateral sway (body y) at the stride frequency.
        bounce_m: Vertical bounce at twice the stride frequency.
        roll_rad: Roll at the stride frequency.
        pitch_rad: Pitch at twice the stride frequency.
        yaw_rad: Yaw wobble at the stride frequency.
    """

    frequency_hz: float = 1.25
    sway_m: float = 0.0
    bounce_m: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class RefSample:
    """The reference at a run of samples: pose and world-frame twist, each row one sample.

    Attributes:
        p: Position, (n, 3) m.
        q: Orientation quaternion (x, y, z, w), (n, 4).
        v: Linear velocity, world frame, (n, 3) m/s.
        w: Angular velocity, world frame, (n, 3) rad/s.
        euler: Roll, pitch, yaw, (n, 3) rad.
    """

    p: FloatArray
    q: FloatArray
    v: FloatArray
    w: FloatArray
    euler: FloatArray


class WalkReference:
    """A walking reference over ``n`` samples of ``ts`` seconds.

    The planar path is integrated once (three-point Gauss-Legendre per step, exact to
    rounding for these smooth speeds and headings); everything else is evaluated in closed
    form for any run of samples with :meth:`sample`.

    Args:
        n: Number of samples.
        ts: Sampling time, s.
        gait: The periodic body motion.
        speed: Forward speed (m/s) as one or more blends applied in sequence.
        height: Base height (m) as blends.
        turns: ``(start_s, duration_s, angle_rad)`` of each constant-rate heading change.
        heading0: Initial heading, rad.
        origin: Initial planar position, m.
    """

    def __init__(
        self,
        n: int,
        ts: float,
        *,
        gait: Gait,
        speed: tuple[Blend, ...],
        height: tuple[Blend, ...],
        turns: tuple[tuple[float, float, float], ...] = (),
        heading0: float = 0.0,
        origin: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.n = n
        self.ts = ts
        self.gait = gait
        self.speed = speed
        self.height = height
        self.turns = turns
        self.heading0 = heading0
        t0 = np.arange(n, dtype=np.float64) * ts
        # Planar path: integral of speed * (cos, sin)(heading) over each step.
        steps = np.zeros((n, 2))
        if n > 1:
            mid = t0[:-1] + 0.5 * ts
            for node, weight in zip(_GAUSS_NODES, _GAUSS_WEIGHTS, strict=True):
                tq = mid + 0.5 * ts * node
                s = self._sum(self.speed, tq)
                psi = self.heading(tq)
                steps[1:, 0] += weight * s * np.cos(psi)
                steps[1:, 1] += weight * s * np.sin(psi)
            steps *= 0.5 * ts
        self._planar = np.cumsum(steps, axis=0) + np.asarray(origin, dtype=np.float64)

    @staticmethod
    def _sum(blends: tuple[Blend, ...], t: FloatArray) -> FloatArray:
        """The value of chained blends: the first blend's ``before`` plus every change."""
        if not blends:
            return np.zeros_like(t)
        out = np.full_like(t, blends[0].before)
        for b in blends:
            out += b.value(t) - b.before
        return out

    @staticmethod
    def _sum_rate(blends: tuple[Blend, ...], t: FloatArray) -> FloatArray:
        out = np.zeros_like(t)
        for b in blends:
            out += b.rate(t)
        return out

    def _turn_table(self) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """Turn starts, durations and angles, sorted, if the turns do not overlap."""
        if not self.turns:
            return None
        table = np.array(sorted(self.turns), dtype=np.float64)
        starts, durs = table[:, 0], table[:, 1]
        if np.any(starts[1:] < starts[:-1] + durs[:-1]):
            return None
        return starts, durs, table[:, 2]

    def heading(self, t: FloatArray) -> FloatArray:
        """Heading at ``t`` (rad): constant-rate turns from ``heading0``."""
        table = self._turn_table()
        if table is None:
            out = np.full_like(t, self.heading0)
            for start, dur, angle in self.turns:
                out += angle * np.clip((t - start) / dur, 0.0, 1.0)
            return out
        starts, durs, angles = table
        knots_t = np.column_stack([starts, starts + durs]).ravel()
        after = self.heading0 + np.cumsum(angles)
        knots_psi = np.column_stack([after - angles, after]).ravel()
        return np.interp(t, knots_t, knots_psi)

    def heading_rate(self, t: FloatArray) -> FloatArray:
        """Heading rate at ``t`` (rad/s)."""
        table = self._turn_table()
        if table is None:
            out = np.zeros_like(t)
            for start, dur, angle in self.turns:
                out += np.where((t >= start) & (t < start + dur), angle / dur, 0.0)
            return out
        starts, durs, angles = table
        i = np.searchsorted(starts, t, side="right") - 1
        j = np.maximum(i, 0)
        inside = (i >= 0) & (t < starts[j] + durs[j])
        return np.where(inside, angles[j] / durs[j], 0.0)

    def sample(self, start: int, stop: int) -> RefSample:
        """The reference at samples ``start`` (inclusive) to ``stop`` (exclusive)."""
        t = np.arange(start, stop, dtype=np.float64) * self.ts
        g = self.gait
        w1 = 2.0 * np.pi * g.frequency_hz
        w2 = 2.0 * w1
        psi = self.heading(t)
        dpsi = self.heading_rate(t)
        speed = self._sum(self.speed, t)
        c, s = np.cos(psi), np.sin(psi)
        sway, dsway = g.sway_m * np.sin(w1 * t), g.sway_m * w1 * np.cos(w1 * t)
        p = np.empty((t.size, 3))
        v = np.empty((t.size, 3))
        planar = self._planar[start:stop]
        p[:, 0] = planar[:, 0] - sway * s
        p[:, 1] = planar[:, 1] + sway * c
        v[:, 0] = speed * c - dsway * s - sway * c * dpsi
        v[:, 1] = speed * s + dsway * c - sway * s * dpsi
        p[:, 2] = self._sum(self.height, t) + g.bounce_m * np.sin(w2 * t)
        v[:, 2] = self._sum_rate(self.height, t) + g.bounce_m * w2 * np.cos(w2 * t)
        roll, droll = g.roll_rad * np.sin(w1 * t), g.roll_rad * w1 * np.cos(w1 * t)
        pitch = g.pitch_rad * np.sin(w2 * t + 0.5 * np.pi)
        dpitch = g.pitch_rad * w2 * np.cos(w2 * t + 0.5 * np.pi)
        yaw = psi + g.yaw_rad * np.sin(w1 * t + 0.25 * np.pi)
        dyaw = dpsi + g.yaw_rad * w1 * np.cos(w1 * t + 0.25 * np.pi)
        euler = np.stack([roll, pitch, yaw], axis=1)
        q = euler_zyx_to_quat(roll, pitch, yaw)
        # w = dyaw z + dpitch Rz(yaw) y + droll Rz(yaw) Ry(pitch) x
        cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
        w = np.empty((t.size, 3))
        w[:, 0] = -dpitch * sy + droll * cy * cp
        w[:, 1] = dpitch * cy + droll * sy * cp
        w[:, 2] = dyaw - droll * sp
        return RefSample(p=p, q=q, v=v, w=w, euler=euler)

    def coordinate(self, axis: int, start: int, stop: int) -> FloatArray:
        """The reference's coordinate along ``axis`` (0-5): position in m or Euler angle in rad."""
        ref = self.sample(start, stop)
        return ref.p[:, axis] if axis < 3 else ref.euler[:, axis - 3]


def euler_zyx_to_quat(roll: FloatArray, pitch: FloatArray, yaw: FloatArray) -> FloatArray:
    """Quaternions (x, y, z, w) of ``Rz(yaw) Ry(pitch) Rx(roll)``, shape (n, 4)."""
    cr, sr = np.cos(0.5 * roll), np.sin(0.5 * roll)
    cp, sp = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    cy, sy = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=1,
    )


def rotvec_to_quat(rotvec: FloatArray) -> FloatArray:
    """Quaternions (x, y, z, w) of rotation vectors (n, 3), exact near zero angle."""
    angle = np.linalg.norm(rotvec, axis=1)
    half = 0.5 * angle
    # sin(half)/angle with its series near 0
    small = angle < 1e-4
    scale = np.empty_like(angle)
    a2 = angle[small] ** 2
    scale[small] = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    big = ~small
    scale[big] = np.sin(half[big]) / angle[big]
    return np.concatenate([rotvec * scale[:, None], np.cos(half)[:, None]], axis=1)


def quat_multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton products ``a * b`` of quaternions (x, y, z, w), shape (n, 4)."""
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=1,
    )


def rotate_inverse(q: FloatArray, v: FloatArray) -> FloatArray:
    """``R(q)^T v`` for unit quaternions (n, 4) and vectors (n, 3): world to body frame."""
    u = -q[:, :3]  # the conjugate's vector part
    w = q[:, 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


@dataclass(frozen=True)
class Measured:
    """The measured state at a run of samples, as an odometry message carries it.

    Attributes:
        p: Position, world frame, (n, 3) m.
        q: Orientation (x, y, z, w), (n, 4).
        v_body: Linear velocity in the body frame, (n, 3) m/s.
        w_body: Angular velocity in the body frame, (n, 3) rad/s.
    """

    p: FloatArray
    q: FloatArray
    v_body: FloatArray
    w_body: FloatArray


def measure(ref: RefSample, x: FloatArray, xdot: FloatArray) -> Measured:
    """The measured state: the reference displaced by the error ``x``, ``xdot`` (n, 6).

    ``x`` and ``xdot`` are in the world frame, with orientation errors as rotation vectors;
    any sensor noise is already added to them.
    """
    q = quat_multiply(rotvec_to_quat(x[:, 3:]), ref.q)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return Measured(
        p=ref.p + x[:, :3],
        q=q,
        v_body=rotate_inverse(q, ref.v + xdot[:, :3]),
        w_body=rotate_inverse(q, ref.w + xdot[:, 3:]),
    )
