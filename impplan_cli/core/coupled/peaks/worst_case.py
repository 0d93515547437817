"""The exact worst case of every axis of the coupled closed loop over the disturbance box.

With ``z = (x, x')`` the 12-state closed loop ``z' = A z``, ``A = [[0, I], [-Lambda^-1 K,
-Lambda^-1 D]]``, has ``z(t) = Phi(t) z(0)``, ``Phi = expm(A t)``. Over the box
``|z_k(0)| <= beta_k``, ``beta = (x0_max, xdot0_max)``, the largest ``|x_i(t)|`` is reached at
a corner, and is

    f_i(t) = sum_k |Phi_ik(t)| beta_k;        peak_i = max_{t >= 0} f_i(t).

``f_i`` is smooth except where some ``Phi_ik`` crosses zero, which is a convex kink (never a
maximum). The search:

1. a grid of step ``h = 0.05 / |lambda|_max`` (fast relative to the fastest mode) gives
   ``f_i``, the slope bound ``v_i = sum_k |Phi'_ik| beta_k >= |f_i'|`` and its rate ``a_i``
   (from ``Phi'' = A Phi'``). No maximum inside a cell exceeds
   ``(f_n + f_{n+1} + h V) / 2`` with ``V = max(v_n, v_{n+1}) + h max(a_n, a_{n+1})``;
2. only cells whose bound exceeds the best grid value are refined: there every sign pattern
   ``s`` seen on the cell's points gives the smooth corner response ``g_s = Phi_i (s beta)``
   (``g_s <= f_i``, equal where the pattern holds), whose velocity ``Phi_{i+6} (s beta)``
   changes sign at a maximum; safeguarded Newton on it finds the stationary point to
   rounding;
3. the horizon starts at ten slowest time constants and grows until the energy bound of the
   tail is below the maximum found: the energy ``E = (x'^T Lambda x' + x^T K x) / 2`` never
   increases (``dE/dt = -x'^T D x'``), and ``|x_i| <= sqrt(2 E (K^-1)_ii)``, so for
   ``t >= T`` no axis exceeds ``sqrt((K^-1)_ii) sum_k beta_k ||W^(1/2) Phi(T) e_k||`` with
   ``W = diag(K, Lambda)``.

:func:`worst_case` does this for any symmetric positive definite ``Lambda``, ``K``, ``D``
(``Phi`` from matrix exponentials); :func:`modal_worst_case` for the modal form of
:mod:`..matrices`, where ``Phi`` is closed form. Units: m (rad) for peaks, s for times.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.coupled import kernels, modal_kernels
from impplan_cli.core.coupled.matrices import (
    N_AXES,
    ModalForm,
    check_matrix,
    closed_loop,
)
from impplan_cli.core.coupled.peaks import search
from impplan_cli.core.planning.limits import check_positive, six
from impplan_cli.errors import ConfigError

FloatArray = NDArray[np.float64]
Rows = tuple[FloatArray, FloatArray, FloatArray]

_CELL, _HORIZON, _GROW = search.CELL, search.HORIZON, search.GROW
_POWERS = 64
MAX_POINTS = search.MAX_POINTS
"""Grid points at most (about 0.5 GB of rows): the closed loops of legged robots' torsos
need some thousands (their fastest and slowest modes a few decades apart); more means time
scales so far apart that the search would exhaust the memory, and is refused."""


@dataclass(frozen=True)
class WorstCase:
    """Per-axis worst case over the box.

    Attributes:
        peak: (6,) largest ``|x_i(t)|`` over the box and ``t >= 0``, m / rad.
        t_peak: (6,) when it is reached, s.
        corner: (6, 12) signs of the initial state ``(x(0), x'(0))`` that reaches it: the
            worst initial state of axis i is ``corner[i] * (x0_max, xdot0_max)``.
        local: (6,) the largest maximum at ``t > 0`` (NaN where there is none), m / rad.
        t_local: (6,) its time, s (NaN where there is none).
        local_corner: (6, 12) its sign pattern.
        horizon: Time searched, s; nothing after it can exceed ``peak``.
    """

    peak: FloatArray
    t_peak: FloatArray
    corner: FloatArray
    local: FloatArray
    t_local: FloatArray
    local_corner: FloatArray
    horizon: float


class _Response:
    """Rows of ``Phi`` (positions), ``Phi'`` (velocities) and ``Phi''`` of the closed loop."""

    fast: float
    slow: float
    lam: FloatArray
    K: FloatArray

    def grid(self, h: float, n: int) -> Rows:
        """(n, 6, 12) position, velocity and acceleration rows at ``t = h * arange(n)``."""
        raise NotImplementedError

    def at(self, t: float) -> Rows:
        """(6, 12) position, velocity and acceleration rows at ``t``."""
        raise NotImplementedError

    def slope(self, axis: int, c: FloatArray) -> Callable[[float], tuple[float, float]]:
        """``t -> (g', g'')`` of the response ``g = Phi_axis c`` from the initial state ``c``."""

        def at(t: float) -> tuple[float, float]:
            _, vel, acc = self.at(t)
            return float(vel[axis] @ c), float(acc[axis] @ c)

        return at

    def tail(self, pos: FloatArray, vel: FloatArray, beta: FloatArray) -> FloatArray:
        """(6,) bound of ``|x_i(s)|`` for ``s >= T`` from the rows at ``T`` (energy bound)."""
        energy = np.einsum("ak,ab,bk->k", pos, self.K, pos)
        energy += np.einsum("ak,ab,bk->k", vel, self.lam, vel)
        reach = float(beta @ np.sqrt(np.maximum(energy, 0.0)))
        return np.asarray(np.sqrt(np.diagonal(np.linalg.inv(self.K))) * reach, np.float64)


class _General(_Response):
    """``Phi`` by matrix exponentials: any symmetric positive definite matrices."""

    def __init__(self, lam: FloatArray, K: FloatArray, D: FloatArray) -> None:
        self.lam, self.K = lam, K
        self.A = closed_loop(lam, K, D)
        eig = np.linalg.eigvals(self.A)
        self.fast = float(np.abs(eig).max())
        self.slow = float(-eig.real.max())
        if not self.slow > 0.0:
            raise ValueError("the closed loop is not asymptotically stable")

    def _rows(self, phi: FloatArray) -> Rows:
        return phi[..., :N_AXES, :], phi[..., N_AXES:, :], self.A[N_AXES:] @ phi

    def grid(self, h: float, n: int) -> Rows:
        step = _expm(self.A * h)
        powers = np.empty((_POWERS, 2 * N_AXES, 2 * N_AXES))
        powers[0] = np.eye(2 * N_AXES)
        for j in range(1, _POWERS):
            powers[j] = step @ powers[j - 1]
        jump = step @ powers[-1]
        phi = np.empty((n, 2 * N_AXES, 2 * N_AXES))
        start = np.eye(2 * N_AXES)
        for lo in range(0, n, _POWERS):
            hi = min(lo + _POWERS, n)
            phi[lo:hi] = powers[: hi - lo] @ start
            start = jump @ start
        return self._rows(phi)

    def at(self, t: float) -> Rows:
        return self._rows(_expm(self.A * t))


def _expm(X: FloatArray) -> FloatArray:
    """``expm(X)`` (compiled Taylor series with scaling and squaring, :mod:`..kernels`)."""
    return kernels.expm_pair(np.ascontiguousarray(X), np.zeros((X.shape[0], 1)))[0]


def _signs(rows: FloatArray) -> FloatArray:
    """Signs of response rows, with exact zeros taken as +1 (either corner reaches them)."""
    return np.where(rows < 0.0, -1.0, 1.0)


def _stationary(
    resp: _Response, axis: int, c: FloatArray, lo: float, hi: float, s_lo: float, s_hi: float
) -> float:
    """The ``t`` in ``[lo, hi]`` where ``g' = Phi'_axis c`` falls through zero.

    ``s_lo > 0 >= s_hi`` are ``g'`` at the ends. Newton on ``g'`` (with ``g'' = (A Phi)_axis
    c``) from the linear interpolation of the ends, bisection where a step leaves the bracket.
    """
    slope = resp.slope(axis, c)
    t = lo + (hi - lo) * s_lo / (s_lo - s_hi)
    for _ in range(60):
        g1, g2 = slope(t)
        if g1 > 0.0:
            lo = t
        else:
            hi = t
        new = t - g1 / g2 if g2 < 0.0 else math.nan
        if not lo <= new <= hi:
            new = 0.5 * (lo + hi)
        if abs(new - t) <= 1e-13 * hi or hi - lo <= 1e-15 * hi:
            return new
        t = new
    return t


def _patterns(signs: FloatArray) -> list[FloatArray]:
    """Distinct sign patterns of consecutive points, plus the ones between two points that
    differ in two to four components (crossings inside one cell)."""
    seen = {s.tobytes(): s for s in signs}
    for left, right in itertools.pairwise(signs):
        diff = np.flatnonzero(left != right)
        if 2 <= len(diff) <= 4:
            for mask in range(1, 2 ** len(diff) - 1):
                s = left.copy()
                flip = [d for bit, d in enumerate(diff) if mask >> bit & 1]
                s[flip] = right[flip]
                seen.setdefault(s.tobytes(), s)
    return list(seen.values())


def _refine(
    resp: _Response, axis: int, beta: FloatArray, t: FloatArray, rows: Rows, pts: NDArray[np.intp]
) -> list[tuple[float, float, FloatArray]]:
    """Interior maxima ``(value, t, signs)`` of ``f_axis`` on the grid points ``pts``."""
    pos, vel, _ = rows
    found = []
    for s in _patterns(_signs(pos[pts, axis])):
        c = s * beta
        slope = vel[pts, axis] @ c
        for j in np.flatnonzero((slope[:-1] > 0.0) & (slope[1:] <= 0.0)):
            lo, hi = float(t[pts[j]]), float(t[pts[j + 1]])
            t_r = _stationary(resp, axis, c, lo, hi, float(slope[j]), float(slope[j + 1]))
            row = resp.at(t_r)[0][axis]
            found.append((float(np.abs(row) @ beta), t_r, _signs(row)))
    return found


def _search(resp: _Response, beta: FloatArray) -> WorstCase:
    """The grid, the refinement and the tail test (module docstring)."""
    h = _CELL / resp.fast
    n = math.ceil(_HORIZON / (resp.slow * h)) + 2
    while True:  # the horizon grows by half each time, up to MAX_POINTS
        if n > MAX_POINTS:
            raise _too_many(search.TooManyPoints(resp.fast, resp.slow, n))
        rows = resp.grid(h, n)
        pos, vel = rows[0], rows[1]
        t = np.asarray(h * np.arange(n), np.float64)
        f, v, a = (np.asarray(np.einsum("nik,k->ni", np.abs(r), beta), np.float64) for r in rows)
        out = [_axis(resp, i, beta, t, rows, f[:, i], v[:, i], a[:, i], h) for i in range(N_AXES)]
        peak = np.array([o[0] for o in out])
        if np.all(resp.tail(pos[-1], vel[-1], beta) <= peak):
            break
        n = math.ceil(n * _GROW)
    return WorstCase(
        peak=peak,
        t_peak=np.array([o[1] for o in out]),
        corner=np.array([o[2] for o in out]),
        local=np.array([o[3] for o in out]),
        t_local=np.array([o[4] for o in out]),
        local_corner=np.array([o[5] for o in out]),
        horizon=float(t[-1]),
    )


def _axis(
    resp: _Response,
    i: int,
    beta: FloatArray,
    t: FloatArray,
    rows: Rows,
    f: FloatArray,
    v: FloatArray,
    a: FloatArray,
    h: float,
) -> tuple[float, float, FloatArray, float, float, FloatArray]:
    """``(peak, t_peak, corner, local, t_local, local_corner)`` of axis ``i``."""
    pos = rows[0]
    n_best = int(np.argmax(f))
    bound = 0.5 * (f[:-1] + f[1:] + h * (np.maximum(v[:-1], v[1:]) + h * np.maximum(a[:-1], a[1:])))
    cand = np.flatnonzero(bound > f[n_best])
    found: list[tuple[float, float, FloatArray]] = []
    if len(cand):
        breaks = np.flatnonzero(np.diff(cand) > 1)
        for lo, hi in zip(
            np.r_[cand[0], cand[breaks + 1]], np.r_[cand[breaks], cand[-1]], strict=True
        ):
            found += _refine(resp, i, beta, t, rows, np.arange(lo, hi + 2))
    if not found:  # the maximum is at t = 0 or on the grid: still track the largest hump
        humps = np.flatnonzero((f[1:-1] > f[:-2]) & (f[1:-1] >= f[2:])) + 1
        if len(humps):
            top = int(humps[np.argmax(f[humps])])
            found = _refine(resp, i, beta, t, rows, np.arange(top - 1, top + 2))
    grid_best = (float(f[n_best]), float(t[n_best]), _signs(pos[n_best, i]))
    local = max(found, key=lambda item: item[0]) if found else None
    best = max([grid_best, *found], key=lambda item: item[0])
    if local is None:
        return (*best, math.nan, math.nan, np.ones(2 * N_AXES))
    return (*best, *local)


def _beta(x0_max: ArrayLike, xdot0_max: ArrayLike) -> FloatArray:
    x0 = check_positive(six(x0_max, "x0_max"), "x0_max", strict=False)
    xd = check_positive(six(xdot0_max, "xdot0_max"), "xdot0_max", strict=False)
    return np.concatenate([x0, xd])


def worst_case(
    lam: ArrayLike, K: ArrayLike, D: ArrayLike, x0_max: ArrayLike, xdot0_max: ArrayLike
) -> WorstCase:
    """Exact per-axis worst case of ``Lambda x'' + D x' + K x = 0`` over the box.

    Args:
        lam: (6, 6) inertia, kg / kg m / kg m^2, symmetric positive definite.
        K: (6, 6) stiffness, symmetric positive definite.
        D: (6, 6) damping, symmetric positive definite.
        x0_max: (6,) worst-case initial position errors, m (rad), >= 0.
        xdot0_max: (6,) worst-case initial velocity errors, m/s (rad/s), >= 0.

    Returns:
        Peaks, their times and worst corners.

    Raises:
        ConfigError: A matrix or vector that is malformed (named in the message), or modes
            so far apart in time that the search would need more than :data:`MAX_POINTS`.
    """
    lam_c, K_c, D_c = (check_matrix(m, n) for m, n in ((lam, "Lambda"), (K, "K"), (D, "D")))
    return _search(_General(lam_c, K_c, D_c), _beta(x0_max, xdot0_max))


def _too_many(err: search.TooManyPoints) -> ConfigError:
    return ConfigError(
        "the closed loop's modes are too far apart in time to search its worst case",
        value=f"fastest {err.fast:.3g} rad/s, slowest decaying at {err.slow:.3g} 1/s: "
        f"{err.n:,} grid points, at most {MAX_POINTS:,}",
        hint="check the units of Lambda, K and D (an axis with almost no damping, or "
        "a stiffness or inertia off by orders of magnitude)",
    )


def modal_steps(grid: search.GridSearch, beta: FloatArray) -> search.Steps[WorstCase]:
    """:func:`modal_worst_case` on ``grid`` (its form's rows, shared between boxes) in pieces
    of bounded cost (:mod:`.search`); the worst case is the generator's value."""
    try:
        values, corners, horizon = yield from grid.steps(np.ascontiguousarray(beta, np.float64))
    except search.TooManyPoints as err:
        raise _too_many(err) from None
    return WorstCase(
        peak=values[:, 0].copy(),
        t_peak=values[:, 1].copy(),
        corner=corners[:, 0].copy(),
        local=values[:, 2].copy(),
        t_local=values[:, 3].copy(),
        local_corner=corners[:, 1].copy(),
        horizon=horizon,
    )


def modal_worst_case(form: ModalForm, beta: FloatArray) -> WorstCase:
    """:func:`worst_case` of a modal form (closed-form ``Phi``, the compiled search of
    :mod:`.search_kernels`), for the box ``beta`` (12,)."""
    return search.run(modal_steps(search.GridSearch(form), beta))


def linear_bound(
    lam: ArrayLike, K: ArrayLike, D: ArrayLike, x0_max: ArrayLike, xdot0_max: ArrayLike
) -> FloatArray:
    """Sum of the separate maxima (the coupled form of the paper's eq. 13), >= the peak:
    ``max_t sum_k |Phi_ik| x0_k + max_t sum_k |Phi_i,6+k| xdot0_k``, m (rad) per axis."""
    lam_c, K_c, D_c = (check_matrix(m, n) for m, n in ((lam, "Lambda"), (K, "K"), (D, "D")))
    beta = _beta(x0_max, xdot0_max)
    resp = _General(lam_c, K_c, D_c)
    return np.asarray(sum(_search(resp, part).peak for part in split_box(beta)), np.float64)


def split_box(beta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The box's position part and velocity part."""
    zero = np.zeros(N_AXES)
    return np.concatenate([beta[:N_AXES], zero]), np.concatenate([zero, beta[N_AXES:]])


def modal_linear(form: ModalForm, beta: FloatArray) -> tuple[WorstCase, WorstCase]:
    """The two worst cases whose peaks :func:`linear_bound` adds, for a modal form."""
    grid = search.GridSearch(form)
    x_part, v_part = split_box(beta)
    return search.run(modal_steps(grid, x_part)), search.run(modal_steps(grid, v_part))


def track(
    form: ModalForm, beta: FloatArray, t0: FloatArray, corner: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Follow each axis' maximum from ``t0`` (6,) with sign pattern ``corner`` (6, 12).

    Newton on the stationary condition of the corner response ``g = Phi_i (corner_i beta)``
    (all axes at once); for small changes of the form this is the same local maximum.

    Returns:
        ``(value, t)``: (6,) ``f_i`` at the new stationary points (m / rad) and their times
        (s); NaN where ``t0`` is NaN.
    """
    value, t = np.empty(N_AXES), np.empty(N_AXES)
    modal_kernels.track_into(
        form.w,
        form.C,
        form.zeta,
        np.ascontiguousarray(beta),
        np.ascontiguousarray(t0, np.float64),
        np.ascontiguousarray(corner, np.float64),
        value,
        t,
    )
    return value, t
