"""The output-error refinement of an axis's mass and damping (:func:`fit_output_error`).

Every trial's closed-form response is fitted to its measured positions: one ``m`` and one
``d_intrinsic`` shared by all trials minimise the sum of squared position residuals, with
each trial's initial position and velocity solved for exactly at every step (variable
projection). The minimisation is Levenberg-Marquardt over ``log m`` (which keeps the mass
positive without bounds) and ``d_intrinsic`` on the normal equations of the projected
Jacobian, which numpy builds for all trials at once (:func:`evaluate`): with two unknowns,
nothing of the size of the samples is left to factorise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from impplan_cli.core.dynamics.free_response import Segments, decaying_cos_sin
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

SERIES = 1e-2
"""Below this ``|s| t²`` the s-derivative of S is taken from its power series (as
:func:`impplan_cli.core.dynamics.free_response.basis_derivatives` does)."""

_LOG_MAX = math.log(np.finfo(np.float64).max)
"""The largest ``log m`` whose ``exp`` is finite."""

TINY = np.finfo(np.float64).tiny
"""The determinant of a trial's 2 x 2 system when it is exactly zero (no spread)."""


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


@np.errstate(divide="ignore", invalid="ignore", over="ignore")  # (a step too far: inf cost)
def evaluate(
    p: TrialSet,
    m: float,
    d: float,
    *,
    fit_mass: bool = True,
    fitted: bool = False,
    jacobian: bool = True,
) -> Evaluation:
    """The responses of ``p`` under mass ``m`` and intrinsic damping ``d``, with the normal
    equations of the output error (see :class:`Evaluation`; ``normal`` is (0, 0) without
    ``jacobian``).

    Trial j is a free response of ``m x'' + (d + d_c[j]) x' + k[j] x = 0``: its
    ``h0 = e^{-σt} (C + σ S)`` and ``h1 = e^{-σt} S`` are those of
    :func:`~impplan_cli.core.dynamics.free_response.basis`, for all trials at once.
    """
    seg, x = p.seg, p.x
    counts = seg.counts
    sigma = (d + p.dc_trial) / (2.0 * m)  # (J,)
    s = p.k_trial / m - sigma * sigma
    sigma_n = np.repeat(sigma, counts)
    e, ec, es = decaying_cos_sin(sigma_n, np.repeat(s, counts), p.t)
    h0 = sigma_n * es
    h0 += ec
    basis = _Basis(seg, h0, es)
    c0, c1 = basis.fit(x)
    fit = basis.combine(c0, c1)
    r = x - fit
    ssr = seg.sums(r * r)
    cost = float(ssr.sum())
    normal = np.empty((0, 0))
    if jacobian:
        normal = _normal_equations(p, m, sigma, s, (e, ec, es), basis, (c0, c1), fit, r)
        if not fit_mass:
            normal = normal[1:, 1:]
    return Evaluation(
        cost if math.isfinite(cost) else math.inf,
        normal,
        np.column_stack([c0, c1]),
        np.column_stack([ssr, p.x_sums]),
        fit if fitted else np.empty(0),
    )


