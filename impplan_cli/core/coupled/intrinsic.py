"""Intrinsic damping in a coupled plan: the design is for the total damping, the controller
is commanded ``D_c = D - diag(d_intrinsic)``, which must stay symmetric positive definite.

The design gives the total ``D = 2 zeta Lambda # K`` (:mod:`.design`); the robot's own
damping ``diag(d_intrinsic)`` (N s/m, N m s/rad, per axis as ``impplan identify`` finds it)
supplies part of it, so the controller commands the rest. ``D_c`` is positive definite while
``mu = lambda_max(D^-1 diag(d_intrinsic)) < 1`` (the largest generalised eigenvalue). Where
it is not, the total damping is raised, and with it the stiffness, by scaling the design:
``K -> s K`` gives ``D -> sqrt(s) D`` (the geometric mean is homogeneous), and with
``sqrt(s) = mu (1 + FLOOR_MARGIN)`` the commanded damping is positive definite again.
Scaling ``K`` by ``s`` scales time by ``sqrt(s)``: from ``(x0, x0')`` the scaled loop goes
through the states the design's loop reaches from ``(x0, x0' / sqrt(s))``, so over the box
no peak rises (the guarantee holds on the total system, and the peaks are recomputed
exactly). Per axis the floor raises only the axis concerned (``d_total >= d_intrinsic``);
here the whole design stiffens together, which keeps its modes, so the guarantee needs no
new search.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import eigh

from impplan_cli.core.coupled.design import FEASIBLE_RTOL, CoupledGains
from impplan_cli.core.coupled.matrices import modal_form
from impplan_cli.core.coupled.peaks.search import GridSearch, Steps, Workspace, run
from impplan_cli.core.coupled.peaks.worst_case import modal_steps
from impplan_cli.core.planning.limits import Limits
from impplan_cli.core.planning.schedule import LIMIT_CODES

FLOOR_MARGIN = 1e-6
"""How far above the least scaling the floor goes, so that ``D_c`` is positive definite
rather than singular (relative)."""


def floor_scale(D: ArrayLike, d_intrinsic: ArrayLike) -> float:
    """The factor ``sqrt(s) >= 1`` by which the total damping ``D`` must grow for
    ``sqrt(s) D - diag(d_intrinsic)`` to be positive definite (1: it is already)."""
    d_int = np.asarray(d_intrinsic, np.float64)
    if not np.any(d_int > 0.0):
        return 1.0
    mu = float(eigh(np.diag(d_int), np.asarray(D, np.float64), eigvals_only=True)[-1])
    return 1.0 if mu < 1.0 / (1.0 + FLOOR_MARGIN) else mu * (1.0 + FLOOR_MARGIN)


def with_intrinsic(
    g: CoupledGains,
    lam: ArrayLike,
    b: ArrayLike,
    d_intrinsic: ArrayLike,
    *,
    beta: ArrayLike,
    zeta: float,
    limits: Limits,
) -> CoupledGains:
    """The design ``g`` (total damping) with the floor that keeps the commanded damping
    ``D - diag(d_intrinsic)`` positive definite.

    Args:
        g: The design for ``lam`` and ``b``.
        lam: (6, 6) the inertia it was designed for.
        b: (6,) its bounds, m / rad.
        d_intrinsic: (6,) intrinsic damping, N s/m / N m s/rad, >= 0.
        beta: (12,) the disturbance box ``(x0_max, xdot0_max)``.
        zeta: Damping ratio of the design.
        limits: The limits, whose upper ones the floor may cross (the axis is then
            infeasible, as per axis).

    Returns:
        ``g`` unchanged when the floor does not bind; else the scaled design, every axis
        marked ``d_intrinsic``, its exact peaks and feasibility.
    """
    return run(with_intrinsic_steps(g, lam, b, d_intrinsic, beta=beta, zeta=zeta, limits=limits))


def with_intrinsic_steps(
    g: CoupledGains,
    lam: ArrayLike,
    b: ArrayLike,
    d_intrinsic: ArrayLike,
    *,
    beta: ArrayLike,
    zeta: float,
    limits: Limits,
    workspace: Workspace | None = None,
) -> Steps[CoupledGains]:
    """:func:`with_intrinsic` in pieces of bounded cost (its search, :mod:`.peaks.search`, on the
    arrays of ``workspace`` when given)."""
    root = floor_scale(g.D, d_intrinsic)
    if root == 1.0:
        return g
    yield
    s = root * root
    K, D = s * g.K, root * g.D
    form = modal_form(np.asarray(lam, np.float64), K, zeta)
    yield
    grid = GridSearch(form, workspace=workspace)
    exact = yield from modal_steps(grid, np.asarray(beta, np.float64))
    yield
    rtol = 1.0 + FEASIBLE_RTOL
    within = (np.diagonal(K) <= np.asarray(limits.u_k) * rtol) & (
        np.diagonal(D) <= np.asarray(limits.u_d) * rtol
    )
    feasible = g.feasible & within & (exact.peak <= np.asarray(b, np.float64) * rtol)
    return dataclasses.replace(
        g,
        K=K,
        D=form.D,
        w=form.w,
        peak=exact.peak,
        t_peak=exact.t_peak,
        corner=exact.corner,
        feasible=np.asarray(feasible),
        limit=np.full(len(g.limit), LIMIT_CODES["d_intrinsic"], np.int8),
        scaling=None if g.scaling is None else g.scaling.scaled(root),
    )
