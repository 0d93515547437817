"""Compiled pieces (numba) of the coupled design: the Newton iteration on the six
conditions of :mod:`.design` with each axis' maximum followed (no global search:
:mod:`.design` adds it; the derivatives in closed form, :mod:`.jacobian_kernels`), and the
vetted raise of the rate limit (:mod:`.stability`).

Limit codes are those of :data:`~impplan_cli.core.planning.schedule.LIMIT_CODES` (``none``
0: the bound decides, ``l_d`` 1, ``u_d`` 2, ``l_k`` 3, ``u_k`` 4), and -1 for an axis whose
measure does not depend on its stiffness (held where it is).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.coupled.jacobian_kernels import jacobian_into
from impplan_cli.core.coupled.kernels import (
    cholesky,
    compiled,
    lower_solve,
    raise_to_floor,
    sym_eig,
)
from impplan_cli.core.coupled.modal_kernels import modal_into, track_into

FloatArray = NDArray[np.float64]
CodeArray = NDArray[np.int8]
IntArray = NDArray[np.int64]

NONE, L_D, U_D, L_K, U_K, HOLD = 0, 1, 2, 3, 4, -1


@compiled
def measure_into(
    lam: FloatArray,
    v: FloatArray,
    zeta: float,
    beta: FloatArray,
    linear: bool,
    t_parts: FloatArray,
    c_parts: FloatArray,
    form: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    out: FloatArray,
    t_new: FloatArray,
) -> None:
    """The design's measure at ``log k = v`` from the followed maxima, into ``out`` (6,).

    ``form`` is ``(w, P, Q, C, D)``, filled for ``K = diag(exp(v))``. ``exact``: the followed
    maximum (``x0_max`` for an axis without one); ``linear``: the position part (at least
    ``x0_max``, its value at 0) plus the velocity part. ``t_new`` gets the maxima's times.
    """
    n = lam.shape[0]
    w, P, Q, C, D = form
    modal_into(lam, np.diag(np.exp(v)), zeta, w, P, Q, C, D)
    value = np.empty(n)
    if not linear:
        track_into(w, C, zeta, beta, t_parts[0], c_parts[0], value, t_new[0])
        for i in range(n):
            out[i] = value[i] if math.isfinite(value[i]) else beta[i]
        return
    part = np.zeros(2 * n)
    part[:n] = beta[:n]
    track_into(w, C, zeta, part, t_parts[0], c_parts[0], value, t_new[0])
    for i in range(n):
        out[i] = max(value[i], beta[i]) if math.isfinite(value[i]) else beta[i]
    part[:n] = 0.0
    part[n:] = beta[n:]
    track_into(w, C, zeta, part, t_parts[1], c_parts[1], value, t_new[1])
    for i in range(n):
        if math.isfinite(value[i]):
            out[i] += value[i]


@compiled
def _log_ratio(a: float, b: float) -> float:
    """``log(a / b)`` with ``-inf`` where ``a`` is 0 or ``b`` infinite, ``inf`` where ``b`` is 0."""
    if b == 0.0:
        return math.inf
    if a == 0.0 or b == math.inf:
        return -math.inf
    return math.log(a / b)


@compiled
def residual_into(
    eq: CodeArray,
    v: FloatArray,
    measure: FloatArray,
    D: FloatArray,
    bounds: FloatArray,
    r: FloatArray,
) -> None:
    """Each axis' condition as a log ratio (0 when it holds). ``bounds`` (5, 6) holds
    ``b, l_k, u_k, l_d, u_d``."""
    for i in range(v.shape[0]):
        code, k = eq[i], math.exp(v[i])
        if code == NONE:
            r[i] = _log_ratio(measure[i], bounds[0, i])
        elif code == L_K:
            r[i] = _log_ratio(k, bounds[1, i])
        elif code == U_K:
            r[i] = _log_ratio(k, bounds[2, i])
        elif code == L_D:
            r[i] = _log_ratio(D[i, i], bounds[3, i])
        elif code == U_D:
            r[i] = _log_ratio(D[i, i], bounds[4, i])
        else:
            r[i] = 0.0


@compiled
def switch_into(
    eq: CodeArray, v: FloatArray, measure: FloatArray, D: FloatArray, bounds: FloatArray, tol: float
) -> None:
    """Which condition decides each axis now: the per-axis clipping rule, axis by axis
    (an upper limit beyond wins, then a lower limit beyond; a limit is let go when the
    measure is on the wrong side of ``b``)."""
    for i in range(v.shape[0]):
        k = math.exp(v[i])
        low_k, low_d = _log_ratio(bounds[1, i], k), _log_ratio(bounds[3, i], D[i, i])
        high_k, high_d = _log_ratio(k, bounds[2, i]), _log_ratio(D[i, i], bounds[4, i])
        over = measure[i] / bounds[0, i] - 1.0
        lower = eq[i] == L_K or eq[i] == L_D
        upper = eq[i] == U_K or eq[i] == U_D
        if max(high_k, high_d) > tol:
            eq[i] = U_K if high_k >= high_d else U_D
        elif (eq[i] == NONE or eq[i] == HOLD) and max(low_k, low_d) > tol:
            eq[i] = L_K if low_k >= low_d else L_D
        elif (lower and over > tol) or (upper and over < -tol):
            eq[i] = NONE


@compiled
def _max_abs(r: FloatArray) -> float:
    out = 0.0
    for x in r:
        out = max(out, abs(x))
    return out


@compiled
def _solve_small(A: FloatArray, y: FloatArray) -> FloatArray:
    """``A^-1 y`` by Gaussian elimination with partial pivoting; least squares (SVD) when a
    pivot is negligible."""
    n = A.shape[0]
    M = A.copy()
    x = y.copy()
    scale = np.max(np.abs(A))
    for c in range(n):
        p = c + int(np.argmax(np.abs(M[c:, c])))
        if not abs(M[p, c]) > 1e-12 * scale:
            return np.asarray(np.linalg.lstsq(A, y)[0], np.float64)
        if p != c:
            for k in range(n):
                M[c, k], M[p, k] = M[p, k], M[c, k]
            x[c], x[p] = x[p], x[c]
        for i in range(c + 1, n):
            f = M[i, c] / M[c, c]
            for k in range(c, n):
                M[i, k] -= f * M[c, k]
            x[i] -= f * x[c]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= M[i, k] * x[k]
        x[i] = s / M[i, i]
    return np.asarray(x, np.float64)


CONVERGED, MORE, FAILED = 0, 1, 2
"""What :func:`newton_chunk` returns: every condition holds; the budget ran out first; no
convergence in ``max_iter`` iterations."""


@compiled
def newton_chunk(
    lam: FloatArray,
    zeta: float,
    beta: FloatArray,
    linear: bool,
    bounds: FloatArray,
    v: FloatArray,
    eq: CodeArray,
    jm: FloatArray,
    jd: FloatArray,
    t_parts: FloatArray,
    c_parts: FloatArray,
    form: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    measure: FloatArray,
    max_iter: int,
    tol: float,
    state: IntArray,
    budget: int,
) -> int:
    """:func:`solve_tracked` in pieces: at most ``budget`` Newton steps per call (each a
    line search of one to six followed measures, and the derivatives in closed form when
    they are needed). ``state`` (3,) carries ``(iterations, fresh, started)`` between calls,
    ``(0, have_jac, 0)`` to start; every other array as :func:`solve_tracked`. Returns
    :data:`CONVERGED`, :data:`MORE` or :data:`FAILED`."""
    n = lam.shape[0]
    D = form[4]
    t_new = np.empty_like(t_parts)
    if state[2] == 0:
        measure_into(lam, v, zeta, beta, linear, t_parts, c_parts, form, measure, t_new)
        t_parts[:, :] = t_new
        switch_into(eq, v, measure, D, bounds, tol)
        state[2] = 1
    r = np.empty(n)
    r_try = np.empty(n)
    m_try = np.empty(n)
    pieces = 0
    while pieces < budget:
        residual_into(eq, v, measure, D, bounds, r)
        size = _max_abs(r)
        if size <= tol:
            return CONVERGED
        if state[0] == max_iter:
            return FAILED
        if state[1] == 0:  # else Broyden's update of the last step's
            jacobian_into(v, zeta, beta, linear, t_parts, form, measure, jm, jd)
        jac = np.eye(n)
        for i in range(n):
            if eq[i] == NONE and np.sum(np.abs(jm[i])) < 1e-9:
                eq[i] = HOLD
                r[i] = 0.0
            if eq[i] == NONE:
                jac[i] = jm[i]
            elif eq[i] == L_D or eq[i] == U_D:
                jac[i] = jd[i]
        step = _solve_small(jac, -r)
        biggest = _max_abs(step)
        if biggest > 1.0:
            step /= biggest
        old_v = v.copy()
        old_m = measure.copy()
        old_d = np.diag(D).copy()
        for _ in range(6):
            v_try = old_v + step
            measure_into(lam, v_try, zeta, beta, linear, t_parts, c_parts, form, m_try, t_new)
            residual_into(eq, v_try, m_try, D, bounds, r_try)
            if _max_abs(r_try) < size:
                break
            step *= 0.5
        state[1] = 1 if _max_abs(r_try) < 0.25 * size else 0
        dv = v_try - old_v
        norm = dv @ dv
        if norm > 0.0:
            miss_m = np.log(m_try) - np.log(old_m) - jm @ dv
            miss_d = np.log(np.diag(D)) - np.log(old_d) - jd @ dv
            jm += np.outer(miss_m, dv) / norm
            jd += np.outer(miss_d, dv) / norm
        v[:] = v_try
        measure[:] = m_try
        t_parts[:, :] = t_new
        switch_into(eq, v, measure, D, bounds, tol)
        state[0] += 1
        pieces += 1
    return MORE


@compiled
def solve_tracked(
    lam: FloatArray,
    zeta: float,
    beta: FloatArray,
    linear: bool,
    bounds: FloatArray,
    v: FloatArray,
    eq: CodeArray,
    jm: FloatArray,
    jd: FloatArray,
    have_jac: bool,
    t_parts: FloatArray,
    c_parts: FloatArray,
    form: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    measure: FloatArray,
    max_iter: int,
    tol: float,
) -> tuple[int, bool]:
    """Newton's method in ``v = log k`` on the six conditions, the maxima followed.

    All array arguments are updated in place: ``v``, the codes ``eq``, the derivatives
    ``jm = d log measure / dv`` and ``jd = d log diag(D) / dv`` (in closed form,
    :mod:`.jacobian_kernels`, when ``have_jac`` is False or a step converged less than
    fourfold; Broyden's updates otherwise), the maxima ``t_parts`` (P, 6) with signs
    ``c_parts`` (P, 6, 12), the form and the measure (both at the final ``v``). Returns
    ``(iterations, converged)``.
    """
    state = np.zeros(3, dtype=np.int64)
    state[1] = 1 if have_jac else 0
    code = newton_chunk(
        lam, zeta, beta, linear, bounds, v, eq, jm, jd, t_parts, c_parts, form, measure,
        max_iter, tol, state, max_iter + 1,
    )  # fmt: skip
    return int(state[0]), code == CONVERGED


@compiled
def _within(
    lam: FloatArray,
    K: FloatArray,
    zeta: float,
    beta: FloatArray,
    t0: FloatArray,
    corner: FloatArray,
    ceiling: FloatArray,
    D_out: FloatArray,
) -> bool:
    """Whether the followed worst cases of ``(lam, K)`` stay at or below ``ceiling``;
    ``D_out`` gets the modal damping."""
    n = lam.shape[0]
    w, P, Q, C = np.empty(n), np.empty((n, n)), np.empty((n, n)), np.empty((n, n, n))
    modal_into(lam, K, zeta, w, P, Q, C, D_out)
    value, t_new = np.empty(n), np.empty(n)
    track_into(w, C, zeta, beta, t0, corner, value, t_new)
    for i in range(n):
        v = value[i] if math.isfinite(value[i]) else beta[i]
        if v > ceiling[i]:
            return False
    return True


@compiled
def _blend_within(
    lam: FloatArray,
    least: FloatArray,
    top: FloatArray,
    a: float,
    zeta: float,
    beta: FloatArray,
    t0: FloatArray,
    corner: FloatArray,
    ceiling: FloatArray,
    K_out: FloatArray,
    D_out: FloatArray,
) -> bool:
    """:func:`_within` for the blend ``K_out = (1 - a) least + a top`` (``D_out`` its
    damping)."""
    K_out[:, :] = (1.0 - a) * least + a * top
    return _within(lam, K_out, zeta, beta, t0, corner, ceiling, D_out)


@compiled
def vet_raise(
    lam: FloatArray,
    K_target: FloatArray,
    D_target: FloatArray,
    floor: FloatArray,
    zeta: float,
    beta: FloatArray,
    t0: FloatArray,
    corner: FloatArray,
    ceiling: FloatArray,
    hint: float,
    steps: int,
    K_out: FloatArray,
    D_out: FloatArray,
) -> tuple[int, float]:
    """Gains ``>= floor`` near the target whose followed worst cases stay within ``ceiling``.

    First the least raise ``K0 = K* + [floor - K*]_+``. If a worst case would exceed its
    ceiling, the blend ``(1 - a) K0 + a s_max K*`` (``>= floor`` for every ``a`` in [0, 1],
    the Loewner order being convex), with ``s_max`` the largest eigenvalue of ``K*^-1 floor``:
    ``s_max K*`` (every modal frequency times ``sqrt(s_max)``, ``D = sqrt(s_max) D*``) never
    raises a peak. With ``hint`` (the previous step's ``a``) in (0, 1): ``hint``, then
    ``hint / 2`` if it was accepted (the softer kept if accepted too), else ``2 hint``;
    without, ``2^-steps`` then ``2^-(steps // 2)``; else ``s_max K*``. Where a blend's worst
    cases grow with ``a`` that is the smallest accepted of the weights tried, in at most
    three followed worst cases. Returns ``(code, a)``: code 0 when the target clears the
    floor (outputs untouched), 1 the least raise, 2 a blend, 3 ``s_max K*``.
    """
    if not raise_to_floor(K_target, floor, K_out):
        return 0, 0.0
    if _within(lam, K_out, zeta, beta, t0, corner, ceiling, D_out):
        return 1, 0.0
    least = K_out.copy()
    L, _ = cholesky(K_target)
    M = lower_solve(L, lower_solve(L, floor).T.copy())
    s_max = max(1.0, sym_eig(M)[0][-1])
    top = s_max * K_target
    trial = np.empty_like(K_out)
    D_trial = np.empty_like(D_out)
    if 0.0 < hint < 1.0:  # about the previous step's, which usually changes little
        if _blend_within(lam, least, top, hint, zeta, beta, t0, corner, ceiling, K_out, D_out):
            half = 0.5 * hint
            if _blend_within(
                lam, least, top, half, zeta, beta, t0, corner, ceiling, trial, D_trial
            ):
                K_out[:, :] = trial
                D_out[:, :] = D_trial
                return 2, half
            return 2, hint
        tries = (2.0 * hint, 1.0)
    else:  # the smallest first: the first accepted is kept
        tries = (0.5**steps, 0.5 ** (steps // 2))
    for a in tries:
        if a >= 1.0:
            break
        if _blend_within(lam, least, top, a, zeta, beta, t0, corner, ceiling, trial, D_trial):
            K_out[:, :] = trial
            D_out[:, :] = D_trial
            return 2, a
    K_out[:, :] = top
    D_out[:, :] = math.sqrt(s_max) * D_target
    return 3, 1.0
