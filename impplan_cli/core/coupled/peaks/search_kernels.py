"""Compiled pieces (numba) of the global worst-case search of a modal form (:mod:`.worst_case`).

The search of :mod:`.worst_case` in three pieces that a caller can run one at a time (the
online planner spreads one search over several control steps, :mod:`.search`):

- :func:`~..modal_kernels.modal_rows_into` on a slice of the grid (the rows at ``h j`` do not
  depend on how long the grid is, so a longer horizon only adds points);
- :func:`sums_into`: ``f``, its slope bound ``v`` and the bound's rate ``a`` on a slice;
- :func:`axis_into`: one axis on the first ``n`` points: the cells whose bound exceeds the
  best grid value, every sign pattern seen on them, the stationary points of the corner
  responses by safeguarded Newton (the closed-form modal responses), and the largest hump
  when no cell needs refining.

Each is the Python search's arithmetic, loop for loop (same candidates, patterns in the same
order, ties to the first), so a search assembled from them gives the same worst case to
rounding. Units: s for times, m (rad) for values.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.coupled.kernels import compiled
from impplan_cli.core.coupled.modal_kernels import mode_functions

FloatArray = NDArray[np.float64]


@compiled
def sums_into(
    pos: FloatArray,
    vel: FloatArray,
    acc: FloatArray,
    beta: FloatArray,
    lo: int,
    hi: int,
    f: FloatArray,
    v: FloatArray,
    a: FloatArray,
) -> None:
    """``f = sum_k |Phi_ik| beta_k`` and the same of ``Phi'`` (``v``) and ``Phi''`` (``a``),
    (M, 6) each, on the grid points ``lo:hi``."""
    n_ax, n_k = pos.shape[1], pos.shape[2]
    for m in range(lo, hi):
        for i in range(n_ax):
            s0 = s1 = s2 = 0.0
            for k in range(n_k):
                bk = beta[k]
                s0 += abs(pos[m, i, k]) * bk
                s1 += abs(vel[m, i, k]) * bk
                s2 += abs(acc[m, i, k]) * bk
            f[m, i], v[m, i], a[m, i] = s0, s1, s2


@compiled
def _slope(
    alpha: FloatArray, gamma: FloatArray, w: FloatArray, zeta: float, t: float
) -> tuple[float, float]:
    """``(g', g'')`` of the corner response with modal weights ``alpha``, ``gamma`` at ``t``."""
    g1, g2 = 0.0, 0.0
    for j in range(w.shape[0]):
        _, _, da, db, dda, ddb = mode_functions(t, w[j], zeta)
        g1 += alpha[j] * da + gamma[j] * db
        g2 += alpha[j] * dda + gamma[j] * ddb
    return g1, g2


@compiled
def _stationary(
    alpha: FloatArray,
    gamma: FloatArray,
    w: FloatArray,
    zeta: float,
    lo: float,
    hi: float,
    s_lo: float,
    s_hi: float,
) -> float:
    """The ``t`` in ``[lo, hi]`` where ``g'`` falls through zero (``s_lo > 0 >= s_hi``):
    Newton from the linear interpolation of the ends, bisection where a step leaves."""
    t = lo + (hi - lo) * s_lo / (s_lo - s_hi)
    for _ in range(60):
        g1, g2 = _slope(alpha, gamma, w, zeta, t)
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


@compiled
def _add_pattern(pats: FloatArray, count: int, s: FloatArray) -> int:
    """Append ``s`` to the first ``count`` rows of ``pats`` unless present; the new count."""
    for p in range(count):
        same = True
        for k in range(s.shape[0]):
            if pats[p, k] != s[k]:
                same = False
                break
        if same:
            return count
    pats[count, :] = s
    return count + 1


@compiled
def _refine(
    t: FloatArray,
    pos: FloatArray,
    vel: FloatArray,
    first: int,
    last: int,
    axis: int,
    beta: FloatArray,
    w: FloatArray,
    C: FloatArray,
    zeta: float,
    best: FloatArray,
    best_c: FloatArray,
) -> None:
    """The interior maxima of ``f_axis`` on the grid points ``first..last``; the largest seen
    so far (first of equals) stays in ``best`` ``(found, value, t)`` and ``best_c``."""
    n, n2 = w.shape[0], 2 * w.shape[0]
    npts = last - first + 1
    signs = np.empty((npts, n2))
    for m in range(npts):
        for k in range(n2):
            signs[m, k] = -1.0 if pos[first + m, axis, k] < 0.0 else 1.0
    pats = np.empty((npts * 15, n2))
    count = 0
    for m in range(npts):
        count = _add_pattern(pats, count, signs[m])
    diff = np.empty(n2, dtype=np.int64)
    s = np.empty(n2)
    for m in range(npts - 1):
        nd = 0
        for k in range(n2):
            if signs[m, k] != signs[m + 1, k]:
                diff[nd] = k
                nd += 1
        if 2 <= nd <= 4:
            for mask in range(1, 2**nd - 1):
                s[:] = signs[m]
                for bit in range(nd):
                    if mask >> bit & 1:
                        s[diff[bit]] = signs[m + 1, diff[bit]]
                count = _add_pattern(pats, count, s)
    c = np.empty(n2)
    slope = np.empty(npts)
    alpha, gamma = np.empty(n), np.empty(n)
    fa, fb = np.empty(n), np.empty(n)
    for p in range(count):
        for k in range(n2):
            c[k] = pats[p, k] * beta[k]
        for m in range(npts):
            acc = 0.0
            for k in range(n2):
                acc += vel[first + m, axis, k] * c[k]
            slope[m] = acc
        have_modal = False
        for j in range(npts - 1):
            if not (slope[j] > 0.0 and slope[j + 1] <= 0.0):
                continue
            if not have_modal:
                for jm in range(n):
                    sa, sg = 0.0, 0.0
                    for k in range(n):
                        sa += C[axis, jm, k] * c[k]
                        sg += C[axis, jm, k] * c[n + k]
                    alpha[jm], gamma[jm] = sa, sg
                have_modal = True
            lo, hi = t[first + j], t[first + j + 1]
            t_r = _stationary(alpha, gamma, w, zeta, lo, hi, slope[j], slope[j + 1])
            for jm in range(n):
                fa[jm], fb[jm] = mode_functions(t_r, w[jm], zeta)[:2]
            value = 0.0
            row = np.empty(n2)
            for k in range(n):
                px, pv = 0.0, 0.0
                for jm in range(n):
                    px += fa[jm] * C[axis, jm, k]
                    pv += fb[jm] * C[axis, jm, k]
                row[k], row[n + k] = px, pv
            for k in range(n2):
                value += abs(row[k]) * beta[k]
            if best[0] == 0.0 or value > best[1]:
                best[0], best[1], best[2] = 1.0, value, t_r
                for k in range(n2):
                    best_c[k] = -1.0 if row[k] < 0.0 else 1.0


@compiled
def axis_into(
    t: FloatArray,
    pos: FloatArray,
    vel: FloatArray,
    f: FloatArray,
    v: FloatArray,
    a: FloatArray,
    n: int,
    h: float,
    axis: int,
    beta: FloatArray,
    w: FloatArray,
    C: FloatArray,
    zeta: float,
    out: FloatArray,
    out_c: FloatArray,
) -> None:
    """One axis' worst case on the first ``n`` grid points.

    ``out`` gets ``(peak, t_peak, local, t_local)`` (NaN for a local maximum that does not
    exist) and ``out_c`` (2, 12) the signs of ``corner`` and ``local_corner`` (ones where
    there is none), as :class:`~.worst_case.WorstCase` holds them.
    """
    n2 = pos.shape[2]
    n_best = 0
    for m in range(1, n):
        if f[m, axis] > f[n_best, axis]:
            n_best = m
    f_best = f[n_best, axis]
    best = np.zeros(3)
    best_c = np.ones(n2)
    run_lo = -1
    for cell in range(n):
        inside = False
        if cell < n - 1:
            vmax = max(v[cell, axis], v[cell + 1, axis])
            amax = max(a[cell, axis], a[cell + 1, axis])
            bound = 0.5 * (f[cell, axis] + f[cell + 1, axis] + h * (vmax + h * amax))
            inside = bound > f_best
        if inside and run_lo < 0:
            run_lo = cell
        elif not inside and run_lo >= 0:
            _refine(t, pos, vel, run_lo, cell, axis, beta, w, C, zeta, best, best_c)
            run_lo = -1
    if best[0] == 0.0:  # the maximum is at t = 0 or on the grid: track the largest hump
        top = -1
        for m in range(1, n - 1):
            hump = f[m, axis] > f[m - 1, axis] and f[m, axis] >= f[m + 1, axis]
            if hump and (top < 0 or f[m, axis] > f[top, axis]):
                top = m
        if top >= 0:
            _refine(t, pos, vel, top - 1, top + 1, axis, beta, w, C, zeta, best, best_c)
    out[0], out[1] = f_best, t[n_best]
    for k in range(n2):
        out_c[0, k] = -1.0 if pos[n_best, axis, k] < 0.0 else 1.0
    if best[0] == 0.0:
        out[2], out[3] = math.nan, math.nan
        out_c[1, :] = 1.0
        return
    out[2], out[3] = best[1], best[2]
    out_c[1, :] = best_c
    if best[1] > f_best:
        out[0], out[1] = best[1], best[2]
        out_c[0, :] = best_c


@compiled
def tail_into(
    pos: FloatArray,
    vel: FloatArray,
    K: FloatArray,
    lam: FloatArray,
    P: FloatArray,
    w: FloatArray,
    beta: FloatArray,
    out: FloatArray,
) -> None:
    """The energy bound of ``|x_i|`` after the grid's last point (:mod:`.worst_case`) into
    ``out`` (6,): ``sqrt((K^-1)_ii) sum_k beta_k sqrt(pos_k^T K pos_k + vel_k^T lam vel_k)``
    with ``pos``, ``vel`` (6, 12) the last rows and ``K^-1 = P diag(w^-2) P^T``."""
    n, m = pos.shape
    reach = 0.0
    for k in range(m):
        energy = 0.0
        for a in range(n):
            kp, lv = 0.0, 0.0
            for b in range(n):
                kp += K[a, b] * pos[b, k]
                lv += lam[a, b] * vel[b, k]
            energy += pos[a, k] * kp + vel[a, k] * lv
        reach += beta[k] * math.sqrt(max(energy, 0.0))
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += (P[i, j] / w[j]) ** 2
        out[i] = math.sqrt(s) * reach
