"""Actuation limits and clipping the damping to them (stiffness limits as damping limits).

With ``k = d^2 / (4 m zeta^2)`` the stiffness limits ``[l_k, u_k]`` are damping limits
``[2 zeta sqrt(l_k m), 2 zeta sqrt(u_k m)]``; the damping is clipped to the intersection
with ``[l_d, u_d]``. When the intersection is empty the upper limit wins (as in the
paper's eq. 20, ``min(max(l_d, d*), u_d)``). With intrinsic damping the commanded damping
``d_total - d_intrinsic`` is kept >= 0, even above the upper limits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.planning.schedule import LIMIT_CODES
from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]

PAPER_L_K = (300.0, 300.0, 300.0, 200.0, 200.0, 200.0)
PAPER_U_K = (1800.0, 1800.0, 1800.0, 400.0, 400.0, 400.0)
PAPER_L_D = (230.0, 230.0, 230.0, 19.0, 36.0, 38.0)
PAPER_U_D = (450.0, 450.0, 450.0, 34.0, 85.0, 69.0)

_L_D, _U_D, _L_K, _U_K = (np.int8(LIMIT_CODES[k]) for k in ("l_d", "u_d", "l_k", "u_k"))
_D_INT = np.int8(LIMIT_CODES["d_intrinsic"])


def six(values: ArrayLike, name: str) -> tuple[float, ...]:
    """Six floats in axis order; one value is repeated for every axis."""
    arr = np.atleast_1d(np.asarray(values, dtype=np.float64))
    if arr.shape == (1,):
        arr = np.repeat(arr, len(AXES))
    if arr.shape != (len(AXES),):
        raise ConfigError(
            f"{name} needs {len(AXES)} values, got {arr.size}",
            value=",".join(f"{v:g}" for v in arr.ravel()),
            hint=f"give them in axis order {' '.join(AXES)}",
        )
    return tuple(float(v) for v in arr)


def check_positive(values: ArrayLike, name: str, *, strict: bool = True) -> FloatArray:
    """``values`` as a float array; ConfigError unless all are finite and > 0 (or >= 0)."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.size == 0:
        return arr
    low, high = arr.min(), arr.max()
    if not ((low > 0.0 if strict else low >= 0.0) and high < math.inf):
        ok = np.isfinite(arr) & ((arr > 0.0) if strict else (arr >= 0.0))
        where = tuple(int(i) for i in np.argwhere(~ok)[0])
        bad = arr[where]
        what = f"{'> 0' if strict else '>= 0'}" if np.isfinite(bad) else "finite"
        # per-axis values: name the axis (the last index runs over x y z roll pitch yaw)
        axis = f" on {AXES[where[-1]]}" if arr.shape[-1:] == (len(AXES),) else ""
        raise ConfigError(f"{name} must be {what}{axis}", value=f"{bad:g}")
    return arr


PLANNED_RANGE: dict[str, tuple[float, float]] = {
    "m": (1e-6, 1e6),
    "b": (1e-6, 1e3),
    "x0_max": (0.0, 1e3),
    "xdot0_max": (0.0, 1e4),
    "d": (0.0, 1e9),
}
"""The range (in the naming table's units) of the values a plan takes: beyond it a value is a
units mistake, and the peak formulas' products and quotients overflow or lose every digit
(a mass of 1e-300 kg, a bound of 1e200 m). Plausible values are far inside it; values that
are only unlikely are warned about (:mod:`~impplan_cli.core.planning.plausible`)."""


def check_range(values: ArrayLike, symbol: str, name: str) -> None:
    """ConfigError unless every value of ``values`` ((6,) or (N, 6), or (N, 6, 6) matrices
    whose diagonals are checked) is within :data:`PLANNED_RANGE` of ``symbol``; the message
    names the axis, the value and its unit."""
    from impplan_cli.naming import unit

    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim >= 2 and arr.shape[-2:] == (len(AXES), len(AXES)):
        arr = np.diagonal(arr, axis1=-2, axis2=-1)
    rows = arr.reshape(-1, len(AXES))
    if rows.size == 0:
        return
    lo, hi = PLANNED_RANGE[symbol]
    low, high = rows.min(axis=0), rows.max(axis=0)
    for j, axis in enumerate(AXES):
        for value in (low[j], high[j]):
            if not lo <= value <= hi:  # NaN too
                u = unit(symbol, axis)
                raise ConfigError(
                    f"{name} on {axis} is outside the range a plan takes",
                    value=f"{value:g} {u}",
                    hint=f"give {lo:g} .. {hi:g} {u} (is it in {u}?)",
                )


@dataclass(frozen=True)
class Limits:
    """Actuation limits per axis: damping ``[l_d, u_d]``, stiffness ``[l_k, u_k]``.

    Defaults are the paper's (Sec. IV). Units N s/m (N m s/rad) and N/m (N m/rad);
    upper limits may be infinite. Any sequences given are stored as tuples of six floats.

    Raises:
        ConfigError: A vector without six values, a negative or NaN limit, ``l > u``.
    """

    l_d: Sequence[float] = PAPER_L_D
    u_d: Sequence[float] = PAPER_U_D
    l_k: Sequence[float] = PAPER_L_K
    u_k: Sequence[float] = PAPER_U_K

    def __post_init__(self) -> None:
        for name in ("l_d", "u_d", "l_k", "u_k"):
            values = six(getattr(self, name), name)
            object.__setattr__(self, name, values)
            bad = [v for v in values if math.isnan(v) or v < 0.0]
            if bad:
                raise ConfigError(f"{name} must be >= 0", value=bad[0])
        for lower, upper in (("l_d", "u_d"), ("l_k", "u_k")):
            for axis, lo, hi in zip(AXES, getattr(self, lower), getattr(self, upper), strict=True):
                if lo > hi or math.isinf(lo):
                    raise ConfigError(
                        f"{lower} > {upper} on axis {axis}",
                        value=f"{lo:g} > {hi:g}",
                        hint=f"make {lower} <= {upper}",
                    )

    def to_json(self) -> dict[str, list[float]]:
        """``{"l_d": [...], "u_d": [...], "l_k": [...], "u_k": [...]}``."""
        return {name: list(getattr(self, name)) for name in ("l_d", "u_d", "l_k", "u_k")}

    def axis(self, j: int, *, zeta: float = 1.0, d_intrinsic: float = 0.0) -> AxisLimits:
        """The limits of axis ``j`` as damping limits."""
        two_zeta = 2.0 * zeta
        return AxisLimits(
            l_d=self.l_d[j],
            u_d=self.u_d[j],
            c_lk=float(two_zeta * np.sqrt(self.l_k[j])),
            c_uk=float(two_zeta * np.sqrt(self.u_k[j])),
            d_intrinsic=float(d_intrinsic),
        )


