"""Compiled pieces (numba) of the modal form of the coupled closed loop: the form itself,
the closed-form modal responses, following each axis' worst-case maximum, and the cheap
checks of a matrix (finite, symmetric, positive definite) on the control-loop path.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.coupled.kernels import cholesky, compiled, lower_solve, matmul, sym_eig

FloatArray = NDArray[np.float64]


@compiled
def modal_into(
    lam: FloatArray,
    K: FloatArray,
    zeta: float,
    w: FloatArray,
    P: FloatArray,
    Q: FloatArray,
    C: FloatArray,
    D: FloatArray,
) -> None:
    """The modal form of :mod:`.matrices` (``w``, ``P``, ``Q``, ``C``, ``D``) into the arrays.

    With the Cholesky factor ``Lambda = L L^T`` and ``L^-1 K L^-T = U diag(w^2) U^T``:
    ``Q = U^T L^T``, ``P = L^-T U``; ``D = Q^T diag(2 zeta w) Q`` is ``2 zeta Lambda # K``
    whichever factor of ``Lambda`` is used.
    """
    n = lam.shape[0]
    L, _ = cholesky(lam)
    Y = lower_solve(L, K)  # L^-1 K
    Kt = lower_solve(L, Y.T.copy())  # L^-1 K L^-T (K symmetric)
    w2, U = sym_eig(Kt)
    for j in range(n):
        w[j] = math.sqrt(max(w2[j], 0.0))
    Q[:, :] = matmul(U.T.copy(), L.T.copy())
    # P = L^-T U: solve L^T P = U by back substitution
    for c in range(n):
        for i in range(n - 1, -1, -1):
            s = U[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * P[k, c]
            P[i, c] = s / L[i, i]
    for i in range(n):
        for j in range(n):
            s = 0.0
            for m in range(n):
                s += Q[m, i] * (2.0 * zeta * w[m]) * Q[m, j]
            D[i, j] = s
    for i in range(n):
        for j in range(i + 1, n):
            avg = 0.5 * (D[i, j] + D[j, i])
            D[i, j] = avg
            D[j, i] = avg
    for i in range(n):
        for j in range(n):
            for k in range(n):
                C[i, j, k] = P[i, j] * Q[j, k]


@compiled
def mode_functions(t: float, w: float, zeta: float) -> tuple[float, ...]:
    """``(a, b, a', b', a'', b'')`` of one mode at ``t`` (see :mod:`.peaks.worst_case`)."""
    tau = w * t
    if zeta < 1.0:
        wd = math.sqrt(1.0 - zeta * zeta)
        env = math.exp(-zeta * tau)
        c, s = math.cos(wd * tau), math.sin(wd * tau)
        a, b = env * (c + zeta * s / wd), env * s / (wd * w)
    elif zeta == 1.0:
        env = math.exp(-tau)
        a, b = (1.0 + tau) * env, t * env
    else:
        r = math.sqrt(zeta * zeta - 1.0)
        slow, fast = math.exp(-(zeta - r) * tau), math.exp(-(zeta + r) * tau)
        ch, sh = 0.5 * (slow + fast), 0.5 * (slow - fast)
        a, b = ch + zeta * sh / r, sh / (r * w)
    w2, two_zw = w * w, 2.0 * zeta * w
    da, db = -w2 * b, a - two_zw * b
    return a, b, da, db, -w2 * db, da - two_zw * db


@compiled
def modal_rows_into(
    t: FloatArray,
    w: FloatArray,
    C: FloatArray,
    zeta: float,
    pos: FloatArray,
    vel: FloatArray,
    acc: FloatArray,
) -> None:
    """Rows of ``Phi``, ``Phi'``, ``Phi''`` (M, 6, 12) of a modal form at times ``t`` (M,)."""
    n = w.shape[0]
    f = np.empty((6, n))
    for m in range(t.shape[0]):
        for j in range(n):
            a, b, da, db, dda, ddb = mode_functions(t[m], w[j], zeta)
            f[0, j], f[1, j], f[2, j], f[3, j], f[4, j], f[5, j] = a, b, da, db, dda, ddb
        for i in range(n):
            for k in range(n):
                s0 = s1 = s2 = s3 = s4 = s5 = 0.0
                for j in range(n):
                    c = C[i, j, k]
                    s0 += f[0, j] * c
                    s1 += f[1, j] * c
                    s2 += f[2, j] * c
                    s3 += f[3, j] * c
                    s4 += f[4, j] * c
                    s5 += f[5, j] * c
                pos[m, i, k], pos[m, i, n + k] = s0, s1
                vel[m, i, k], vel[m, i, n + k] = s2, s3
                acc[m, i, k], acc[m, i, n + k] = s4, s5


