"""The two estimators of an axis's intrinsic mass and damping, on free responses.

Each trial is a free response of ``m x'' + d_intrinsic x' + k x = 0`` with ``k`` known.
One ``m`` and one ``d_intrinsic`` are shared by all trials; each trial has its own initial
position and velocity (docs/identify.md):

1. :func:`fit_linear` needs no initial guess. Integrating the ODE twice from the start of
   a window and dividing by ``m`` gives an equation linear in ``d/m``, ``1/m`` and two
   per-window unknowns; positions are integrated, never differentiated. Solved with
   :func:`numpy.linalg.lstsq` after projecting the per-window unknowns out.
2. :func:`impplan_cli.core.identification.output_error.fit_output_error` simulates every
   trial's closed-form response and minimises the position residual over ``m`` and ``d``,
   starting from (1). The initial conditions, linear in the response, are solved for
   exactly at every step (variable projection).

This module holds (1) and what both share: the trials laid end to end (:class:`TrialSet`)
and the estimate (:class:`Estimate`).

Confidence intervals are 95 %, t-distribution, from the residual variance; those of the
linear estimator propagate white position noise through the integrals (a sandwich
estimate), since its equation residual is integrated noise, not white.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.dynamics.free_response import (
    Segments,
    basis,
    damping_ratio,
    natural_frequency,
)
from impplan_cli.core.identification import integrated
from impplan_cli.core.identification.student_t import t_quantile
from impplan_cli.errors import InputError

FloatArray = NDArray[np.float64]

WINDOW_PERIODS = 1.0
"""The linear estimator restarts its integrals every this many natural periods."""

MIN_WINDOW = 8
"""Fewest samples in one integration window."""

MAX_EVALUATIONS = 200
"""Function evaluations of the output-error refinement at most (it starts from the linear
estimate and needs some tens); an estimate that stops at the cap says so
(:attr:`Estimate.converged`)."""


class FreeResponse(Protocol):
    """One trial: ``t`` (n,) s from its start, ``x`` (n,) position error, ``k`` stiffness;
    an attribute ``d_c``, where it has one, is the controller's damping gain (0 without, as
    in the classic protocol): the trial is a free response of
    ``m x'' + (d_intrinsic + d_c) x' + k x = 0``."""

    @property
    def t(self) -> FloatArray: ...

    @property
    def x(self) -> FloatArray: ...

    @property
    def k(self) -> float: ...


@dataclass(frozen=True, eq=False)
class TrialData:
    """A free response as plain arrays (satisfies :class:`FreeResponse`).

    Attributes:
        t: (n,) s from the trial's start.
        x: (n,) position error, m (rad on rotational axes).
        k: Stiffness of the trial, N/m (N m/rad).
        d_c: The controller's damping gain in the trial, N s/m (N m s/rad).
    """

    t: FloatArray
    x: FloatArray
    k: float
    d_c: float = 0.0


@dataclass(frozen=True)
class Implied:
    """What an estimate implies for one stiffness value.

    Attributes:
        k: Stiffness, N/m (N m/rad).
        zeta: Damping ratio ``d_intrinsic / (2 sqrt(k m))``, and its 95 % interval.
        omega_n: Natural frequency ``sqrt(k / m)``, rad/s, and its 95 % interval.
    """

    k: float
    zeta: float
    zeta_ci95: tuple[float, float]
    omega_n: float
    omega_n_ci95: tuple[float, float]


@dataclass(frozen=True)
class CrossValidation:
    """Leave-one-stiffness-out prediction.

    Attributes:
        fit_percent: NRMSE fit of all held-out predictions together, %.
        by_k: ``(k, fit %, m, d_intrinsic)`` of each fold: the held-out stiffness, the fit
            of its trials predicted by the estimate from the other stiffness values, and that
            estimate.
    """

    fit_percent: float
    by_k: tuple[tuple[float, float, float, float], ...]


