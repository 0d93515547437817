"""Today's per-axis plan on the diagonal of a coupled inertia: the design's starting point.

:func:`per_axis_plan` is the per-axis planner's damping ``kappa(b) m`` for
``m = diag(Lambda)``, clipped by the limits (:func:`~impplan_cli.core.planning.limits.clip_axis`),
and ``k = d^2 / (4 m zeta^2)``; :func:`per_axis_steps` the same in pieces of bounded cost,
optionally in plain Python (the online planner, :mod:`.online`). Units: N s/m (N m s/rad),
N/m (N m/rad).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.coupled.matrices import N_AXES
from impplan_cli.core.coupled.peaks.search import Steps, run
from impplan_cli.core.planning.limits import Limits, clip_axis
from impplan_cli.core.planning.peaks import (
    Constraint,
    damping_kappa,
    exact_kappa_scalar,
    impulse_peak,
    linear_kappa_scalar,
)
from impplan_cli.core.planning.schedule import LIMIT_CODES
from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]

NONE, L_D, U_D, L_K, U_K = (LIMIT_CODES[k] for k in ("none", "l_d", "u_d", "l_k", "u_k"))


def per_axis_plan(
    lam: FloatArray,
    b: FloatArray,
    x0: FloatArray,
    xd: FloatArray,
    limits: Limits,
    constraint: Constraint,
    zeta: float,
) -> tuple[FloatArray, FloatArray, NDArray[np.int8]]:
    """Today's plan for ``m = diag(Lambda)``: ``(d, k, limit codes)`` per axis."""
    return run(per_axis_steps(lam, b, x0, xd, limits, constraint, zeta))


def per_axis_steps(
    lam: FloatArray,
    b: FloatArray,
    x0: FloatArray,
    xd: FloatArray,
    limits: Limits,
    constraint: Constraint,
    zeta: float,
    scalar: bool = False,
) -> Steps[tuple[FloatArray, FloatArray, NDArray[np.int8]]]:
    """:func:`per_axis_plan` in pieces: the constraint's damping, then one axis' limits per
    piece. With ``scalar`` (and ``zeta = 1`` or the linear constraint) the damping comes
    from the per-axis online planner's plain-Python forms, one axis a piece (they agree with
    the vectorised ones to about 1e-14 relative)."""
    m = np.ascontiguousarray(np.diagonal(lam))
    if scalar and (constraint == "linear" or zeta == 1.0):
        m2 = impulse_peak(zeta)
        kappa = np.empty(N_AXES)
        yield
        for j in range(N_AXES):
            if constraint == "linear":
                kappa[j] = linear_kappa_scalar(float(b[j]), float(x0[j]), float(xd[j]), m2, zeta)
            else:
                kappa[j] = exact_kappa_scalar(float(b[j]), float(x0[j]), float(xd[j]))
            if j % 2 == 1:
                yield
    else:
        kappa = damping_kappa(b, x0, xd, constraint=constraint, zeta=zeta)
    d_star = kappa * m
    d = np.empty(N_AXES)
    code = np.empty(N_AXES, dtype=np.int8)
    for j in range(N_AXES):
        if scalar:
            d[j], code[j] = clip_scalar(float(d_star[j]), float(m[j]), limits, j, zeta)
            continue
        yield
        dj, cj, _ = clip_axis(d_star[j : j + 1], m[j : j + 1], limits.axis(j, zeta=zeta))
        d[j], code[j] = dj[0], cj[0]
    k = d * (d / m) / (4.0 * zeta * zeta)
    for j in range(N_AXES):
        if not (math.isfinite(d[j]) and k[j] > 0.0):
            what = "no finite gain" if not math.isfinite(d[j]) else "zero stiffness"
            raise ConfigError(
                f"the per-axis plan gives {what} on {AXES[j]}",
                value=f"b {b[j]:g}, x0_max {x0[j]:g}, xdot0_max {xd[j]:g}",
                hint="the coupled design needs 0 < k < inf: give b > x0_max and finite upper "
                "limits, or a lower limit > 0 where xdot0_max is 0",
            )
    return d, k, code


def clip_scalar(d_star: float, m: float, limits: Limits, j: int, zeta: float) -> tuple[float, int]:
    """:func:`~impplan_cli.core.planning.limits.clip_axis` for one sample of axis ``j`` in
    plain Python: ``(d, limit code)``, the same values."""
    two_zeta = 2.0 * zeta
    l_d, u_d = float(limits.l_d[j]), float(limits.u_d[j])
    sqrt_m = math.sqrt(m)
    lo_k = two_zeta * math.sqrt(limits.l_k[j]) * sqrt_m
    hi_k = two_zeta * math.sqrt(limits.u_k[j]) * sqrt_m
    lo_scalar, hi_scalar = lo_k <= l_d, hi_k >= u_d
    lo, lo_code = (l_d, L_D) if lo_scalar else (max(lo_k, l_d), L_K if lo_k > l_d else L_D)
    hi, hi_code = (u_d, U_D) if hi_scalar else (min(hi_k, u_d), U_K if hi_k < u_d else U_D)
    over = d_star > hi or (not (lo_scalar and hi_scalar) and lo > hi)
    code = hi_code if over else (lo_code if d_star < lo else NONE)
    return min(max(d_star, lo), hi), code
