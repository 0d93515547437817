"""Compiled per-sample quaternion loops (numba) behind :mod:`impplan_cli.core.geometry.rotations`.

Quaternions are (x, y, z, w), Hamilton products, as in scipy's ``Rotation``; the formulas
follow scipy's (normalised inputs, the rotation vector of the canonical quaternion with
``w >= 0``, the same Taylor series for small angles), so the results agree with scipy to
rounding. A loop per sample with everything in registers is what these small, fixed-size
operations need: scipy's ``Rotation`` spends seconds per million samples on them.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.dynamics.kernels import compiled
from impplan_cli.core.geometry import SMALL_ANGLE

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@compiled
def _unit(q: FloatArray, i: int) -> tuple[float, float, float, float]:
    """Row ``i`` of ``q`` divided by its norm."""
    x, y, z, w = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
    s = 1.0 / math.sqrt(x * x + y * y + z * z + w * w)
    return x * s, y * s, z * s, w * s


@compiled
def _mul(
    ax: float,
    ay: float,
    az: float,
    aw: float,
    bx: float,
    by: float,
    bz: float,
    bw: float,
) -> tuple[float, float, float, float]:
    """Hamilton product ``a b`` (rotation ``b`` first, then ``a``)."""
    return (
        aw * bx + bw * ax + ay * bz - az * by,
        aw * by + bw * ay + az * bx - ax * bz,
        aw * bz + bw * az + ax * by - ay * bx,
        aw * bw - ax * bx - ay * by - az * bz,
    )


@compiled
def _log(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """Rotation vector (rad) of a unit quaternion (principal branch, angle in [0, pi])."""
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    angle = 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), w)
    if angle <= SMALL_ANGLE:
        a2 = angle * angle
        scale = 2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0
    else:
        scale = angle / math.sin(0.5 * angle)
    return scale * x, scale * y, scale * z


@compiled
def _exp(rx: float, ry: float, rz: float) -> tuple[float, float, float, float]:
    """Unit quaternion of a rotation vector (rad)."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle <= SMALL_ANGLE:
        a2 = angle * angle
        scale = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        scale = math.sin(0.5 * angle) / angle
    return scale * rx, scale * ry, scale * rz, math.cos(0.5 * angle)


@compiled
def relative_log_into(qa: FloatArray, qb: FloatArray, out: FloatArray) -> None:
    """``out[i]`` = rotation vector of ``R(qa[i]) R(qb[i])^T``, for (N, 4) rows; out (N, >= 3)."""
    for i in range(qa.shape[0]):
        ax, ay, az, aw = _unit(qa, i)
        bx, by, bz, bw = _unit(qb, i)
        px, py, pz, pw = _mul(ax, ay, az, aw, -bx, -by, -bz, bw)
        out[i, 0], out[i, 1], out[i, 2] = _log(px, py, pz, pw)


@compiled
def rotate_into(q: FloatArray, v: FloatArray, inverse: bool, out: FloatArray) -> None:
    """``out[i] = R(q[i]) v[i]`` (or ``R^T v`` with ``inverse``), for q (N, 4), v (N, 3)."""
    for i in range(q.shape[0]):
        ux, uy, uz, w = _unit(q, i)
        if inverse:
            ux, uy, uz = -ux, -uy, -uz
        vx, vy, vz = v[i, 0], v[i, 1], v[i, 2]
        # v + w t + u x t with t = 2 u x v
        tx = 2.0 * (uy * vz - uz * vy)
        ty = 2.0 * (uz * vx - ux * vz)
        tz = 2.0 * (ux * vy - uy * vx)
        out[i, 0] = vx + w * tx + (uy * tz - uz * ty)
        out[i, 1] = vy + w * ty + (uz * tx - ux * tz)
        out[i, 2] = vz + w * tz + (ux * ty - uy * tx)


@compiled
def heading_into(q: FloatArray, out: FloatArray) -> None:
    """The rotation about z that turns x where ``q`` turns it (seen from above), (N, 4)."""
    for i in range(q.shape[0]):
        ux, uy, uz, w = _unit(q, i)
        # R(q) applied to (1, 0, 0): its first column.
        fx = 1.0 - 2.0 * (uy * uy + uz * uz)
        fy = 2.0 * (ux * uy + uz * w)
        half = 0.5 * math.atan2(fy, fx)
        out[i, 0] = 0.0
        out[i, 1] = 0.0
        out[i, 2] = math.sin(half)
        out[i, 3] = math.cos(half)


@compiled
def slerp_into(
    t_src: FloatArray, q: FloatArray, t_dst: FloatArray, idx: IntArray, out: FloatArray
) -> None:
    """``out[i]``: orientation at ``t_dst[i]`` on the arc from sample ``idx[i]`` to the next.

    Along the shortest arc between the two samples, as scipy's ``Slerp``:
    ``q_a exp(alpha log(q_a^-1 q_b))`` with ``alpha`` the fraction of the interval. At a
    sample's own time the sample itself, normalised.
    """
    for i in range(t_dst.shape[0]):
        j = idx[i]
        t = t_dst[i]
        if t == t_src[j]:
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _unit(q, j)
            continue
        if t == t_src[j + 1]:
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _unit(q, j + 1)
            continue
        ax, ay, az, aw = _unit(q, j)
        bx, by, bz, bw = _unit(q, j + 1)
        dx, dy, dz, dw = _mul(-ax, -ay, -az, aw, bx, by, bz, bw)
        rx, ry, rz = _log(dx, dy, dz, dw)
        alpha = (t - t_src[j]) / (t_src[j + 1] - t_src[j])
        ex, ey, ez, ew = _exp(alpha * rx, alpha * ry, alpha * rz)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _mul(ax, ay, az, aw, ex, ey, ez, ew)


@compiled
def normalize_into(q: FloatArray, out: FloatArray) -> None:
    """``out[i]`` = ``q[i]`` divided by its norm (as every loop here normalises), (N, 4)."""
    for i in range(q.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _unit(q, i)
