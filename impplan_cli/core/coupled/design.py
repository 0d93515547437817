"""Gains for the full coupled inertia: every axis within its bound, as soft as possible.

The stiffness stays per axis, ``K = diag(k)``, and the damping is the double
diagonalisation's ``D = 2 zeta Lambda # K`` (:mod:`.matrices`): every mode of the coupled
loop has damping ratio ``zeta`` (critically damped for 1), as the per-axis plan's axes have.
That leaves six numbers, the stiffnesses, and six conditions, one per axis:

- the axis' worst-case peak (:mod:`.peaks.worst_case`; the sum of the separate maxima with
  ``constraint="linear"``) equals its bound ``b``, or
- a limit holds it: ``k_i`` at ``l_k`` or ``u_k``, ``D_ii`` at ``l_d`` or ``u_d``. As per
  axis, a lower limit holds an axis whose peak is then below ``b``, an upper limit one whose
  peak is then above ``b`` (infeasible, the paper's Remark 2), and the upper limit wins when
  both are violated.

It starts from the per-axis plan (``d = kappa(b) m`` with ``m = Lambda_ii``, clipped by
:func:`~impplan_cli.core.planning.limits.clip_axis`, ``k = d^2 / (4 m zeta^2)``) and solves the
six conditions by Newton's method in ``log k`` (compiled, :mod:`.design_kernels`): each axis'
maximum is followed locally, the derivatives are in closed form (:mod:`.jacobian_kernels`),
and the exact global worst case confirms the result (the iteration resumes from the
new maximum when another one took over). For a diagonal ``Lambda`` the per-axis plan already
meets every condition and is returned unchanged. "As soft as possible" is meant axis by axis:
no stiffness can be lowered alone without its axis going above its bound (or its gains below
a lower limit); it is not the minimum of one cost over all six stiffnesses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.coupled import design_kernels
from impplan_cli.core.coupled.jacobian_kernels import jacobian_into
from impplan_cli.core.coupled.matrices import N_AXES, check_matrix, modal_form
from impplan_cli.core.coupled.peaks.search import CHUNK, GridSearch, Steps, Workspace, run
from impplan_cli.core.coupled.peaks.worst_case import WorstCase, modal_steps, split_box, worst_case
from impplan_cli.core.coupled.per_axis import per_axis_steps
from impplan_cli.core.planning.limits import Limits, check_positive, six
from impplan_cli.core.planning.peaks import Constraint, check_zeta
from impplan_cli.core.planning.schedule import LIMIT_CODES
from impplan_cli.errors import ConfigError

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


@dataclass(frozen=True)
class Scaling:
    """A design's worst case split into the box's position and velocity parts.

    Scaling every modal frequency by ``s >= 1`` (``K -> s^2 K``, ``D -> s D``, the mode
    shapes and damping ratios kept) maps the responses from an initial position to
    ``Phi^x(s t)`` and from an initial velocity to ``Phi^v(s t) / s``, so each axis' worst
    case becomes ``max_t [A_i(t) + B_i(t) / s] <= a_i + b_i / s``.

    Attributes:
        a: (6,) ``max_t sum_k |Phi^x_ik(t)| x0_max_k`` (at least ``x0_max``, its value at 0),
            m / rad.
        b: (6,) ``max_t sum_k |Phi^v_ik(t)| xdot0_max_k``, m / rad.
        t: (2, 6) the times of the two parts' largest maxima after 0 (NaN: none), s, to
            follow them as the inertia changes.
        corner: (2, 6, 12) their sign patterns.
    """

    a: FloatArray
    b: FloatArray
    t: FloatArray
    corner: FloatArray

    def scaled(self, root: float) -> Scaling:
        """The parts of the design with every modal frequency times ``root``."""
        return Scaling(a=self.a, b=self.b / root, t=self.t / root, corner=self.corner)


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
        scaling: The worst case split into the box's parts (when asked for), or None.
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
    scaling: Scaling | None = None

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


def _search(grid: GridSearch, prob: _Problem) -> Steps[tuple[WorstCase, ...]]:
    """The global worst case(s) of the measure (two parts for ``linear``), in pieces."""
    if prob.constraint == "exact":
        return ((yield from modal_steps(grid, prob.beta)),)
    x_part, v_part = split_box(prob.beta)
    return (yield from modal_steps(grid, x_part)), (yield from modal_steps(grid, v_part))


def _new_form() -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    n = N_AXES
    return np.empty(n), np.empty((n, n)), np.empty((n, n)), np.empty((n, n, n)), np.empty((n, n))


def _solve(
    prob: _Problem, it: _Iterate, chunk: int, workspace: Workspace | None = None
) -> Steps[tuple[GridSearch, tuple[WorstCase, ...], int, bool]]:
    """Newton's method with the maxima followed (compiled, a piece per Newton step),
    each result confirmed by the global search; when another maximum has taken over, the
    iteration resumes from it."""
    linear = prob.constraint == "linear"
    total = 0
    for _ in range(_RESTARTS):
        form_arrays = _new_form()
        measure = np.empty(N_AXES)
        state = np.array([0, int(it.have_jac), 0], dtype=np.int64)
        budget = 0  # the first piece only measures the starting point
        while True:
            code = design_kernels.newton_chunk(
                prob.lam, prob.zeta, prob.beta, linear, prob.bounds, it.v, it.eq, it.jm,
                it.jd, it.t_parts, it.c_parts, form_arrays, measure, _MAX_ITER, TOL, state,
                budget,
            )  # fmt: skip
            budget = 1
            if code != design_kernels.MORE:
                break
            yield
        used, converged = int(state[0]), code == design_kernels.CONVERGED
        total += used
        form = modal_form(prob.lam, np.diag(np.exp(it.v)), prob.zeta)
        yield
        grid = GridSearch(form, chunk, workspace)
        yield
        wcs = yield from _search(grid, prob)
        yield
        it.t_parts = np.ascontiguousarray([wc.t_local for wc in wcs])
        it.c_parts = np.ascontiguousarray([wc.local_corner for wc in wcs])
        # the measure from the global search's maxima: are the conditions still met?
        again = np.empty(N_AXES)
        t_new = np.empty_like(it.t_parts)
        at_v = _new_form()
        design_kernels.measure_into(
            prob.lam, it.v, prob.zeta, prob.beta, linear, it.t_parts, it.c_parts, at_v, again,
            t_new,
        )  # fmt: skip
        yield
        r = np.empty(N_AXES)
        design_kernels.residual_into(it.eq, it.v, again, grid.form.D, prob.bounds, r)
        jacobian_into(  # the derivatives at the result (the design's sensitivity)
            it.v, prob.zeta, prob.beta, linear, t_new, at_v, again, it.jm, it.jd
        )
        it.have_jac = True
        if not converged or np.max(np.abs(r)) <= TOL:
            return grid, wcs, total, converged and bool(np.max(np.abs(r)) <= TOL)
        yield
    return grid, wcs, total, False


def scaling_of(lo: WorstCase, hi: WorstCase, beta: FloatArray) -> Scaling:
    """The :class:`Scaling` of a design from its position part ``lo`` and velocity part
    ``hi`` (the two searches of the box's halves)."""
    return Scaling(
        a=np.maximum(lo.peak, beta[:N_AXES]),
        b=hi.peak.copy(),
        t=np.stack([lo.t_local, hi.t_local]),
        corner=np.stack([lo.local_corner, hi.local_corner]),
    )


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
    scaling: bool = False,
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
        scaling: Also split the worst case into the box's position and velocity parts
            (:class:`Scaling`, two more searches on the same grid).

    Returns:
        The gains, their guaranteed peaks, and the per-axis plan they replace.

    Raises:
        ConfigError: Malformed inputs, or a per-axis plan without finite positive gains.
    """
    return run(
        design_steps(
            lam, b, x0_max=x0_max, xdot0_max=xdot0_max, limits=limits,
            constraint=constraint, zeta=zeta, compare=compare, start=start, scaling=scaling,
        )
    )  # fmt: skip


def design_steps(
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
    scaling: bool = False,
    chunk: int = CHUNK,
) -> Steps[CoupledGains]:
    """:func:`design_gains` in pieces of bounded cost: a generator that yields after each
    Newton step and piece of a search (:mod:`.peaks.search`, ``chunk`` grid points),
    the design its value. The online planner advances it once per control step; the
    inputs are checked before the first piece.
    """
    check_zeta(zeta)
    if constraint not in ("exact", "linear"):
        raise ConfigError("unknown constraint", value=constraint, hint="use exact or linear")
    lam_c = check_matrix(lam, "Lambda")
    b_a = check_positive(six(b, "b"), "b")
    x0 = check_positive(six(x0_max, "x0_max"), "x0_max", strict=False)
    xd = check_positive(six(xdot0_max, "xdot0_max"), "xdot0_max", strict=False)
    return (
        yield from checked_steps(
            lam_c, b_a, x0, xd, limits or Limits(), constraint=constraint, zeta=float(zeta),
            compare=compare, start=start, scaling=scaling, chunk=chunk,
        )
    )  # fmt: skip


def checked_steps(
    lam_c: FloatArray,
    b_a: FloatArray,
    x0: FloatArray,
    xd: FloatArray,
    limits: Limits,
    *,
    constraint: Constraint,
    zeta: float,
    compare: bool,
    start: CoupledGains | None,
    scaling: bool,
    chunk: int = CHUNK,
    scalar: bool = False,
    workspace: Workspace | None = None,
) -> Steps[CoupledGains]:
    """:func:`design_steps` on inputs already checked (``lam_c`` symmetric positive
    definite, ``b_a > 0``, ``x0, xd >= 0``, float arrays); ``scalar``: the per-axis plan's
    damping per axis in plain Python (:func:`per_axis_steps`); ``workspace``: the search's
    arrays to reuse (:class:`~.peaks.search.Workspace`)."""
    d_axis, k_axis, code = yield from per_axis_steps(
        lam_c, b_a, x0, xd, limits, constraint, zeta, scalar
    )
    yield
    bounds = np.stack(
        [b_a, *(np.asarray(getattr(limits, n)) for n in ("l_k", "u_k", "l_d", "u_d"))]
    )
    yield
    prob = _Problem(lam_c, b_a, np.concatenate([x0, xd]), float(zeta), constraint, bounds)
    if start is None:
        wcs = yield from _search(GridSearch(modal_form(lam_c, np.diag(k_axis), zeta), chunk), prob)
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
    yield
    grid, wcs, iterations, converged = yield from _solve(prob, it, chunk, workspace)
    yield
    form = grid.form
    exact = wcs[0] if constraint == "exact" else (yield from modal_steps(grid, prob.beta))
    parts = None
    if scaling:
        if constraint == "linear":
            parts = scaling_of(wcs[0], wcs[1], prob.beta)
        else:
            x_part, v_part = split_box(prob.beta)
            lo = yield from modal_steps(grid, x_part)
            yield
            hi = yield from modal_steps(grid, v_part)
            yield
            parts = scaling_of(lo, hi, prob.beta)
    yield
    axis_peak = None
    if compare:
        axis_peak = worst_case(lam_c, np.diag(k_axis), np.diag(d_axis), x0, xd).peak
    eq = it.eq
    rows = np.where((eq == NONE)[:, None], it.jm, np.eye(N_AXES))
    rows = np.where(((eq == L_D) | (eq == U_D))[:, None], it.jd, rows)
    yield
    feasible = np.asarray(exact.peak <= b_a * (1.0 + FEASIBLE_RTOL))
    limit = np.where(eq == _HOLD, NONE, eq).astype(np.int8)
    K = np.diag(np.exp(it.v))
    yield
    return CoupledGains(
        K=K,
        D=form.D,
        w=form.w,
        peak=exact.peak,
        t_peak=exact.t_peak,
        corner=exact.corner,
        feasible=feasible,
        limit=limit,
        axis_d=d_axis,
        axis_k=k_axis,
        axis_peak=axis_peak,
        jacobian=np.asarray(rows, np.float64),
        sensitivity=(it.jm, it.jd),
        track=(it.t_parts, it.c_parts),
        iterations=iterations,
        converged=converged,
        scaling=parts,
    )
