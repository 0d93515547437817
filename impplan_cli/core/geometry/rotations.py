"""Orientation helpers on arrays of quaternions (x, y, z, w).

The conventions are scipy's ``Rotation`` (scalar-last Hamilton quaternions, normalised on
input, rotation vectors on the principal branch); the per-sample work runs in the compiled
loops of :mod:`impplan_cli.core.geometry.quaternions`, which agree with scipy to rounding (tested).
The orientation error, which every tracking-error computation needs, is numpy in blocks of
rows instead, with the same formulas: ``impplan errors`` then does not import numba at all,
which saves about 0.9 s of start-up (importing it and loading the first compiled loop).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.geometry import SMALL_ANGLE

FloatArray = NDArray[np.float64]


_BLOCK = 1 << 14
"""Rows per block of the numpy loops: the temporaries stay in cache."""


def _quats(quat: FloatArray) -> FloatArray:
    """(N, 4) float64 quaternions, checked: finite and of non-zero norm."""
    q = np.asarray(quat, dtype=np.float64)  # the loops take strided views
    if q.ndim != 2 or q.shape[1] != 4:
        raise ValueError(f"quaternions must be (N, 4); got shape {q.shape}")
    if unusable_row(q) is not None:
        raise ValueError("found a quaternion of zero or non-finite norm")
    return q


def unusable_row(quat: FloatArray) -> int | None:
    """The first row of the (N, 4) quaternions whose squared norm is zero, overflows or is
    NaN (no rotation can be made of it), or None."""
    bad = unusable_rows(quat)
    return int(np.argmax(bad)) if bad.any() else None


def unusable_rows(quat: FloatArray) -> NDArray[np.bool_]:
    """(N,) True where the squared norm of the (N, 4) quaternions is zero, overflows or is NaN."""
    with np.errstate(over="ignore", invalid="ignore"):
        norm2 = np.einsum("ij,ij->i", quat, quat)
    bad: NDArray[np.bool_] = ~((norm2 > 0.0) & (norm2 < np.inf))
    return bad


def _vectors(v: FloatArray, n: int) -> FloatArray:
    out = np.asarray(v, dtype=np.float64)
    if out.shape != (n, 3):
        raise ValueError(f"vectors must be ({n}, 3); got shape {out.shape}")
    return out


def normalized(quat: FloatArray) -> FloatArray:
    """Unit quaternions (N, 4), normalised exactly as the interpolation loops normalise."""
    q = _quats(quat)
    out = np.empty(q.shape)
    from impplan_cli.core.geometry import quaternions as qk

    qk.normalize_into(q, out)
    return out


def orientation_error(
    q_meas: FloatArray, q_ref: FloatArray, *, out: FloatArray | None = None
) -> FloatArray:
    """Rotation vector of ``R_meas R_ref^T`` (rad), expressed in the world frame, (N, 3).

    ``out``: an (N, 3) array (or view) to write the result into.
    """
    a, b = _quats(q_meas), _quats(q_ref)
    if a.shape != b.shape:
        raise ValueError(f"quaternion arrays differ in shape: {a.shape} and {b.shape}")
    if out is None:
        out = np.empty((len(a), 3))
    elif out.shape != (len(a), 3):
        raise ValueError(f"out must be ({len(a)}, 3); got shape {out.shape}")
    _relative_log(a, b, out)
    return out


def _relative_log(qa: FloatArray, qb: FloatArray, out: FloatArray) -> None:
    """``out[i]`` = rotation vector of ``R(qa[i]) R(qb[i])^T``: normalise both, take
    ``qa qb*`` with ``w >= 0``, and its log (``quaternions.relative_log_into``'s formulas)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        for s in range(0, len(qa), _BLOCK):
            e = min(s + _BLOCK, len(qa))
            ax, ay, az, aw = (qa[s:e, j] for j in range(4))
            bx, by, bz, bw = (qb[s:e, j] for j in range(4))
            sa = 1.0 / np.sqrt(ax * ax + ay * ay + az * az + aw * aw)
            sb = 1.0 / np.sqrt(bx * bx + by * by + bz * bz + bw * bw)
            ax, ay, az, aw = ax * sa, ay * sa, az * sa, aw * sa
            bx, by, bz, bw = -(bx * sb), -(by * sb), -(bz * sb), bw * sb  # the conjugate
            px = aw * bx + bw * ax + ay * bz - az * by
            py = aw * by + bw * ay + az * bx - ax * bz
            pz = aw * bz + bw * az + ax * by - ay * bx
            pw = aw * bw - ax * bx - ay * by - az * bz
            sign = np.where(pw < 0.0, -1.0, 1.0)  # the canonical quaternion, w >= 0
            px, py, pz, pw = px * sign, py * sign, pz * sign, pw * sign
            angle = 2.0 * np.arctan2(np.sqrt(px * px + py * py + pz * pz), pw)
            a2 = angle * angle
            series = 2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0
            scale = np.where(angle <= SMALL_ANGLE, series, angle / np.sin(0.5 * angle))
            out[s:e, 0] = scale * px
            out[s:e, 1] = scale * py
            out[s:e, 2] = scale * pz


def to_world(quat: FloatArray, body: FloatArray) -> FloatArray:
    """Rotate body-frame vectors (N, 3) into the world frame by orientations ``quat`` (N, 4)."""
    q = _quats(quat)
    out = np.empty((len(q), 3))
    _rotate(q, _vectors(body, len(q)), False, out)
    return out


def to_body(quat: FloatArray, world: FloatArray) -> FloatArray:
    """Rotate world-frame vectors (N, 3) into the body frame of orientations ``quat``."""
    q = _quats(quat)
    out = np.empty((len(q), 3))
    _rotate(q, _vectors(world, len(q)), True, out)
    return out


def _rotate(q: FloatArray, v: FloatArray, inverse: bool, out: FloatArray) -> None:
    """``out[i] = R(q[i]) v[i]`` (``R^T v`` with ``inverse``), ``quaternions.rotate_into``'s
    formula: ``v + w t + u x t`` with ``t = 2 u x v``, ``(u, w)`` the normalised ``q``."""
    for s in range(0, len(q), _BLOCK):
        e = min(s + _BLOCK, len(q))
        ux, uy, uz, w = (q[s:e, j] for j in range(4))
        scale = 1.0 / np.sqrt(ux * ux + uy * uy + uz * uz + w * w)
        ux, uy, uz, w = ux * scale, uy * scale, uz * scale, w * scale
        if inverse:
            ux, uy, uz = -ux, -uy, -uz
        vx, vy, vz = v[s:e, 0], v[s:e, 1], v[s:e, 2]
        tx = 2.0 * (uy * vz - uz * vy)
        ty = 2.0 * (uz * vx - ux * vz)
        tz = 2.0 * (ux * vy - uy * vx)
        out[s:e, 0] = vx + w * tx + (uy * tz - uz * ty)
        out[s:e, 1] = vy + w * ty + (uz * tx - ux * tz)
        out[s:e, 2] = vz + w * tz + (ux * ty - uy * tx)


def heading_only(quat: FloatArray) -> FloatArray:
    """The yaw part of each orientation, as quaternions (the heading frame, z up)."""
    q = _quats(quat)
    out = np.empty((len(q), 4))
    from impplan_cli.core.geometry import quaternions as qk

    qk.heading_into(q, out)
    return out


def slerp(t_src: FloatArray, quat: FloatArray, t_dst: FloatArray) -> FloatArray:
    """Spherical linear interpolation of orientations sampled at ``t_src`` onto ``t_dst``.

    ``t_src`` must be strictly increasing and ``t_dst`` inside its range. At
    ``t_dst`` equal to a sample time the sample itself (normalised) is returned.

    Raises:
        ValueError: Times not increasing, or ``t_dst`` outside ``t_src``'s range.
    """
    ts = np.ascontiguousarray(t_src, dtype=np.float64)
    td = np.ascontiguousarray(t_dst, dtype=np.float64)
    return slerp_at(ts, quat, td, intervals(ts, td))


def intervals(t_src: FloatArray, t_dst: FloatArray) -> NDArray[np.intp]:
    """Per ``t_dst``, the index ``j`` of the interval ``[t_src[j], t_src[j+1]]`` holding it.

    Raises:
        ValueError: ``t_src`` not strictly increasing, or ``t_dst`` outside its range.
    """
    if len(t_src) < 2:
        return np.zeros(len(t_dst), dtype=np.intp)
    if np.any(t_src[1:] <= t_src[:-1]):
        raise ValueError("sample times must be strictly increasing")
    if len(t_dst) and (t_dst.min() < t_src[0] or t_dst.max() > t_src[-1]):
        raise ValueError("interpolation times must be within the samples' range")
    idx = np.searchsorted(t_src, t_dst, side="right") - 1
    return np.minimum(idx, len(t_src) - 2).astype(np.intp, copy=False)


def slerp_at(
    t_src: FloatArray, quat: FloatArray, t_dst: FloatArray, idx: NDArray[np.intp]
) -> FloatArray:
    """:func:`slerp` with the intervals from :func:`intervals` (shared by several streams)."""
    q = _quats(quat)
    if len(t_src) != len(q):
        raise ValueError(f"{len(t_src)} times for {len(q)} orientations")
    if len(t_src) == 1:
        return np.repeat(q[:1] / np.linalg.norm(q[0]), len(t_dst), axis=0)
    out = np.empty((len(t_dst), 4))
    from impplan_cli.core.geometry import quaternions as qk

    qk.slerp_into(t_src, q, t_dst, idx, out)
    return out


def angular_velocity_world(t: FloatArray, quat: FloatArray) -> FloatArray:
    """World-frame angular velocity (rad/s) of an orientation series, by central differences.

    ``w_k = rotvec(R_{k+1} R_{k-1}^T) / (t_{k+1} - t_{k-1})``, one-sided at the ends.
    """
    q = _quats(quat)
    n = len(t)
    if n < 2:
        return np.zeros((n, 3))
    hi = np.minimum(np.arange(n) + 1, n - 1)
    lo = np.maximum(np.arange(n) - 1, 0)
    delta = orientation_error(q[hi], q[lo])
    return np.asarray(delta / (t[hi] - t[lo])[:, None])


def linear_velocity(t: FloatArray, pos: FloatArray) -> FloatArray:
    """Velocity (m/s) of positions (N, 3), by central differences (one-sided at the ends)."""
    if len(t) < 2:
        return np.zeros_like(pos)
    return np.asarray(np.gradient(pos, t, axis=0))
