"""Put measured and reference signals on one time base.

The time base is the measured pose's own stamps inside the overlap of all
streams (and the requested window); where samples share a stamp, the last of
them. Reference positions and twists are interpolated linearly onto it and
orientations by slerp. A gap in any stream longer than ``gap_factor`` times its
median sample period is reported, and the samples that fall inside it are marked
invalid rather than bridged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.geometry import rotations
from impplan_cli.signals.series import StampedPoses, StampedTwists

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

GAP_FACTOR = 5.0
"""A gap is longer than this many median sample periods."""


@dataclass(frozen=True)
class Gap:
    """A gap in one stream: from ``t0`` to ``t1`` (s from the log start)."""

    signal: str
    t0: float
    t1: float

    @property
    def duration(self) -> float:
        """Length of the gap, s."""
        return self.t1 - self.t0


@dataclass(frozen=True)
class Aligned:
    """Measured and reference states on one time base (all world frame).

    Attributes:
        t: (N,) s from the log start.
        p_meas, p_ref: (N, 3) positions, m.
        q_meas, q_ref: (N, 4) orientations (x, y, z, w): as recorded (not necessarily of unit
            norm) where the stream is sampled on the time base's ticks, else slerped (unit).
        v_meas, v_ref: (N, 3) linear velocities, m/s.
        w_meas, w_ref: (N, 3) angular velocities, rad/s.
        valid: (N,) False inside a gap of any stream.
        gaps: Gaps found in the streams.
        derived: Signals obtained by differentiating a pose (``measured.twist``, ...).
        repeated: Per stream, the samples inside the overlap that share their stamp with
            the next sample and differ from it (the last of each run of a stamp is used);
            streams with none are left out.
    """

    t: FloatArray
    p_meas: FloatArray
    q_meas: FloatArray
    p_ref: FloatArray
    q_ref: FloatArray
    v_meas: FloatArray
    w_meas: FloatArray
    v_ref: FloatArray
    w_ref: FloatArray
    valid: BoolArray
    gaps: tuple[Gap, ...]
    derived: tuple[str, ...]
    repeated: dict[str, int] = field(default_factory=dict)


def conflicting_repeats(t: FloatArray, values: tuple[FloatArray, ...], lo: float, hi: float) -> int:
    """Samples with stamps in ``[lo, hi]`` that share their stamp with the next sample and whose
    values (rows of each array of ``values``) differ from it: what using the last one hides."""
    same = np.flatnonzero(t[1:] == t[:-1])
    if len(same) == 0:
        return 0
    same = same[(t[same] >= lo) & (t[same] <= hi)]
    differ = np.zeros(len(same), dtype=bool)
    for v in values:
        differ |= np.any(v[same] != v[same + 1], axis=1)
    return int(np.count_nonzero(differ))


def seconds(t_ns: NDArray[np.int64], t0_ns: int) -> FloatArray:
    """Integer nanoseconds to float seconds since ``t0_ns`` (difference taken in integers)."""
    delta = np.asarray(t_ns, dtype=np.int64) - np.int64(t0_ns)
    out: FloatArray = delta.astype(np.float64)
    out /= 1e9  # in place: the same numbers as ``delta / 1e9``, one array fewer
    return out


def find_gaps(name: str, t: FloatArray, *, gap_factor: float = GAP_FACTOR) -> list[Gap]:
    """Intervals between consecutive samples longer than ``gap_factor`` median periods."""
    if len(t) < 3:
        return []
    dt = np.diff(t)
    steps = dt[dt > 0]  # samples sharing a stamp are not a sample period
    if len(steps) == 0:
        return []
    limit = gap_factor * _median(steps)
    idx = np.flatnonzero(dt > limit)
    return [Gap(name, float(t[i]), float(t[i + 1])) for i in idx]


def _median(values: FloatArray) -> float:
    """``numpy.median`` of a non-empty 1-D array without NaN, which it reorders (in place:
    ``numpy.median`` would partition a copy)."""
    k = len(values) // 2
    ranks = [k] if len(values) % 2 else [k - 1, k]
    values.partition(ranks)
    return float(np.mean(values[ranks]))  # the middle value, or the mean of the middle two


def _inside(t: FloatArray, gaps: list[Gap]) -> BoolArray:
    mask = np.zeros(len(t), dtype=bool)
    for gap in gaps:
        mask |= (t > gap.t0) & (t < gap.t1)
    return mask


def _near(t: FloatArray, gaps: list[Gap]) -> BoolArray:
    """Samples at either edge of a gap (their central differences span it)."""
    mask = np.zeros(len(t), dtype=bool)
    for gap in gaps:
        mask |= (t >= gap.t0) & (t <= gap.t1)
    return mask


class _Resampler:
    """Linear interpolation and slerp from one stream's times onto ``t`` (intervals found once)."""

    def __init__(self, t_src: FloatArray, t: FloatArray) -> None:
        t_src = np.ascontiguousarray(t_src, dtype=np.float64)
        # Samples that share a stamp: the last one counts (the stamps never go backwards).
        self.keep: NDArray[np.bool_] | None = None
        if len(t_src) > 1 and np.any(t_src[1:] == t_src[:-1]):
            self.keep = np.append(t_src[1:] != t_src[:-1], True)
            t_src = t_src[self.keep]
        self.t_src = t_src
        self.t = np.ascontiguousarray(t, dtype=np.float64)
        # Streams stamped at the same ticks as the time base (common: state and reference
        # published together) need no interpolation: their rows are taken as they are.
        self.offset = same_times_offset(self.t_src, self.t)
        self.idx = (
            rotations.intervals(self.t_src, self.t) if self.offset is None else np.zeros(0, np.intp)
        )

    def kept(self, values: FloatArray) -> FloatArray:
        """The rows of ``values`` (at the stream's times) that are used."""
        return values if self.keep is None else values[self.keep]

    def rows(self, values: FloatArray, *, kept: bool = False) -> FloatArray:
        """(M, K) values at the stream's times -> (N, K) at ``t`` (``numpy.interp`` per column)."""
        v = np.asarray(values if kept else self.kept(values), dtype=np.float64)
        if self.offset is not None:
            return v[self.offset : self.offset + len(self.t)]
        if len(self.t_src) == 1:
            return np.repeat(v[:1], len(self.t), axis=0)
        from impplan_cli.core.dynamics import kernels  # compiled: only where the times differ

        out = np.empty((len(self.t), v.shape[1]))
        kernels.interp_rows_into(self.t_src, v, self.t, self.idx, out)
        return out

    def slerp(self, quat: FloatArray) -> FloatArray:
        if self.offset is not None:  # as recorded (every consumer normalises)
            q = np.asarray(self.kept(quat), dtype=np.float64)
            return q[self.offset : self.offset + len(self.t)]
        return rotations.slerp_at(self.t_src, self.kept(quat), self.t, self.idx)


