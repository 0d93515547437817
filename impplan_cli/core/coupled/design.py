"""Gains for the full coupled inertia: every axis within its bound, as soft as possible.

The stiffness stays per axis, ``K = diag(k)``, and the damping is the double
diagonalisation's ``D = 2 zeta Lambda # K`` (:mod:`.matrices`): every mode of the coupled
loop has damping ratio ``zeta`` (critically damped for 1), as the per-axis plan's axes have.
That leaves six numbers, the stiffnesses, and six conditions, one per axis:

- the axis' worst-case peak (:mod:`.worst_case`; the sum of the separate maxima with
  ``constraint="linear"``) equals its bound ``b``, or
- a limit holds it: ``k_i`` at ``l_k`` or ``u_k``, ``D_ii`` at ``l_d`` or ``u_d``. As per
  axis, a lower limit holds an axis whose peak is then below ``b``, an upper limit one whose
  peak is then above ``b`` (infeasible, the paper's Remark 2), and the upper limit wins when
  both are violated.

It starts from the per-axis plan (``d = kappa(b) m`` with ``m = Lambda_ii``, clipped by
:func:`~impplan_cli.core.planning.limits.clip_axis`, ``k = d^2 / (4 m zeta^2)``) and solves the
six conditions by Newton's method in ``log k`` (compiled, :mod:`.design_kernels`): each axis'
maximum is followed locally, the derivatives come from finite differences and Broyden's
updates, and the exact global worst case confirms the result (the iteration resumes from the
new maximum when another one took over). For a diagonal ``Lambda`` the per-axis plan already
meets every condition and is returned unchanged. "As soft as possible" is meant axis by axis:
no stiffness can be lowered alone without its axis going above its bound (or its gains below
a lower limit); it is not the minimum of one cost over all six stiffnesses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.coupled import design_kernels
from impplan_cli.core.coupled.matrices import N_AXES, ModalForm, check_matrix, modal_form
from impplan_cli.core.coupled.worst_case import (
    WorstCase,
    modal_linear,
    modal_worst_case,
    worst_case,
)
from impplan_cli.core.planning.limits import Limits, check_positive, clip_axis, six
from impplan_cli.core.planning.peaks import Constraint, check_zeta, damping_kappa
from impplan_cli.core.planning.schedule import LIMIT_CODES
from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]

NONE, L_D, U_D, L_K, U_K = (LIMIT_CODES[k] for k in ("none", "l_d", "u_d", "l_k", "u_k"))
_HOLD = -1
"""An axis whose peak does not depend on its own stiffness (no maximum after t = 0)."""
TOL = 1e-10
"""Relative tolerance of the conditions (peak at b, gain at a limit)."""
FEASIBLE_RTOL = 1e-9
"""A peak up to ``b (1 + FEASIBLE_RTOL)`` counts as within the bound."""
_MAX_ITER = 40
_RESTARTS = 5
_FD_STEP = 1e-6


@dataclass(frozen=True)
class CoupledGains:
    """The gains for one inertia and bound, and how they compare with the per-axis plan.

    Attributes:
        K: (6, 6) stiffness, diagonal, N/m / N m/rad.
        D: (6, 6) damping ``2 zeta Lambda # K``, N s/m (N s, N m s/rad).
        w: (6,) modal natural frequencies, rad/s.
        peak: (6,) guaranteed worst-case peak of each axis with these gains, m / rad.
        t_peak: (6,) when it is reached, s.
        corner: (6, 12) signs of the worst initial state ``(x(0), x'(0))`` of each axis.
        feasible: (6,) whether ``peak <= b`` (to ``FEASIBLE_RTOL``).
        limit: (6,) what decided each axis: ``LIMIT_CODES`` ``none`` (the bound), ``l_d``,
            ``u_d``, ``l_k``, ``u_k``.
        axis_d, axis_k: (6,) today's per-axis plan for ``m = diag(Lambda)``.
        axis_peak: (6,) the worst case of the per-axis gains on the coupled loop, or None.
        jacobian: (6, 6) ``d log(condition_i) / d log k_j`` at the solution.
        sensitivity: ``(d log(measure) / d log k, d log diag(D) / d log k)``, (6, 6) each.
        track: The followed maxima, per part of the measure (one for ``exact``, two for
            ``linear``): times (P, 6) and sign patterns (P, 6, 12).
        iterations: Newton iterations used (0: the per-axis plan met every condition).
        converged: Whether every condition holds to ``TOL``.
    """

    K: FloatArray
    D: FloatArray
    w: FloatArray
    peak: FloatArray
    t_peak: FloatArray
    corner: FloatArray
    feasible: NDArray[np.bool_]
    limit: NDArray[np.int8]
    axis_d: FloatArray
    axis_k: FloatArray
    axis_peak: FloatArray | None
    jacobian: FloatArray
    sensitivity: tuple[FloatArray, FloatArray]
    track: tuple[FloatArray, FloatArray]
    iterations: int
    converged: bool

    @property
    def k_ratio(self) -> FloatArray:
        """(6,) ``K_ii / k_axis``: above 1 where coupling needs a stiffer axis."""
        return np.asarray(np.diagonal(self.K) / self.axis_k, np.float64)

    @property
    def d_ratio(self) -> FloatArray:
        """(6,) ``D_ii / d_axis``."""
        return np.asarray(np.diagonal(self.D) / self.axis_d, np.float64)

    @property
    def trace_ratio(self) -> float:
        """``trace(K) / sum(k_axis)`` (translational and rotational units added as numbers)."""
        return float(np.trace(self.K) / self.axis_k.sum())


@dataclass
class _Problem:
    """The fixed inputs of one design."""

    lam: FloatArray
    b: FloatArray
    beta: FloatArray
    zeta: float
    constraint: Constraint
    bounds: FloatArray
    """(5, 6): ``b, l_k, u_k, l_d, u_d``."""


@dataclass
class _Iterate:
    """The Newton iteration's state: ``v = log k``, codes, derivatives, followed maxima."""

    v: FloatArray
    eq: NDArray[np.int8]
    jm: FloatArray
    jd: FloatArray
    have_jac: bool
    t_parts: FloatArray
    c_parts: FloatArray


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
    m = np.ascontiguousarray(np.diagonal(lam))
    d_star = damping_kappa(b, x0, xd, constraint=constraint, zeta=zeta) * m
    d = np.empty(N_AXES)
    code = np.empty(N_AXES, dtype=np.int8)
    for j in range(N_AXES):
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


def _search(form: ModalForm, prob: _Problem) -> tuple[tuple[WorstCase, ...], FloatArray]:
    """The global worst case(s) of the measure, and the measure (6,)."""
    if prob.constraint == "exact":
        wcs: tuple[WorstCase, ...] = (modal_worst_case(form, prob.beta),)
    else:
        wcs = modal_linear(form, prob.beta)
    return wcs, np.asarray(sum(wc.peak for wc in wcs), np.float64)


def _new_form() -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    n = N_AXES
    return np.empty(n), np.empty((n, n)), np.empty((n, n)), np.empty((n, n, n)), np.empty((n, n))


def _solve(prob: _Problem, it: _Iterate) -> tuple[ModalForm, tuple[WorstCase, ...], int, bool]:
    """Newton's method with the maxima followed (compiled), each result confirmed by the
    global search; when another maximum has taken over, the iteration resumes from it."""
    linear = prob.constraint == "linear"
    total = 0
    for _ in range(_RESTARTS):
        form_arrays = _new_form()
        measure = np.empty(N_AXES)
        used, converged = design_kernels.solve_tracked(
            prob.lam,
            prob.zeta,
            prob.beta,
            linear,
            prob.bounds,
            it.v,
            it.eq,
            it.jm,
            it.jd,
            it.have_jac,
            it.t_parts,
            it.c_parts,
            form_arrays,
            measure,
            _MAX_ITER,
            TOL,
            _FD_STEP,
        )
        total += used
        if not it.have_jac and used == 0:  # met at once: the derivatives for warm starts
            design_kernels.fd_jacobian(
                prob.lam,
                prob.zeta,
                prob.beta,
                linear,
                it.v,
                it.t_parts,
                it.c_parts,
                measure,
                form_arrays[4],
                it.jm,
                it.jd,
                _FD_STEP,
            )
        it.have_jac = True
        form = modal_form(prob.lam, np.diag(np.exp(it.v)), prob.zeta)
        wcs, _ = _search(form, prob)
        it.t_parts = np.ascontiguousarray([wc.t_local for wc in wcs])
        it.c_parts = np.ascontiguousarray([wc.local_corner for wc in wcs])
        # the measure from the global search's maxima: are the conditions still met?
        again = np.empty(N_AXES)
        t_new = np.empty_like(it.t_parts)
        design_kernels.measure_into(
            prob.lam,
            it.v,
            prob.zeta,
            prob.beta,
            linear,
            it.t_parts,
            it.c_parts,
            _new_form(),
            again,
            t_new,
        )
        r = np.empty(N_AXES)
        design_kernels.residual_into(it.eq, it.v, again, form.D, prob.bounds, r)
        if not converged or np.max(np.abs(r)) <= TOL:
            return form, wcs, total, converged and bool(np.max(np.abs(r)) <= TOL)
    return form, wcs, total, False


def design_gains(
    lam: ArrayLike,
    b: ArrayLike,
    *,
    x0_max: ArrayLike,
    xdot0_max: ArrayLike,
    limits: Limits | None = None,
    constraint: Constraint = "exact",
    zeta: float = 1.0,
    compare: bool = True,
    start: CoupledGains | None = None,
) -> CoupledGains:
    """Stiffness and damping for the coupled inertia ``Lambda`` and bounds ``b``.

    Args:
        lam: (6, 6) task-space inertia, kg / kg m / kg m^2, symmetric positive definite.
        b: (6,) error bounds, m / rad, > 0.
        x0_max, xdot0_max: (6,) the disturbance box, m (rad) and m/s (rad/s).
        limits: Actuation limits on the diagonals of ``K`` and ``D``; default the paper's.
        constraint: ``"exact"`` (the exact worst case at ``b``) or ``"linear"`` (the sum of
            the separate maxima at ``b``, the coupled eq. 13).
        zeta: Damping ratio of every mode.
        compare: Also compute the worst case of the per-axis gains on the coupled loop.
        start: A previous design to start from (e.g. the previous sample's).

    Returns:
        The gains, their guaranteed peaks, and the per-axis plan they replace.

    Raises:
        ConfigError: Malformed inputs, or a per-axis plan without finite positive gains.
    """
    check_zeta(zeta)
    if constraint not in ("exact", "linear"):
        raise ConfigError("unknown constraint", value=constraint, hint="use exact or linear")
    lam_c = check_matrix(lam, "Lambda")
    b_a = check_positive(six(b, "b"), "b")
    x0 = check_positive(six(x0_max, "x0_max"), "x0_max", strict=False)
    xd = check_positive(six(xdot0_max, "xdot0_max"), "xdot0_max", strict=False)
    limits = limits or Limits()
    d_axis, k_axis, code = per_axis_plan(lam_c, b_a, x0, xd, limits, constraint, zeta)
    bounds = np.stack(
        [b_a, *(np.asarray(getattr(limits, n)) for n in ("l_k", "u_k", "l_d", "u_d"))]
    )
    prob = _Problem(lam_c, b_a, np.concatenate([x0, xd]), float(zeta), constraint, bounds)
    if start is None:
        wcs, _ = _search(modal_form(lam_c, np.diag(k_axis), zeta), prob)
        it = _Iterate(
            v=np.log(k_axis),
            eq=code.astype(np.int8),
            jm=np.zeros((N_AXES, N_AXES)),
            jd=np.zeros((N_AXES, N_AXES)),
            have_jac=False,
            t_parts=np.ascontiguousarray([wc.t_local for wc in wcs]),
            c_parts=np.ascontiguousarray([wc.local_corner for wc in wcs]),
        )
    else:
        it = _Iterate(
            v=np.log(np.diagonal(start.K)).copy(),
            eq=start.limit.astype(np.int8),
            jm=start.sensitivity[0].copy(),
            jd=start.sensitivity[1].copy(),
            have_jac=True,
            t_parts=start.track[0].copy(),
            c_parts=start.track[1].copy(),
        )
    form, wcs, iterations, converged = _solve(prob, it)
    exact = wcs[0] if constraint == "exact" else modal_worst_case(form, prob.beta)
    axis_peak = None
    if compare:
        axis_peak = worst_case(lam_c, np.diag(k_axis), np.diag(d_axis), x0, xd).peak
    eq = it.eq
    rows = np.where((eq == NONE)[:, None], it.jm, np.eye(N_AXES))
    rows = np.where(np.isin(eq, (L_D, U_D))[:, None], it.jd, rows)
    return CoupledGains(
        K=np.diag(np.exp(it.v)),
        D=form.D,
        w=form.w,
        peak=exact.peak,
        t_peak=exact.t_peak,
        corner=exact.corner,
        feasible=np.asarray(exact.peak <= b_a * (1.0 + FEASIBLE_RTOL)),
        limit=np.where(eq == _HOLD, NONE, eq).astype(np.int8),
        axis_d=d_axis,
        axis_k=k_axis,
        axis_peak=axis_peak,
        jacobian=np.asarray(rows, np.float64),
        sensitivity=(it.jm, it.jd),
        track=(it.t_parts, it.c_parts),
        iterations=iterations,
        converged=converged,
    )