class _Basis:
    """Each trial's ``h0``, ``h1`` (N,) and the least-squares fits by them, per trial."""

    def __init__(self, seg: Segments, h0: FloatArray, h1: FloatArray) -> None:
        self.seg, self.h0, self.h1 = seg, h0, h1
        g00, g01, g11 = seg.sums(h0 * h0), seg.sums(h0 * h1), seg.sums(h1 * h1)
        det = g00 * g11 - g01 * g01
        det[det == 0.0] = TINY  # (a trial without spread)
        self.g00, self.g01, self.g11, self.det = g00, g01, g11, det

    def fit(self, v: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(J,) each, per trial the ``(a, b)`` of the least-squares ``a h0 + b h1`` to ``v``."""
        b0, b1 = self.seg.sums(self.h0 * v), self.seg.sums(self.h1 * v)
        g00, g01, g11, det = self.g00, self.g01, self.g11, self.det
        return (g11 * b0 - g01 * b1) / det, (g00 * b1 - g01 * b0) / det

    def combine(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """(N,) ``a h0 + b h1`` with ``a``, ``b`` (J,) per trial."""
        counts = self.seg.counts
        out = np.repeat(a, counts) * self.h0
        out += np.repeat(b, counts) * self.h1
        return out


def _normal_equations(
    p: TrialSet,
    m: float,
    sigma: FloatArray,
    s: FloatArray,
    exps: tuple[FloatArray, FloatArray, FloatArray],
    basis: _Basis,
    coef: tuple[FloatArray, FloatArray],
    fit: FloatArray,
    r: FloatArray,
) -> FloatArray:
    """(2, 3) ``JᵀJ`` and ``Jᵀr`` of the projected Jacobian with respect to ``(m, d)``.

    The response ``x0 h0 + xdot0 h1`` moves along ``σ`` by ``A = x0 e^{-σt} S - t fit`` and
    along ``s`` by ``B = (σ x0 + xdot0) e^{-σt} ∂S/∂s - x0 t e^{-σt} S / 2`` (the derivatives
    of :func:`~impplan_cli.core.dynamics.free_response.basis_derivatives`); m and d move
    ``σ = d/2m`` and ``s = k/m - σ²`` by per-trial factors, so a column of the Jacobian is
    ``-(∂σ (A - PA) + ∂s (B - PB))``, ``P`` the least-squares fit by the trial's ``h0``, ``h1``
    (Kaufman's variable projection, the initial conditions projected out).
    """
    e, ec, es = exps
    c0, c1 = coef
    counts = p.seg.counts
    t = p.t
    s_n = np.repeat(s, counts)
    # e^{-σt} ∂S/∂s = e^{-σt} (t C - S) / (2 s), from its series where that cancels.
    with np.errstate(divide="ignore", invalid="ignore"):
        eq = (t * ec - es) / (2.0 * s_n)
    small = np.flatnonzero(np.abs(s_n) * t * t < SERIES)
    if small.size:
        ts, ss = t[small], s_n[small]
        t3 = ts * ts * ts
        eq[small] = e[small] * (
            -t3 / 6.0 + ss * t3 * ts * ts / 60.0 - ss * ss * t3 * ts**4 / 1680.0
        )
    c0_n = np.repeat(c0, counts)
    along_sigma = c0_n * es
    along_sigma -= t * fit
    along_s = np.repeat(sigma * c0 + c1, counts) * eq
    along_s -= 0.5 * c0_n * (t * es)
    for v in (along_sigma, along_s):
        v -= basis.combine(*basis.fit(v))
    # ∂σ/∂m = -σ/m, ∂σ/∂d = 1/(2m), ∂s/∂m = (2σ² - k/m)/m, ∂s/∂d = -σ/m (per trial).
    ds_dd = np.repeat(-sigma / m, counts)
    jm = ds_dd * along_sigma  # (∂σ/∂m = ∂s/∂d)
    jm += np.repeat((2.0 * sigma * sigma - p.k_trial / m) / m, counts) * along_s
    jd = (0.5 / m) * along_sigma
    jd += ds_dd * along_s
    a00, a01, a11 = _dot(jm, jm), _dot(jm, jd), _dot(jd, jd)
    return np.array([[a00, a01, -_dot(jm, r)], [a01, a11, -_dot(jd, r)]])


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
        log_m = float(theta[0])
        return (math.exp(log_m) if log_m < _LOG_MAX else math.inf), float(theta[1])

    lowest: list[tuple[float, float, Evaluation]] = []  # the lowest cost's: where LM stands

    def at(theta: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        m, d = params(theta)
        if not (0.0 < m < math.inf):  # (a step to an overflowing or a vanishing mass)
            return math.inf, np.zeros((len(theta), len(theta))), np.zeros(len(theta))
        ev = evaluate(p, m, d, fit_mass=not fixed, fitted=True)
        if not lowest or ev.cost < lowest[0][2].cost:
            lowest[:] = [(m, d, ev)]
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
    if lowest and lowest[0][:2] == (m, d):  # (LM ends where it stands: the lowest cost)
        ev = lowest[0][2]
    else:
        ev = evaluate(p, m, d, fit_mass=not fixed, fitted=True)
    n_par = len(theta0) + 2 * p.seg.n
    dof = max(p.n - n_par, 1)
    sigma2 = ev.cost / dof
    jtj = ev.normal[:, :-1]
    if np.isfinite(jtj).all():
        cov_theta = np.asarray(sigma2 * np.linalg.pinv(jtj), dtype=float)
    else:  # (no finite response near the start: nothing to say)
        cov_theta = np.full(jtj.shape, np.nan)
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


def _dot(a: FloatArray, b: FloatArray) -> float:
    """``a · b`` of two tall vectors without BLAS: memory-bound, and BLAS's threads would only
    add their start-up (and, on a busy machine, much waiting) to it."""
    return float(np.einsum("i,i->", a, b))


def _norm(v: FloatArray) -> float:
    return float(math.sqrt(float(v @ v)))


def predict(
    trials: Sequence[FreeResponse], *, m: float, d_intrinsic: float
) -> tuple[FloatArray, ...]:
    """Each trial's response under (m, d_intrinsic), from its least-squares initial conditions."""
    p = TrialSet(trials)
    return p.split(evaluate(p, m, d_intrinsic, fitted=True, jacobian=False).fitted)