def same_times_offset(t_src: FloatArray, t: FloatArray) -> int | None:
    """``j`` such that ``t_src[j : j + len(t)]`` equals ``t`` exactly, or None."""
    if len(t) == 0 or len(t_src) < len(t):
        return None
    j = int(np.searchsorted(t_src, t[0]))
    if j + len(t) <= len(t_src) and np.array_equal(t_src[j : j + len(t)], t):
        return j
    return None


def align(
    t0_ns: int,
    meas_pose: StampedPoses,
    ref_pose: StampedPoses,
    meas_twist: StampedTwists | None,
    ref_twist: StampedTwists | None,
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    gap_factor: float = GAP_FACTOR,
) -> Aligned:
    """Align the four streams onto the measured pose's stamps within the window.

    Body-frame twists are rotated into the world frame by their own pose's
    orientation (measured or reference). Missing twists are obtained by
    differentiating the pose (central differences) and listed in ``derived``.
    The result may be empty; the caller reports that.
    """
    tm = seconds(meas_pose.t_ns, t0_ns)
    tr = seconds(ref_pose.t_ns, t0_ns)
    streams: dict[str, FloatArray] = {"measured.pose": tm, "reference.pose": tr}
    if meas_twist is not None:
        streams["measured.twist"] = seconds(meas_twist.t_ns, t0_ns)
    if ref_twist is not None:
        streams["reference.twist"] = seconds(ref_twist.t_ns, t0_ns)
    lo = max(float(s[0]) for s in streams.values())
    hi = min(float(s[-1]) for s in streams.values())
    if start_s is not None:
        lo = max(lo, start_s)
    if end_s is not None:
        hi = min(hi, end_s)
    # The stamps never go backwards: the window is one run of samples (views, no copies).
    keep = slice(int(np.searchsorted(tm, lo, "left")), int(np.searchsorted(tm, hi, "right")))
    t = tm[keep]
    last: BoolArray | None = None  # samples that share a stamp count once: the last of them
    if len(t) > 1 and np.any(t[1:] == t[:-1]):
        last = np.append(t[1:] != t[:-1], True)
        t = t[last]
    gaps: list[Gap] = []
    invalid = np.zeros(len(t), dtype=bool)
    for name, ts in streams.items():
        found = find_gaps(name, ts, gap_factor=gap_factor)
        gaps.extend(g for g in found if g.t1 >= lo and g.t0 <= hi)
        invalid |= _inside(t, found)

    p_meas = meas_pose.position[keep]
    q_meas = meas_pose.quat[keep]
    if last is not None:
        p_meas, q_meas = p_meas[last], q_meas[last]
    at_ref = _Resampler(tr, t)
    p_ref = at_ref.rows(ref_pose.position)
    q_ref = at_ref.slerp(ref_pose.quat) if len(t) else np.zeros((0, 4))
    derived: list[str] = []

    def velocities(
        twist: StampedTwists | None,
        name: str,
        pose: StampedPoses,
        t_pose: FloatArray,
        q_here: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        nonlocal invalid
        if twist is None:
            derived.append(name)
            at_pose = _Resampler(t_pose, t)
            ts = at_pose.t_src
            v = rotations.linear_velocity(ts, at_pose.kept(pose.position))
            w = rotations.angular_velocity_world(ts, at_pose.kept(pose.quat))
            invalid |= _near(t, find_gaps(name, t_pose, gap_factor=gap_factor))
            return at_pose.rows(v, kept=True), at_pose.rows(w, kept=True)
        at_twist = _Resampler(seconds(twist.t_ns, t0_ns), t)
        v, w = at_twist.rows(twist.linear), at_twist.rows(twist.angular)
        if twist.frame == "body" and len(t):
            v, w = rotations.to_world(q_here, v), rotations.to_world(q_here, w)
        return v, w

    v_meas, w_meas = velocities(meas_twist, "measured.twist", meas_pose, tm, q_meas)
    v_ref, w_ref = velocities(ref_twist, "reference.twist", ref_pose, tr, q_ref)
    values = {
        "measured.pose": (meas_pose.position, meas_pose.quat),
        "reference.pose": (ref_pose.position, ref_pose.quat),
    }
    for name, twist in (("measured.twist", meas_twist), ("reference.twist", ref_twist)):
        if twist is not None:
            values[name] = (twist.linear, twist.angular)
    repeated = {
        name: n
        for name, ts in streams.items()
        if (n := conflicting_repeats(ts, values[name], lo, hi))
    }
    return Aligned(
        t=t,
        p_meas=p_meas,
        q_meas=q_meas,
        p_ref=p_ref,
        q_ref=q_ref,
        v_meas=v_meas,
        w_meas=w_meas,
        v_ref=v_ref,
        w_ref=w_ref,
        valid=~invalid,
        gaps=tuple(gaps),
        derived=tuple(derived),
        repeated=repeated,
    )
