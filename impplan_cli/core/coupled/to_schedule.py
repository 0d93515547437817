"""A coupled plan as a :class:`~impplan_cli.core.planning.schedule.Schedule`.

The schedule's per-axis ``m``, ``d``, ``k`` are the diagonals of ``Lambda``, ``D`` and
``K`` (so that everything that reads a per-axis schedule reads this one), and the full
matrices ride along in ``Schedule.matrices``. One sample with constant bounds is one
design (:func:`~.design.design_gains`, compared with the per-axis plan on the coupled
loop); a time grid or a bounds series is planned by :func:`~.series.plan_series`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.coupled.design import CoupledGains, design_gains
from impplan_cli.core.coupled.matrices import N_AXES
from impplan_cli.core.coupled.series import plan_series
from impplan_cli.core.planning.limits import Limits
from impplan_cli.core.planning.peaks import Constraint
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CoupledPlan:
    """A coupled schedule and how it compares with the per-axis plan.

    Attributes:
        schedule: The schedule (diagonals per axis, ``matrices`` in full).
        compare: JSON-ready comparison (see :func:`plan_coupled`).
    """

    schedule: Schedule
    compare: dict[str, Any]


def _same(stack: FloatArray) -> FloatArray:
    """(N, 6, 6) as (1, 6, 6) when every sample holds the same matrix, else a copy."""
    arr = np.asarray(stack, np.float64)
    if len(arr) > 1 and np.all(arr == arr[:1]):
        return np.ascontiguousarray(arr[:1])
    return np.ascontiguousarray(arr)


def _diag(stack: FloatArray, n: int) -> FloatArray:
    out = np.ascontiguousarray(np.diagonal(stack, axis1=-2, axis2=-1), np.float64)
    return np.ascontiguousarray(np.broadcast_to(out, (n, N_AXES)))


def _ranges(values: FloatArray) -> dict[str, list[float]]:
    """(R, 6) -> per axis ``[min, max]``."""
    return {
        axis: [float(values[:, j].min()), float(values[:, j].max())] for j, axis in enumerate(AXES)
    }


def _compare(designs: tuple[CoupledGains, ...], b: FloatArray) -> dict[str, Any]:
    """Ratios of the coupled gains to the per-axis plan's over the designs, and (when known)
    the per-axis gains' worst case on the coupled loop as a share of b."""
    out: dict[str, Any] = {
        "designs": len(designs),
        "k_ratio": _ranges(np.stack([g.k_ratio for g in designs])),
        "d_ratio": _ranges(np.stack([g.d_ratio for g in designs])),
        "converged": all(g.converged for g in designs),
    }
    peak = designs[0].axis_peak
    if len(designs) == 1 and peak is not None:
        out["axis_peak_over_b"] = dict(zip(AXES, (peak / b).tolist(), strict=True))
    return out


def compare_text(compare: dict[str, Any]) -> str:
    """The comparison as one warning line."""

    def span(lo: float, hi: float) -> str:
        return f"{lo:.3g}" if abs(hi - lo) <= 5e-4 * max(abs(hi), 1.0) else f"{lo:.3g}-{hi:.3g}"

    k, d = compare["k_ratio"], compare["d_ratio"]
    per_axis = ", ".join(f"{a} {span(*k[a])}/{span(*d[a])}" for a in AXES)
    text = (
        "coupled inertia: the planned K_ii/D_ii are these times the per-axis plan's "
        f"(for m = diag(Lambda)): {per_axis}"
    )
    if "axis_peak_over_b" in compare:
        over = compare["axis_peak_over_b"]
        text += "; the per-axis gains would peak at " + ", ".join(
            f"{a} {over[a]:.3g}" for a in AXES
        )
        text += " times b on the coupled loop"
    if not compare["converged"]:
        text += "; the design did not converge to its tolerance on every sample"
    return text


