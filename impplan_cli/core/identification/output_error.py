"""The output-error refinement of an axis's mass and damping (:func:`fit_output_error`).

Every trial's closed-form response is fitted to its measured positions: one ``m`` and one
``d_intrinsic`` shared by all trials minimise the sum of squared position residuals, with
each trial's initial position and velocity solved for exactly at every step (variable
projection). The minimisation is Levenberg-Marquardt over ``log m`` (which keeps the mass
positive without bounds) and ``d_intrinsic`` on the normal equations of the projected
Jacobian, which one compiled pass over the samples builds
(:mod:`impplan_cli.core.identification.output_error_kernels`): with two unknowns, nothing of
the size of the samples is left to factorise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from impplan_cli.core.identification import output_error_kernels
from impplan_cli.core.identification.estimators import (
    Estimate,
    FloatArray,
    FreeResponse,
    TrialSet,
    _estimate,
    _positive_mass,
)

TOLERANCE = 1e-12
"""Convergence: the relative change of the cost, of the (scaled) unknowns, or the cosine
between the residual and a Jacobian column, below which the refinement stops."""

MAX_EVALUATIONS = 200
"""Evaluations of the responses after which the refinement stops, converged or not."""


@dataclass(frozen=True, eq=False)
class Evaluation:
    """The responses of a trial set at one ``(m, d_intrinsic)``.

    Attributes:
        cost: ``Σ r²`` over all samples, ``r = x - fitted`` (inf where not finite).
        normal: (P, P + 1) ``JᵀJ`` and ``Jᵀr`` of the projected Jacobian with respect to
            ``(m, d_intrinsic)`` (P = 2), or to ``d_intrinsic`` alone (P = 1).
        coef: (J, 2) each trial's least-squares initial position and velocity.
        sums: (J, 3) per trial ``Σ r²``, ``Σ x``, ``Σ x²``.
        fitted: (N,) the responses, or empty when not asked for.
    """

    cost: float
    normal: FloatArray
    coef: FloatArray
    sums: FloatArray
    fitted: FloatArray


def evaluate(
    p: TrialSet, m: float, d: float, *, fit_mass: bool = True, fitted: bool = False
) -> Evaluation:
    """The responses of ``p`` under mass ``m`` and intrinsic damping ``d``, with the normal
    equations of the output error (see :class:`Evaluation`)."""
    seg = p.seg
    j = seg.n
    size = 2 if fit_mass else 1
    normal = np.empty((size, size + 1))
    coef = np.empty((j, 2))
    sums = np.empty((j, 3))
    out = np.empty(p.n if fitted else 0)
    output_error_kernels.projected_fit_into(
        p.t,
        p.x,
        p.k_trial,
        float(d) + p.dc_trial,
        seg.starts,
        seg.counts,
        float(m),
        fit_mass,
        coef,
        normal,
        sums,
        out,
    )
    cost = float(sums[:, 0].sum())
    return Evaluation(cost if math.isfinite(cost) else math.inf, normal, coef, sums, out)


def fit_output_error(
    trials: Sequence[FreeResponse],
    *,
    start: Estimate,
    mass: float | None = None,
    trial_set: TrialSet | None = None,
) -> Estimate:
    """The output-error refinement: simulated responses fitted to the measured positions.

    Args:
        trials: Free responses with known k.
        start: The estimate to start from (normally :func:`fit_linear`'s).
        mass: Fix the mass and fit ``d_intrinsic`` only.
    """
    p = trial_set or TrialSet(trials)
    fixed = mass is not None
    m_start = float(mass) if mass is not None else _positive_mass(start.m, p)
    d_start = float(start.d_intrinsic) if math.isfinite(start.d_intrinsic) else 0.0
    # Unknowns: log m (keeps m positive without bounds) and d; d only with a fixed mass.
    theta0 = np.array([d_start]) if fixed else np.array([math.log(m_start), d_start])
    d_scale = max(abs(d_start), 0.01 * 2.0 * math.sqrt(float(np.mean(p.k_trial)) * m_start))
    if not (math.isfinite(d_scale) and d_scale > 0):
        d_scale = 1.0

    def params(theta: FloatArray) -> tuple[float, float]:
        if fixed:
            return m_start, float(theta[0])
        return math.exp(float(theta[0])), float(theta[1])

    def at(theta: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        m, d = params(theta)
        ev = evaluate(p, m, d, fit_mass=not fixed)
        a, g = ev.normal[:, :-1], ev.normal[:, -1]
        if not fixed:  # ∂/∂ log m = m ∂/∂m
            scale = np.array([m, 1.0])
            a, g = a * np.outer(scale, scale), g * scale
        return ev.cost, a, g

    cap = MAX_EVALUATIONS
    theta, nfev = levenberg_marquardt(
        at, theta0, x_scale=np.array([d_scale] if fixed else [1.0, d_scale]), max_nfev=cap
    )
    m, d = params(theta)
    ev = evaluate(p, m, d, fit_mass=not fixed, fitted=True)
    n_par = len(theta0) + 2 * p.seg.n
    dof = max(p.n - n_par, 1)
    sigma2 = ev.cost / dof
    cov_theta = np.asarray(sigma2 * np.linalg.pinv(ev.normal[:, :-1]), dtype=float)
    x0, v0 = ev.coef[:, 0], ev.coef[:, 1]
    est = _estimate(
        p, "output_error", m, d, cov_theta, fixed, x0, v0, ev.fitted, sigma2, dof, nfev, ev.sums
    )
    return replace(est, converged=nfev < cap)  # (else: stopped at the cap)


def levenberg_marquardt(
    at: Callable[[FloatArray], tuple[float, FloatArray, FloatArray]],
    theta0: FloatArray,
    *,
    x_scale: FloatArray,
    tol: float = TOLERANCE,
    max_nfev: int = MAX_EVALUATIONS,
) -> tuple[FloatArray, int]:
    """Minimise ``Σ r(θ)²`` from ``theta0`` given its normal equations; returns ``θ`` and
    the evaluations made.

    ``at(θ)`` returns ``Σ r²``, ``JᵀJ`` and ``Jᵀr`` (``J = ∂r/∂θ``; inf for a point where the
    residual is not finite). Steps solve ``(JᵀJ + μ D⁻²) δ = -Jᵀr`` with ``D`` the unknowns'
    scales ``x_scale`` and ``μ = λ max(diag(D JᵀJ D))`` (Gauss-Newton at ``λ = 0``, where it
    starts; a step that does not lower the cost is retried with a larger ``λ``). It stops,
    as MINPACK's ``lmder`` does, when a step changes the cost by a relative ``tol`` or less
    (both as predicted and as found), changes the scaled unknowns by a relative ``tol`` or
    less, or when the residual is orthogonal to every Jacobian column to a cosine of
    ``tol``; or after ``max_nfev`` evaluations.
    """
    theta = np.asarray(theta0, dtype=float).copy()
    cost, a, g = at(theta)
    nfev = 1
    if not math.isfinite(cost):
        return theta, nfev
    x_scale = np.asarray(x_scale, dtype=float)
    scale2 = x_scale**2
    lam = 0.0
    while nfev < max_nfev:
        diag = np.diag(a)
        if cost == 0.0 or _orthogonal(g, diag, cost, tol):
            break
        try:
            # λ relative to the largest diagonal element of the scaled JᵀJ.
            damping = lam * float((diag * scale2).max()) / scale2
            step = np.linalg.solve(a + np.diag(damping), -g)
        except np.linalg.LinAlgError:
            step = np.full_like(theta, np.nan)
        if not np.all(np.isfinite(step)):
            if lam > 1e12:
                break
            lam = max(10.0 * lam, 1e-6)
            continue
        predicted = -(2.0 * float(g @ step) + float(step @ a @ step))  # of Σ r², model's
        trial = theta + step
        small_x = _norm(step / x_scale) <= tol * _norm(trial / x_scale)
        new_cost, new_a, new_g = at(trial)
        nfev += 1
        if new_cost < cost:
            actual = (cost - new_cost) / cost
            theta, cost, a, g = trial, new_cost, new_a, new_g
            if (actual <= tol and abs(predicted) / cost <= tol) or small_x:
                break
            lam = 0.0 if lam < 1e-6 else lam / 10.0
        else:
            # No lower cost within rounding of this point: a step this small, or one the
            # model says gains nothing, cannot find one.
            if small_x or abs(predicted) <= tol * cost:
                break
            lam = max(10.0 * lam, 1e-6)
    return theta, nfev


def _orthogonal(g: FloatArray, diag: FloatArray, cost: float, tol: float) -> bool:
    """Whether ``|cos|`` between the residual and every Jacobian column is at most ``tol``."""
    norms = np.sqrt(np.maximum(diag, 0.0) * cost)
    with np.errstate(divide="ignore", invalid="ignore"):
        cosines = np.where(norms > 0, np.abs(g) / norms, 0.0)
    return bool(cosines.max() <= tol)


def _norm(v: FloatArray) -> float:
    return float(math.sqrt(float(v @ v)))


def predict(
    trials: Sequence[FreeResponse], *, m: float, d_intrinsic: float
) -> tuple[FloatArray, ...]:
    """Each trial's response under (m, d_intrinsic), from its least-squares initial conditions."""
    p = TrialSet(trials)
    return p.split(evaluate(p, m, d_intrinsic, fit_mass=False, fitted=True).fitted)
