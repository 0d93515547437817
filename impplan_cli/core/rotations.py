"""Orientation helpers on arrays of quaternions (x, y, z, w), built on scipy's ``Rotation``."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

FloatArray = NDArray[np.float64]


def as_rotation(quat: FloatArray) -> Rotation:
    """Rotations from (N, 4) quaternions in (x, y, z, w) order; normalised by scipy."""
    return Rotation.from_quat(np.asarray(quat, dtype=np.float64))


def orientation_error(q_meas: FloatArray, q_ref: FloatArray) -> FloatArray:
    """Rotation vector of ``R_meas R_ref^T`` (rad), expressed in the world frame, (N, 3)."""
    return np.asarray((as_rotation(q_meas) * as_rotation(q_ref).inv()).as_rotvec())


def to_world(quat: FloatArray, body: FloatArray) -> FloatArray:
    """Rotate body-frame vectors (N, 3) into the world frame by orientations ``quat`` (N, 4)."""
    return np.asarray(as_rotation(quat).apply(body))


def to_body(quat: FloatArray, world: FloatArray) -> FloatArray:
    """Rotate world-frame vectors (N, 3) into the body frame of orientations ``quat``."""
    return np.asarray(as_rotation(quat).apply(world, inverse=True))


def heading_only(quat: FloatArray) -> FloatArray:
    """The yaw part of each orientation, as quaternions (the heading frame, z up)."""
    forward = as_rotation(quat).apply([1.0, 0.0, 0.0])
    yaw = np.arctan2(forward[:, 1], forward[:, 0])
    return np.asarray(Rotation.from_euler("Z", yaw[:, None]).as_quat())


def slerp(t_src: FloatArray, quat: FloatArray, t_dst: FloatArray) -> FloatArray:
    """Spherical linear interpolation of orientations sampled at ``t_src`` onto ``t_dst``.

    ``t_src`` must be strictly increasing and ``t_dst`` inside its range. At
    ``t_dst`` equal to a sample time the sample itself is returned.
    """
    quat = np.asarray(quat, dtype=np.float64)
    if len(t_src) == 1:
        return np.repeat(quat[:1], len(t_dst), axis=0)
    out = np.asarray(Slerp(t_src, as_rotation(quat))(t_dst).as_quat())
    idx = np.searchsorted(t_src, t_dst)
    idx = np.clip(idx, 0, len(t_src) - 1)
    exact = t_src[idx] == t_dst
    out[exact] = quat[idx[exact]] / np.linalg.norm(quat[idx[exact]], axis=1, keepdims=True)
    return out


def angular_velocity_world(t: FloatArray, quat: FloatArray) -> FloatArray:
    """World-frame angular velocity (rad/s) of an orientation series, by central differences.

    ``w_k = rotvec(R_{k+1} R_{k-1}^T) / (t_{k+1} - t_{k-1})``, one-sided at the ends.
    """
    rot = as_rotation(quat)
    n = len(t)
    if n < 2:
        return np.zeros((n, 3))
    hi = np.minimum(np.arange(n) + 1, n - 1)
    lo = np.maximum(np.arange(n) - 1, 0)
    delta = (rot[hi] * rot[lo].inv()).as_rotvec()
    return np.asarray(delta / (t[hi] - t[lo])[:, None])


def linear_velocity(t: FloatArray, pos: FloatArray) -> FloatArray:
    """Velocity (m/s) of positions (N, 3), by central differences (one-sided at the ends)."""
    if len(t) < 2:
        return np.zeros_like(pos)
    return np.asarray(np.gradient(pos, t, axis=0))