@compiled
def track_into(
    w: FloatArray,
    C: FloatArray,
    zeta: float,
    beta: FloatArray,
    t0: FloatArray,
    corner: FloatArray,
    value: FloatArray,
    t_out: FloatArray,
) -> None:
    """Follow each axis' maximum from ``t0`` (6,) with its signs ``corner`` (6, 12).

    Newton on the stationary condition of ``g = Phi_i (corner_i beta)``, steps kept within a
    factor 2; ``value`` gets ``f_i = sum_k |Phi_ik| beta_k`` at the result. NaN in, NaN out.
    """
    n = w.shape[0]
    alpha = np.empty(n)
    gamma = np.empty(n)
    fa = np.empty(n)
    fb = np.empty(n)
    for i in range(n):
        t = t0[i]
        if not math.isfinite(t):
            value[i] = math.nan
            t_out[i] = math.nan
            continue
        for j in range(n):
            sa, sg = 0.0, 0.0
            for k in range(n):
                sa += C[i, j, k] * corner[i, k] * beta[k]
                sg += C[i, j, k] * corner[i, n + k] * beta[n + k]
            alpha[j], gamma[j] = sa, sg
        for _ in range(12):
            g1, g2 = 0.0, 0.0
            for j in range(n):
                _, _, da, db, dda, ddb = mode_functions(t, w[j], zeta)
                g1 += alpha[j] * da + gamma[j] * db
                g2 += alpha[j] * dda + gamma[j] * ddb
            new = t - g1 / g2 if g2 < 0.0 else t
            new = min(max(new, 0.5 * t), 2.0 * t)
            done = abs(new - t) <= 1e-13 * new
            t = new
            if done:
                break
        for j in range(n):
            fa[j], fb[j] = mode_functions(t, w[j], zeta)[:2]
        total = 0.0
        for k in range(n):
            px, pv = 0.0, 0.0
            for j in range(n):
                px += fa[j] * C[i, j, k]
                pv += fb[j] * C[i, j, k]
            total += abs(px) * beta[k] + abs(pv) * beta[n + k]
        value[i] = total
        t_out[i] = t


@compiled
def spd_code(a: FloatArray, rtol: float) -> int:
    """0 for a finite symmetric positive definite matrix; 1 not finite, 2 not symmetric,
    3 not positive definite (the caller names what is wrong)."""
    n = a.shape[0]
    if a.shape[1] != n:
        return 4
    scale = 0.0
    for i in range(n):
        for j in range(n):
            if not math.isfinite(a[i, j]):
                return 1
            scale = max(scale, abs(a[i, j]))
    for i in range(n):
        for j in range(i + 1, n):
            if abs(a[i, j] - a[j, i]) > rtol * scale:
                return 2
    # Cholesky: positive pivots throughout
    L = np.zeros((n, n))
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return 3
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = 0.5 * (a[i, j] + a[j, i])
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return 0


@compiled
def positive_code(b: FloatArray) -> int:
    """0 when every entry is finite and > 0, else 1."""
    for x in b:
        if not (x > 0.0 and x < math.inf):
            return 1
    return 0


@compiled
def stack_code(stack: FloatArray, rtol: float) -> int:
    """:func:`spd_code` of each (R, n, n) matrix: 0 when all are fine, else the first code."""
    for r in range(stack.shape[0]):
        code = spd_code(stack[r], rtol)
        if code:
            return code
    return 0
