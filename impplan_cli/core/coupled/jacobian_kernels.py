"""The derivatives of the coupled design's conditions in ``v = log k``, in closed form
(compiled, numba): what Newton's method of :mod:`.design_kernels` needs at each iterate.

With ``Lambda = L L^T`` and ``Kt = L^-1 K L^-T = U diag(lam) U^T`` (``lam = w^2``), the
responses to an initial position and velocity are matrix functions of ``Kt``::

    Phi_x(t) = L^-T a(Kt) L^T = P diag(a(t, w)) Q,   Phi_v(t) = P diag(b(t, w)) Q,
    D = 2 zeta L Kt^(1/2) L^T,

with ``P = L^-T U``, ``Q = U^T L^T`` (:mod:`.matrices`) and ``a``, ``b`` one mode's responses
(:func:`~.modal_kernels.mode_functions`). A change of ``v_j`` changes ``K`` by
``k_j e_j e_j^T dv_j``, so ``U^T dKt U = k_j z z^T dv_j`` with ``z = P[j, :]``, and by the
Daleckii-Krein theorem the derivative of a matrix function ``F = U diag(f(lam)) U^T`` is
``U (G^f o U^T dKt U) U^T`` with the divided differences
``G^f_lm = (f(lam_l) - f(lam_m)) / (lam_l - lam_m)`` (``f'`` where two ``lam`` coincide):

- ``d Phi_x / dv_j = k_j P (G^a o z z^T) Q``, and the same with ``b`` for ``Phi_v``;
- ``d D / dv_j = 2 zeta k_j Q^T (G^s o z z^T) Q`` with ``G^s_lm = 1 / (w_l + w_m)``.

An axis' worst case ``f_i = sum_k |Phi_ik(t_i)| beta_k`` is taken at its maximum ``t_i``,
where its derivative in ``t`` is zero, so its derivative in ``v`` is the partial one at
``t_i`` (the envelope theorem) with the signs of ``Phi_ik(t_i)``. That holds where the
followed sign pattern is the one at the maximum, as the global search leaves it; with a
stale pattern the followed time is stationary for another function, and the derivative
misses the term of the time's shift (Newton's method then converges more slowly, to the same
conditions: its residual is exact). The modes' derivatives
come from their time derivatives: ``a`` is a function of ``w t`` and ``w b`` too, so
``da/dlam = t a' / (2 w^2)`` and ``db/dlam = (t b' - b) / (2 w^2)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.coupled.kernels import compiled
from impplan_cli.core.coupled.modal_kernels import mode_functions

FloatArray = NDArray[np.float64]

_CLOSE = 1e-6
"""Modes whose ``lam`` differ by less than this share of the largest take the mean of their
derivatives for the divided difference (its error then ``O(gap^2)``, below rounding)."""


@compiled
def _divided(
    fl: float, fm: float, dl: float, dm: float, ll: float, lm: float, near: float
) -> float:
    """``(fl - fm) / (ll - lm)``, or the mean of the derivatives ``dl``, ``dm`` when the two
    points are within ``near`` of each other."""
    if abs(ll - lm) > near:
        return (fl - fm) / (ll - lm)
    return 0.5 * (dl + dm)


@compiled
def _row_form(P: FloatArray, j: int, H: FloatArray) -> float:
    """``z^T H z`` with ``z = P[j, :]`` (the change of ``log k_j`` in the modal basis)."""
    n = H.shape[0]
    s = 0.0
    for l in range(n):  # noqa: E741 (the modes' index, as in the formula)
        row = 0.0
        for m in range(n):
            row += H[l, m] * P[j, m]
        s += P[j, l] * row
    return s


@compiled
def worst_case_gradient(
    i: int,
    t: float,
    w: FloatArray,
    P: FloatArray,
    Q: FloatArray,
    zeta: float,
    beta: FloatArray,
    k: FloatArray,
    grad: FloatArray,
) -> float:
    """Axis ``i``'s worst case at ``t`` over the box ``beta`` (12,), returned, and its
    derivatives in ``v = log k`` (module docstring) into ``grad`` (6,), m (rad) per unit of
    ``log k``. ``w`` (6,) modal frequencies, rad/s; ``P``, ``Q`` the modal form; ``k`` (6,)
    the stiffness' diagonal."""
    n = w.shape[0]
    f_a, f_b = np.empty(n), np.empty(n)
    g_a, g_b = np.empty(n), np.empty(n)
    lam = np.empty(n)
    for m in range(n):
        a, b, da, db, _, _ = mode_functions(t, w[m], zeta)
        lam[m] = w[m] * w[m]
        f_a[m], f_b[m] = a, b
        g_a[m] = t * da / (2.0 * lam[m])
        g_b[m] = (t * db - b) / (2.0 * lam[m])
    # the row of Phi_x and Phi_v, their signs weighted by the box, back through Q
    A, B = np.zeros(n), np.zeros(n)
    value = 0.0
    for c in range(n):
        px, pv = 0.0, 0.0
        for m in range(n):
            px += P[i, m] * f_a[m] * Q[m, c]
            pv += P[i, m] * f_b[m] * Q[m, c]
        value += abs(px) * beta[c] + abs(pv) * beta[n + c]
        sx = beta[c] if px > 0.0 else (-beta[c] if px < 0.0 else 0.0)
        sv = beta[n + c] if pv > 0.0 else (-beta[n + c] if pv < 0.0 else 0.0)
        for m in range(n):
            A[m] += Q[m, c] * sx
            B[m] += Q[m, c] * sv
    near = _CLOSE * lam.max()
    H = np.empty((n, n))
    for l in range(n):  # noqa: E741 (the modes' index, as in the formula)
        for m in range(n):
            ga = _divided(f_a[l], f_a[m], g_a[l], g_a[m], lam[l], lam[m], near)
            gb = _divided(f_b[l], f_b[m], g_b[l], g_b[m], lam[l], lam[m], near)
            H[l, m] = P[i, l] * (ga * A[m] + gb * B[m])
    for j in range(n):
        grad[j] = k[j] * _row_form(P, j, H)
    return value