@dataclass(frozen=True, eq=False)
class Estimate:
    """One estimator's result for one axis.

    Attributes:
        method: ``linear`` or ``output_error``.
        m: Mass, kg (kg m²); fixed when ``m_fixed``.
        d_intrinsic: Intrinsic damping, N s/m (N m s/rad).
        m_ci95, d_intrinsic_ci95: 95 % confidence intervals.
        cov: Covariance of (m, d_intrinsic); zero row and column for a fixed mass.
        m_fixed: The mass was given, not fitted.
        x0, xdot0: (J,) each trial's initial position and velocity in this estimate.
        response: (N,) every trial's simulated response from those initial conditions, the
            trials end to end (``bounds`` their sample ranges); :attr:`fitted` cuts it.
        trial_fit_percent: (J,) NRMSE fit per trial, %.
        fit_percent: NRMSE fit of all trials together, %.
        sigma: Standard deviation of the position residual, m (rad).
        dof: Residual degrees of freedom.
        nfev: Function evaluations (output error) or None.
        converged: False where the output-error refinement stopped at its cap of
            :data:`MAX_EVALUATIONS` function evaluations before its tolerances held.
        cv: Leave-one-stiffness-out cross-validation, or None when not possible.
    """

    method: str
    m: float
    d_intrinsic: float
    m_ci95: tuple[float, float]
    d_intrinsic_ci95: tuple[float, float]
    cov: tuple[tuple[float, float], tuple[float, float]]
    m_fixed: bool
    x0: FloatArray
    xdot0: FloatArray
    response: FloatArray
    bounds: Sequence[tuple[int, int]]
    trial_fit_percent: FloatArray
    fit_percent: float
    sigma: float
    dof: int
    nfev: int | None = None
    converged: bool = True
    cv: CrossValidation | None = None

    @cached_property
    def fitted(self) -> tuple[FloatArray, ...]:
        """Each trial's simulated response (views of :attr:`response`)."""
        return tuple(self.response[a:b] for a, b in self.bounds)

    def residuals(self, trials: Sequence[FreeResponse]) -> tuple[FloatArray, ...]:
        """Measured minus fitted, per trial."""
        return tuple(
            np.asarray(tr.x - f, dtype=float) for tr, f in zip(trials, self.fitted, strict=True)
        )

    def implied(self, k: float) -> Implied:
        """Damping ratio and natural frequency at stiffness ``k``, with delta-method intervals."""
        m, d = self.m, self.d_intrinsic
        cov = np.asarray(self.cov)
        tq = _t_quantile(self.dof)
        zeta = damping_ratio(m, d, k)
        wn = natural_frequency(m, k)
        g_zeta = np.array([-zeta / (2.0 * m), 1.0 / (2.0 * np.sqrt(k * m))])
        g_wn = np.array([-wn / (2.0 * m), 0.0])
        hz = tq * float(np.sqrt(max(g_zeta @ cov @ g_zeta, 0.0)))
        hw = tq * float(np.sqrt(max(g_wn @ cov @ g_wn, 0.0)))
        return Implied(float(k), zeta, (zeta - hz, zeta + hz), wn, (wn - hw, wn + hw))


def fit_percent(y: FloatArray, y_hat: FloatArray) -> float:
    """NRMSE fit ``100 (1 - ||y - ŷ|| / ||y - mean(y)||)``, %; 100 is a perfect fit."""
    y, y_hat = np.asarray(y, dtype=float), np.asarray(y_hat, dtype=float)
    spread = float(np.sqrt(_sumsq(y - y.mean())))
    if spread == 0.0:
        return float("nan")
    return 100.0 * (1.0 - float(np.sqrt(_sumsq(y - y_hat))) / spread)


# -- the two estimators ------------------------------------------------------------------