@dataclass(frozen=True)
class AxisLimits:
    """One axis' limits on the total damping: ``[max(l_d, c_lk sqrt m), min(u_d, c_uk sqrt m)]``.

    ``c_lk = 2 zeta sqrt(l_k)``, ``c_uk = 2 zeta sqrt(u_k)``; ``d_intrinsic`` is a floor
    that wins over the upper limits.
    """

    l_d: float
    u_d: float
    c_lk: float
    c_uk: float
    d_intrinsic: float = 0.0


def clip_axis(
    d_star: FloatArray,
    m: FloatArray,
    lim: AxisLimits,
    *,
    m_range: tuple[float, float] | None = None,
    out: tuple[FloatArray, NDArray[np.int8], NDArray[np.bool_]] | None = None,
) -> tuple[FloatArray, NDArray[np.int8], NDArray[np.bool_]]:
    """Clip one axis' damping to its limits; mark what limited it and feasibility.

    Args:
        d_star: (N,) damping of the constraint, >= 0 or inf.
        m: (N,) inertia.
        lim: The axis' limits.
        m_range: ``(min(m), max(m))`` when known: where the stiffness limits cannot bind
            for any sample the damping limits are used as scalars (the same values).
        out: Arrays to write ``(d, code, feasible)`` into, or None.

    Returns:
        ``(d, code, feasible)``: clipped total damping, limit codes (into
        :data:`~impplan_cli.core.planning.schedule.LIMIT_NAMES`), and whether the bound is
        guaranteed within the limits (Remark 2: not when ``d_star`` is above the upper
        limit, which includes ``b <= x0_max`` where it is infinite, or when the limits'
        intersection is empty).
    """
    m_min, m_max = m_range if m_range is not None else (float(m.min()), float(m.max()))
    # c sqrt(m) is monotone in m in floating point too, so these scalar tests are exact.
    lo_scalar = lim.c_lk * math.sqrt(m_max) <= lim.l_d
    hi_scalar = lim.c_uk * math.sqrt(m_min) >= lim.u_d
    sqrt_m = None if lo_scalar and hi_scalar else np.sqrt(m)
    lo: FloatArray | float
    hi: FloatArray | float
    lo_code: NDArray[np.int8] | np.int8
    hi_code: NDArray[np.int8] | np.int8
    if lo_scalar:
        lo, lo_code = lim.l_d, _L_D
    else:
        assert sqrt_m is not None
        lo = lim.c_lk * sqrt_m
        lo_code = (lo > lim.l_d).view(np.int8) * np.int8(2) + _L_D
        np.maximum(lo, lim.l_d, out=lo)
    if hi_scalar:
        hi, hi_code = lim.u_d, _U_D
    else:
        assert sqrt_m is not None
        hi = np.multiply(lim.c_uk, sqrt_m, out=sqrt_m)
        hi_code = (hi < lim.u_d).view(np.int8) * np.int8(2) + _U_D
        np.minimum(hi, lim.u_d, out=hi)
    if out is None:
        out = (
            np.empty(d_star.shape),
            np.empty(d_star.shape, np.int8),
            np.empty(d_star.shape, bool),
        )
    d, code, feasible = out
    below = d_star < lo
    over = d_star > hi
    if not (lo_scalar and hi_scalar):
        over |= lo > hi
    np.maximum(d_star, lo, out=d)
    np.minimum(d, hi, out=d)
    np.multiply(below.view(np.int8), lo_code, out=code)
    np.copyto(code, hi_code, where=over)
    if lim.d_intrinsic > 0.0:
        floor = d < lim.d_intrinsic
        np.maximum(d, lim.d_intrinsic, out=d)
        np.copyto(code, _D_INT, where=floor)
        over |= hi < lim.d_intrinsic
    np.logical_not(over, out=feasible)
    return d, code, feasible


def clip_to_limits(
    d_star: FloatArray,
    m: FloatArray,
    limits: Limits,
    zeta: float,
    d_intrinsic: ArrayLike,
) -> tuple[FloatArray, NDArray[np.int8], NDArray[np.bool_]]:
    """:func:`clip_axis` for (N, 6) arrays, axis by axis."""
    d_int = np.broadcast_to(np.asarray(d_intrinsic, np.float64), (len(AXES),))
    d = np.empty(d_star.shape)
    code = np.empty(d_star.shape, dtype=np.int8)
    feasible = np.empty(d_star.shape, dtype=bool)
    for j in range(len(AXES)):
        lim = limits.axis(j, zeta=zeta, d_intrinsic=float(d_int[j]))
        d[:, j], code[:, j], feasible[:, j] = clip_axis(d_star[:, j], m[:, j], lim)
    return d, code, feasible