def plan_coupled(
    lam: FloatArray,
    b: FloatArray,
    *,
    x0_max: FloatArray,
    xdot0_max: FloatArray,
    ts: float,
    t: FloatArray,
    limits: Limits,
    constraint: Constraint,
    zeta: float,
    margin: float,
    inputs: dict[str, Any],
    d_intrinsic: FloatArray | None = None,
) -> CoupledPlan:
    """Plan with the full (6, 6) inertia ``lam`` over the grid ``t``.

    Args:
        lam: (6, 6) inertia, or (N, 6, 6) on the grid, kg / kg m / kg m^2 (checked).
        b: (6,) bounds for every sample, or (N, 6) on the grid, m / rad.
        x0_max, xdot0_max: (6,) the disturbance box, m (rad) and m/s (rad/s).
        ts: Sampling time, s.
        t: (N,) sample times, s.
        limits: Limits on the diagonals of ``K`` and ``D``.
        constraint, zeta: As per axis.
        margin: Share of the frozen-gain decrease of the Lyapunov function each step keeps
            while the gains change, in (0, 1).
        inputs: The schedule's ``inputs`` (JSON-ready); a series adds ``lyapunov``: the
            ``eps`` (s) and ``margin`` of its stability condition.
        d_intrinsic: (6,) intrinsic damping, N s/m / N m s/rad: the plan is for the total
            damping, the schedule's ``D`` (and ``d``) the controller's, ``D_total -
            diag(d_intrinsic)``, kept positive definite (:mod:`.intrinsic`); ``d_total`` the
            diagonal of the total.

    Returns:
        The schedule and its comparison with the per-axis plan: ``designs`` (distinct
        designs), ``k_ratio`` and ``d_ratio`` (per axis ``[min, max]`` of ``K_ii / k`` and
        ``D_ii / d`` over them), ``converged``, with one design ``axis_peak_over_b`` (the
        per-axis gains' worst case on the coupled loop over b), with a series ``limited``
        and ``unmet`` (samples raised by the stability limit, samples where it could not
        hold) and ``eps`` (s).
    """
    n = len(t)
    if n == 1 and np.ndim(lam) == 3:
        lam = np.asarray(lam)[0]
    if n == 1 and np.ndim(b) == 1:
        g = design_gains(
            lam,
            b,
            x0_max=x0_max,
            xdot0_max=xdot0_max,
            limits=limits,
            constraint=constraint,
            zeta=zeta,
            compare=True,
        )
        if d_intrinsic is not None:
            from impplan_cli.core.coupled.intrinsic import with_intrinsic

            beta = np.concatenate([np.asarray(x0_max, np.float64), np.asarray(xdot0_max)])
            g = with_intrinsic(g, lam, b, d_intrinsic, beta=beta, zeta=zeta, limits=limits)
        K, D, lam_s = g.K[None], g.D[None], np.asarray(lam, np.float64)[None]
        peak, feasible, limit = g.peak[None], g.feasible[None], g.limit[None]
        b_s = np.asarray(b, np.float64)[None]
        compare = _compare((g,), np.asarray(b, np.float64))
    else:
        b_s = np.ascontiguousarray(np.broadcast_to(np.asarray(b, np.float64), (n, N_AXES)))
        series = plan_series(
            lam,
            b_s,
            x0_max=x0_max,
            xdot0_max=xdot0_max,
            ts=ts,
            limits=limits,
            constraint=constraint,
            zeta=zeta,
            margin=margin,
            d_intrinsic=d_intrinsic,
        )
        K, D, lam_s = series.K, series.D, series.lam
        peak, feasible, limit = series.peak, series.feasible, series.limit
        compare = _compare(series.designs, b_s[0])
        compare.update(
            limited=int(np.count_nonzero(series.limited)),
            unmet=int(np.count_nonzero(series.unmet)),
            eps=series.eps,
        )
        # what a replay needs to check the plan's own stability condition
        inputs["lyapunov"] = {"eps": float(series.eps), "margin": float(margin)}
    d_total = None
    if d_intrinsic is not None:  # the controller commands the total less the robot's own
        d_total = _diag(_same(D), n)
        D = D - np.diag(np.asarray(d_intrinsic, np.float64))
    matrices = {"K": _same(K), "D": _same(D), "Lambda": _same(lam_s)}
    schedule = Schedule(
        ts=float(ts),
        t=np.asarray(t, np.float64),
        m=_diag(matrices["Lambda"], n),
        b=np.ascontiguousarray(b_s),
        d=_diag(matrices["D"], n),
        k=_diag(matrices["K"], n),
        limit=np.ascontiguousarray(limit, np.int8),
        feasible=np.ascontiguousarray(feasible),
        peak=np.ascontiguousarray(peak),
        constraint=constraint,
        zeta=float(zeta),
        inputs=inputs,
        matrices=matrices,
        d_total=d_total,
        d_intrinsic=None if d_intrinsic is None else np.asarray(d_intrinsic, np.float64),
    )
    return CoupledPlan(schedule, compare)