class TrialSet:
    """The trials of one axis laid end to end (shared by the estimators of one fit)."""

    def __init__(self, trials: Sequence[FreeResponse]) -> None:
        if not trials:
            raise InputError("no trials to fit")
        raw_t = [tr.t for tr in trials]
        counts = [len(t) for t in raw_t]
        self.seg = Segments.from_counts(counts)
        self.t = np.concatenate(raw_t, dtype=np.float64)
        t0 = self.t[self.seg.starts]
        if t0.any():
            self.t -= np.repeat(t0, counts)  # from each trial's start
        self.x = np.concatenate([tr.x for tr in trials], dtype=np.float64)
        self.k_trial = np.array([float(tr.k) for tr in trials])
        self.k_positive = bool(self.k_trial.min() > 0)  # (False for a NaN)
        self.dc_trial = np.array([float(getattr(tr, "d_c", 0.0)) for tr in trials])
        self.damped = bool(self.dc_trial.any())
        if not _all_finite(self.dc_trial):
            raise InputError("a trial's controller damping is not finite", value=self.dc_trial)
        if not (_all_finite(self.x) and _all_finite(self.t)):
            raise InputError("a trial has NaN or infinite samples", hint="reject it first")

    @property
    def n(self) -> int:
        return len(self.t)

    @cached_property
    def k(self) -> FloatArray:
        """(N,) each sample's stiffness (its trial's), N/m (N m/rad)."""
        return np.repeat(self.k_trial, self.seg.counts)

    @cached_property
    def dc(self) -> FloatArray | float:
        """Each sample's controller damping (its trial's), N s/m; 0.0 when none is damped."""
        return np.repeat(self.dc_trial, self.seg.counts) if self.damped else 0.0

    def windows(self, lengths_s: FloatArray) -> tuple[Segments, NDArray[np.intp]]:
        """The samples cut into windows of about ``lengths_s[j]`` s within trial j.

        Returns the windows and, per trial, the index of its first window. A remainder
        shorter than half a window joins the window before it; windows keep at least
        :data:`MIN_WINDOW` samples.
        """
        lengths = np.asarray(lengths_s, dtype=np.float64)
        sizes, firsts = integrated.window_sizes(self.t, self.seg, lengths, MIN_WINDOW)
        return Segments.from_counts(sizes), firsts

    def free_responses(
        self, m: float, d: float, x0: FloatArray, v0: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Each trial's response from ``x0``, ``v0`` (closed form); and per trial
        ``Σ (x - fitted)²``, ``Σ x``, ``Σ x²`` (J, 3)."""
        counts = self.seg.counts
        h0, h1 = basis(m, d + self.dc, self.k, self.t)
        h0 *= np.repeat(x0, counts)
        h1 *= np.repeat(v0, counts)
        h0 += h1
        return h0, self.fit_sums(h0)

    def split(self, v: FloatArray) -> tuple[FloatArray, ...]:
        """``v`` (N,) cut into the trials' pieces (views)."""
        return tuple(v[a:b] for a, b in self.bounds)

    @cached_property
    def bounds(self) -> list[tuple[int, int]]:
        """Each trial's first and one-past-last sample."""
        starts = self.seg.starts.tolist()
        return list(zip(starts, (self.seg.starts + self.seg.counts).tolist(), strict=True))

    @cached_property
    def x_sums(self) -> FloatArray:
        """Per trial ``Σ x`` and ``Σ x²`` (J, 2)."""
        return np.column_stack([self.seg.sums(self.x), self.seg.sums(self.x * self.x)])

    def fit_sums(self, fitted: FloatArray) -> FloatArray:
        """Per trial ``Σ (x - fitted)²``, ``Σ x`` and ``Σ x²`` (J, 3)."""
        r = self.x - fitted
        r *= r
        return np.column_stack([self.seg.sums(r), self.x_sums])

    def trial_fits(self, fitted: FloatArray, sums: FloatArray | None = None) -> FloatArray:
        """NRMSE fit of each trial, %; ``sums`` as from :meth:`free_responses` if at hand."""
        seg = self.seg
        if sums is None:
            sums = self.fit_sums(fitted)
        err = sums[:, 0]
        mean = sums[:, 1] / seg.counts
        spread = sums[:, 2] - seg.counts * mean * mean
        if spread.min() > 0.0:  # (numpy's error-state switch costs more than the rest here)
            return np.asarray(100.0 * (1.0 - np.sqrt(err / spread)))
        with np.errstate(divide="ignore", invalid="ignore"):  # a trial without spread
            return np.asarray(100.0 * (1.0 - np.sqrt(err / spread)))


def fit_linear(
    trials: Sequence[FreeResponse],
    *,
    mass: float | None = None,
    window_periods: float | None = WINDOW_PERIODS,
    window_mass: float | None = None,
    trial_set: TrialSet | None = None,
) -> Estimate:
    """The integrated-ODE linear least-squares estimate (no initial guess).

    Integrating ``m x'' + d x' + k x = 0`` twice from the start of a window and dividing
    by ``m``::

        x(t) = x(0) + (x'(0) + β x(0)) t - β ∫x - α k ∫∫x,   β = d/m,  α = 1/m,

    linear in β, α (shared) and two terms per window, which are projected out. The
    measured position is the response, the integrals (which average its noise) the
    regressors, so the noise biases the estimate far less than with ``m x`` as a
    regressor. The integrals accumulate noise as they run, so they are restarted every
    ``window_periods`` natural periods (from a first pass over whole trials): each window
    gets its own two terms, which is the same as restarting the integrals there. ``None``
    integrates over whole trials. The passes over the samples are numpy operations on all
    trials at once (:mod:`impplan_cli.core.identification.integrated`).

    Args:
        trials: Free responses with known k.
        mass: Fix the mass and fit ``d_intrinsic`` only, kg (kg m²).
        window_periods: Integration window in natural periods, or None.
        window_mass: The mass that sets the natural periods, kg; default ``mass``, else a
            first pass over whole trials.
    """
    p = trial_set or TrialSet(trials)
    work = _Integrated(p)
    windows, firsts = p.seg, np.arange(p.seg.n, dtype=np.intp)
    if window_periods is not None:
        if window_mass is not None:
            m_window = float(window_mass)
        elif mass is not None:
            m_window = float(mass)
        else:
            m_window = work.rough_mass()
        if np.isfinite(m_window) and m_window > 0:
            k_trial = p.k_trial
            with np.errstate(divide="ignore", invalid="ignore"):  # (k = 0: the whole trial)
                lengths = window_periods * 2.0 * np.pi * np.sqrt(m_window / k_trial)
            windows, firsts = p.windows(lengths)
    beta, alpha = work.solve(windows, mass=mass)
    m = _inverse(alpha) if mass is None else float(mass)
    d = beta * m
    # The per-window terms are x(0) and x'(0) + β x(0): the trial's from its first window.
    # They are the affine fit of x + β ∫x + α k ∫∫x, i.e. of the columns' fits combined.
    fit = work.coef[firsts]
    x0 = fit[:, 2, 0] - beta * fit[:, 0, 0] - alpha * fit[:, 1, 0]
    v0 = (
        fit[:, 2, 1] - beta * fit[:, 0, 1] - alpha * fit[:, 1, 1] - (beta + alpha * p.dc_trial) * x0
    )
    theta_cols = 1 if mass is not None else 2
    n_par = theta_cols + 2 * p.seg.n
    dof = max(p.n - n_par, 1)
    if not (np.isfinite(m) and m > 0):
        nan = np.full(p.n, np.nan)
        cov_nan = np.full((theta_cols, theta_cols), np.nan)
        return _estimate(
            p, "linear", m, d, cov_nan, mass is not None, x0, v0, nan, float("nan"), dof, None
        )
    fitted, sums = p.free_responses(m, d, x0, v0)
    sigma2 = float(sums[:, 0].sum()) / dof
    # Residual = (I + β L + α K L L) e for white position noise e (sandwich covariance).
    (s00, s01), (_, s11) = work.sandwich(beta, alpha).tolist()
    (g00, g01, _), (_, g11, _), _ = work.gram.tolist()
    if mass is None:  # 2 x 2 products in floats: numpy's per-call cost is far larger here
        det = g00 * g11 - g01 * g01
        i00, i01, i11 = g11 / det, -g01 / det, g00 / det  # the Gram matrix's inverse
        a00, a01 = i00 * s00 + i01 * s01, i00 * s01 + i01 * s11  # inverse @ meat
        a10, a11 = i01 * s00 + i11 * s01, i01 * s01 + i11 * s11
        c00 = sigma2 * (a00 * i00 + a01 * i01)  # σ² inverse @ meat @ inverse: cov(β, α)
        c01 = sigma2 * (a00 * i01 + a01 * i11)
        c11 = sigma2 * (a10 * i01 + a11 * i11)
        # ∂(m, d)/∂(β, α) = [[0, -m²], [m, -β m²]]: cov(m, d) = J cov(β, α) Jᵀ.
        mm = m * m
        v_m = mm * mm * c11
        c_md = -mm * (m * c01 - beta * mm * c11)
        v_d = mm * c00 - 2.0 * beta * mm * m * c01 + beta * beta * mm * mm * c11
        cov_md = np.array([[v_m, c_md], [c_md, v_d]])
    else:
        var_d = sigma2 * s00 / g00**2 * m * m if g00 > 0.0 else math.nan
        cov_md = np.array([[var_d]])
    return _estimate(
        p, "linear", m, d, cov_md, mass is not None, x0, v0, fitted, sigma2, dof, None, sums
    )


class _Integrated:
    """The integrated form's columns on a trial set, projected on trials or on windows.

    The integrals run from each trial's start. A window that restarts them within a trial
    changes ``∫x`` by a constant and ``∫∫x`` by a constant and a term linear in time, which
    the window's own affine terms absorb: projecting the trial's integrals on the window is
    the same as restarting them there (and keeps the interior rule at the window's edges).
    """

    def __init__(self, p: TrialSet) -> None:
        if p.seg.counts.min() < 4:
            raise ValueError("every trial needs at least 4 samples to integrate")
        self.p = p
        self.seg = p.seg
        self.rule = integrated.CubicRule.on(p.t, p.seg)
        self.x1 = self.rule.integrate(p.x)
        self.x2 = self.rule.integrate(self.x1)
        if p.damped:
            # With a controller damping d_c the α column is -(k ∫∫x + d_c ∫x): k x2 + d_c x1
            # = k (x2 + d_c/k x1), so the projections run unchanged on x2 + d_c/k x1.
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(p.k_trial != 0, p.dc_trial / p.k_trial, 0.0)
            self.x2 += np.repeat(ratio, p.seg.counts) * self.x1
        self.projected: integrated.Projected | None = None

    @property
    def gram(self) -> FloatArray:
        """(3, 3) Gram matrix of the columns projected in the last :meth:`solve`."""
        assert self.projected is not None
        return self.projected.gram

    @property
    def coef(self) -> FloatArray:
        """(G, 3, 2) the affine fits of the columns on the segments of the last :meth:`solve`."""
        assert self.projected is not None
        return self.projected.coef

    def rough_mass(self) -> float:
        """The mass of the estimate on whole trials (it sizes the windows)."""
        self.solve(self.p.seg, mass=None)
        return _inverse(_solve_gram(self.gram, mass=None)[1])

    def solve(self, seg: Segments, *, mass: float | None) -> tuple[float, float]:
        """``(β, α)`` with the affine terms of ``seg`` (α = 1/mass when the mass is fixed);
        NaN when singular."""
        p = self.p
        self.seg = seg
        if seg is p.seg:
            k_seg = p.k_trial
        else:
            trial = np.searchsorted(p.seg.starts, seg.starts, side="right") - 1  # of each window
            k_seg = p.k_trial[trial]
        self.projected = integrated.projected_gram(p.t, p.x, self.x1, self.x2, k_seg, seg)
        return _solve_gram(self.gram, mass=mass)

    def sandwich(self, beta: float, alpha: float) -> FloatArray:
        """Gram matrix of ``Mᵀ`` applied to the projected columns of the last :meth:`solve`."""
        assert self.projected is not None
        p = self.p
        return integrated.sandwich(
            self.rule, self.projected.cols, p.k_trial, p.dc_trial, beta, alpha
        )


def _solve_gram(g: FloatArray, *, mass: float | None) -> tuple[float, float]:
    """``(β, α)`` from the Gram matrix of ``-x1``, ``-k x2``, ``x`` (α = 1/mass when fixed)."""
    if mass is not None:
        beta = (g[0, 2] - g[0, 1] / mass) / g[0, 0] if g[0, 0] > 0 else float("nan")
        return float(beta), 1.0 / float(mass)
    # Cramer's rule on the 2 x 2 normal equations, scaled to unit diagonal.
    d0, d1 = float(np.sqrt(abs(g[0, 0]))) or 1.0, float(np.sqrt(abs(g[1, 1]))) or 1.0
    g00, g01, g11 = g[0, 0] / (d0 * d0), g[0, 1] / (d0 * d1), g[1, 1] / (d1 * d1)
    r0, r1 = g[0, 2] / d0, g[1, 2] / d1
    det = float(g00 * g11 - g01 * g01)
    if not det > 1e-15:
        return float("nan"), float("nan")
    return float((g11 * r0 - g01 * r1) / det / d0), float((g00 * r1 - g01 * r0) / det / d1)


# -- helpers -----------------------------------------------------------------------------


def _all_finite(v: FloatArray) -> bool:
    """``np.isfinite(v).all()``: a finite sum has only finite terms (a NaN or an infinity
    makes it NaN or infinite), and only an overflowing sum needs the element-wise check."""
    with np.errstate(over="ignore", invalid="ignore"):  # (an overflow or inf - inf is no error)
        total = float(v.sum())
    return math.isfinite(total) or bool(np.isfinite(v).all())


def _sumsq(v: FloatArray) -> float:
    """``Σ v²`` without BLAS: a tall product is memory-bound, and BLAS threads only add
    their start-up (and, on a busy machine, much waiting) to it."""
    return float(np.einsum("i,i->", v, v))


def _gram(a: FloatArray) -> FloatArray:
    """``aᵀ a`` of a tall (N, P) matrix, without BLAS (see :func:`_sumsq`)."""
    return np.asarray(np.einsum("ij,ik->jk", a, a))


@lru_cache(maxsize=256)
def _t_quantile(dof: int) -> float:
    """The 97.5 % quantile of Student's t (:func:`.student_t.t_quantile`)."""
    return t_quantile(max(dof, 1), 0.975)


def _estimate(
    p: TrialSet,
    method: str,
    m: float,
    d: float,
    cov_theta: FloatArray,
    fixed: bool,
    x0: FloatArray,
    v0: FloatArray,
    fitted: FloatArray,
    sigma2: float,
    dof: int,
    nfev: int | None,
    sums: FloatArray | None = None,
) -> Estimate:
    cov = np.zeros((2, 2))
    if fixed:
        cov[1, 1] = cov_theta[0, 0]
    else:
        cov[:, :] = cov_theta
    tq = _t_quantile(dof)
    hm = tq * float(np.sqrt(max(cov[0, 0], 0.0)))
    hd = tq * float(np.sqrt(max(cov[1, 1], 0.0)))
    return Estimate(
        method=method,
        m=m,
        d_intrinsic=d,
        m_ci95=(m - hm, m + hm),
        d_intrinsic_ci95=(d - hd, d + hd),
        cov=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
        m_fixed=fixed,
        x0=np.asarray(x0, dtype=float),
        xdot0=np.asarray(v0, dtype=float),
        response=np.asarray(fitted, dtype=float),
        bounds=p.bounds,
        trial_fit_percent=p.trial_fits(fitted, sums),
        fit_percent=fit_percent(p.x, fitted) if sums is None else _overall_fit(p, sums),
        sigma=float(np.sqrt(sigma2)),
        dof=dof,
        nfev=nfev,
    )


def _overall_fit(p: TrialSet, sums: FloatArray) -> float:
    """:func:`fit_percent` of all trials together from per-trial ``Σ r²``, ``Σ x``, ``Σ x²``."""
    total = sums.sum(axis=0)
    mean = float(total[1]) / p.n
    spread = float(total[2]) - p.n * mean * mean  # Σ (x - mean)² over all samples
    if not spread > 0.0:
        return float("nan")
    return 100.0 * (1.0 - math.sqrt(float(total[0]) / spread))


def _inverse(a: float) -> float:
    """``1 / a``, infinite at 0 (NaN stays NaN)."""
    return 1.0 / a if a != 0.0 else float("inf")


def _positive_mass(m: float, p: TrialSet) -> float:
    """``m`` if usable as a start, else a rough mass from each trial's zero-crossing rate."""
    if np.isfinite(m) and m > 0:
        return float(m)
    guesses = []
    for t, x, k in zip(p.split(p.t), p.split(p.x), p.split(p.k), strict=True):
        y = x - np.median(x)
        crossings = np.count_nonzero(np.diff(np.signbit(y)))
        if crossings >= 2 and t[-1] > 0:
            omega = np.pi * crossings / t[-1]
            guesses.append(k[0] / omega**2)
    return float(np.median(guesses)) if guesses else 1.0