@compiled
def jacobian_into(
    v: FloatArray,
    zeta: float,
    beta: FloatArray,
    linear: bool,
    t_parts: FloatArray,
    form: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    measure: FloatArray,
    jm: FloatArray,
    jd: FloatArray,
) -> None:
    """``jm = d log measure / dv`` and ``jd = d log diag(D) / dv`` (6, 6) at ``v = log k``.

    ``form`` is the modal form ``(w, P, Q, C, D)`` at ``v`` and ``t_parts`` the maxima there,
    as :func:`~.design_kernels.measure_into` leaves them (with ``measure`` its values): the
    measure is each axis' worst case (``x0_max`` for an axis without a maximum), or with
    ``linear`` the position part (at least ``x0_max``) plus the velocity part.
    """
    n = v.shape[0]
    w, P, Q, D = form[0], form[1], form[2], form[4]
    k = np.exp(v)
    grad = np.empty(n)
    total = np.empty(n)
    part = np.zeros(2 * n)
    for i in range(n):
        total[:] = 0.0
        if not linear:
            if math.isfinite(t_parts[0, i]):
                worst_case_gradient(i, t_parts[0, i], w, P, Q, zeta, beta, k, total)
        else:
            part[:n] = beta[:n]
            part[n:] = 0.0
            if math.isfinite(t_parts[0, i]):
                value = worst_case_gradient(i, t_parts[0, i], w, P, Q, zeta, part, k, grad)
                if value > beta[i]:  # else the part is held at x0_max
                    total += grad
            part[:n] = 0.0
            part[n:] = beta[n:]
            if math.isfinite(t_parts[1, i]):
                worst_case_gradient(i, t_parts[1, i], w, P, Q, zeta, part, k, grad)
                total += grad
        for j in range(n):
            jm[i, j] = total[j] / measure[i]
    # D = 2 zeta Q^T diag(w) Q: its diagonal's derivatives
    S = np.empty((n, n))
    for i in range(n):
        for l in range(n):  # noqa: E741
            for m in range(n):
                S[l, m] = Q[l, i] * Q[m, i] / (w[l] + w[m])
        for j in range(n):
            jd[i, j] = 2.0 * zeta * k[j] * _row_form(P, j, S) / D[i, i]
