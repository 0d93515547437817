"""Compiled safe gains for a changed bound (numba): a design's modal frequencies scaled up.

Scaling every modal frequency of a design ``(K, D = 2 zeta Lambda # K)`` by ``s >= 1``
(``K -> s^2 K``, ``D -> s D``: the mode shapes and damping ratios kept) maps the response
from an initial position to ``Phi^x(s t)`` and from an initial velocity to
``Phi^v(s t) / s``, so axis ``i``'s worst case over the box becomes

    peak_i(s) = max_t [A_i(t) + B_i(t) / s] <= a_i + b_i / s,

with ``a_i = max_t A_i(t)`` and ``b_i = max_t B_i(t)`` the worst cases of the box's position
and velocity parts (:class:`~.design.Scaling`). With ``e_i = peak_i(1) = max_t [A_i + B_i]``,
``A_i + B_i / s = (1 - 1/s) A_i + (A_i + B_i) / s``, so the tighter

    peak_i(s) <= (1 - 1/s) a_i + e_i / s = a_i + (e_i - a_i) / s      (e_i <= a_i + b_i).

A bound ``b'`` is then kept by ``s = 1`` on every axis whose ``e_i`` is within it (a
loosened bound keeps the gains) and otherwise by ``s = (e_i - a_i) / (b'_i - a_i)``, the
largest over the axes (it needs ``b'_i > a_i``; ``a_i >= x0_max_i`` since ``A_i(0)`` is it).
:func:`scaled_target` does this at the inertia of the step, with ``e``, ``a`` and ``b``
from the three maxima (exact, position part, velocity part) followed from where they were
(:func:`~.modal_kernels.track_into`, as the warm-started steps follow theirs), in some
microseconds. Any further uniform scaling (the intrinsic damping's floor, the rate limit's
``s_max``) only lowers the bound. Units: m (rad), s.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.coupled.kernels import cholesky, compiled, lower_solve, sym_eig
from impplan_cli.core.coupled.modal_kernels import modal_into, track_into

FloatArray = NDArray[np.float64]


@compiled
def damping_root(D: FloatArray, d_int: FloatArray, margin: float) -> float:
    """``sqrt(s) >= 1`` for which ``sqrt(s) D - diag(d_int)`` is positive definite (1 when it
    already is; :func:`~.intrinsic.floor_scale`)."""
    L, _ = cholesky(D)
    M = lower_solve(L, np.diag(d_int))
    mu = sym_eig(lower_solve(L, M.T.copy()))[0][-1]  # lambda_max(D^-1 diag(d_int))
    return 1.0 if mu < 1.0 / (1.0 + margin) else mu * (1.0 + margin)


@compiled
def largest_ratio(K: FloatArray, floor: FloatArray) -> float:
    """The largest eigenvalue of ``K^-1 floor`` (at least 1): ``s K >= floor`` from there."""
    L, _ = cholesky(K)
    M = lower_solve(L, lower_solve(L, floor).T.copy())
    return max(1.0, sym_eig(M)[0][-1])


@compiled
def follow_parts(
    w: FloatArray,
    C: FloatArray,
    zeta: float,
    beta: FloatArray,
    t_ab: FloatArray,
    c_ab: FloatArray,
    a: FloatArray,
    bv: FloatArray,
) -> None:
    """The worst cases of the box's position part (``a``, at least ``x0_max``) and velocity
    part (``bv``) of the modal form ``(w, C)``, their maxima followed from ``t_ab``, ``c_ab``
    (2, 6), (2, 6, 12), which are updated in place."""
    n = w.shape[0]
    part = np.zeros(2 * n)
    value, t_new = np.empty(n), np.empty(n)
    part[:n] = beta[:n]
    track_into(w, C, zeta, part, t_ab[0], c_ab[0], value, t_new)
    t_ab[0, :] = t_new
    for i in range(n):
        a[i] = max(value[i], beta[i]) if math.isfinite(value[i]) else beta[i]
    part[:n] = 0.0
    part[n:] = beta[n:]
    track_into(w, C, zeta, part, t_ab[1], c_ab[1], value, t_new)
    t_ab[1, :] = t_new
    for i in range(n):
        bv[i] = value[i] if math.isfinite(value[i]) else 0.0


@compiled
def scaled_target(
    lam: FloatArray,
    b: FloatArray,
    K_base: FloatArray,
    zeta: float,
    beta: FloatArray,
    linear: bool,
    t_exact: FloatArray,
    c_exact: FloatArray,
    t_ab: FloatArray,
    c_ab: FloatArray,
    bounds: FloatArray,
    d_int: FloatArray,
    has_dint: bool,
    floor_margin: float,
    rtol: float,
    form: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    K_t: FloatArray,
    D_t: FloatArray,
    peak: FloatArray,
) -> float:
    """Safe gains for ``(lam, b)`` from the stiffness ``K_base`` scaled, into ``K_t``, ``D_t``,
    and their guaranteed worst case ``a + (e - a) / s`` into ``peak`` (6,).

    ``t_exact``, ``c_exact`` (6,), (6, 12): the followed exact maxima of ``K_base`` (unused
    for ``linear``, whose measure is ``a + b``); ``t_ab``, ``c_ab`` (2, 6), (2, 6, 12): those
    of the position and velocity parts. All three are followed to ``lam`` and updated in
    place. ``bounds`` (5, 6): ``b, l_k, u_k, l_d, u_d`` (the upper limits are checked).
    With ``has_dint`` the scaled damping is raised further until ``D - diag(d_int)`` is
    positive definite. ``form`` gets the modal form of ``(lam, K_base)``.

    Returns:
        ``s``, the factor of every modal frequency (``K_t = s^2 K_base``, ``D_t = s D``), or
        0 when no scaling keeps the bound: some ``b'_i <= a_i`` where ``e_i > b'_i``, or an
        upper limit crossed.
    """
    n = lam.shape[0]
    w, P, Q, C, D = form
    modal_into(lam, K_base, zeta, w, P, Q, C, D)
    value, t_new = np.empty(n), np.empty(n)
    a, bv, e = np.empty(n), np.empty(n), np.empty(n)
    follow_parts(w, C, zeta, beta, t_ab, c_ab, a, bv)
    if linear:
        for i in range(n):
            e[i] = a[i] + bv[i]
    else:
        track_into(w, C, zeta, beta, t_exact, c_exact, value, t_new)
        t_exact[:] = t_new
        for i in range(n):
            e[i] = max(value[i], beta[i]) if math.isfinite(value[i]) else beta[i]
    s = 1.0
    for i in range(n):
        if e[i] > b[i] * (1.0 + rtol):
            if not b[i] > a[i]:
                return 0.0
            s = max(s, (e[i] - a[i]) / (b[i] - a[i]))
    if has_dint:
        s *= damping_root(s * D, d_int, floor_margin)
    for i in range(n):
        for j in range(n):
            K_t[i, j] = s * s * K_base[i, j]
            D_t[i, j] = s * D[i, j]
    for i in range(n):
        peak[i] = min(e[i], a[i] + (e[i] - a[i]) / s)
    for i in range(n):
        if K_t[i, i] > bounds[2, i] * (1.0 + rtol) or D_t[i, i] > bounds[4, i] * (1.0 + rtol):
            return 0.0
    return s
