"""Compiled loops (numba) of the coupled 12-state closed loop: the zero-order-hold step,
simulation and input reconstruction over runs of equal matrices, the stability floor of the
rate limit, and the modal damping.

The exponential is a Taylor series with scaling and squaring: with ``X = A ts / 2^s`` scaled
so that ``||X||_1 <= 1/2``, fourteen terms of ``phi1(X) = sum_j X^j / (j + 1)!`` leave a
truncation error below ``0.5^14 / 15! ~ 5e-17``; ``expm(X) = I + X phi1(X)`` and the held
input's response ``Gamma = phi1(X) B ts / 2^s``, then ``s`` doublings
``(E, G) -> (E E, E G + G)``. The callers (:mod:`.replay_step`, :mod:`.stability`,
:mod:`.online`) check shapes and values; arrays are float64 (indices intp).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numpy.typing import NDArray

from impplan_cli.jitcache import use_source_stamps

use_source_stamps()  # before the first compiled loop is defined

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
_F = TypeVar("_F", bound=Callable[..., Any])

_TERMS = 14
_INV_FACT = np.array([1.0 / math.factorial(j) for j in range(_TERMS + 2)])


def compiled(fn: _F) -> _F:
    """Compile ``fn`` in nopython mode, with the machine code cached on disk."""
    return cast(_F, numba.njit(cache=True, nogil=True)(fn))


@compiled
def matmul(A: FloatArray, B: FloatArray) -> FloatArray:
    """``A @ B`` by plain loops (for the small matrices here, faster than a BLAS call)."""
    n, m, p = A.shape[0], A.shape[1], B.shape[1]
    out = np.zeros((n, p))
    for i in range(n):
        for k in range(m):
            a = A[i, k]
            if a != 0.0:
                for j in range(p):
                    out[i, j] += a * B[k, j]
    return out


@compiled
def cholesky(A: FloatArray) -> tuple[FloatArray, bool]:
    """Lower Cholesky factor of the symmetric part of ``A``; False if not positive definite."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return L, False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = 0.5 * (A[i, j] + A[j, i])
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return L, True


@compiled
def lower_solve(L: FloatArray, B: FloatArray) -> FloatArray:
    """``L^-1 B`` for lower-triangular ``L``."""
    n, m = B.shape
    X = np.empty((n, m))
    for c in range(m):
        for i in range(n):
            s = B[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
    return X


@compiled
def sym_eig(A: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eigenvalues (ascending) and eigenvectors (columns) of the symmetric part of a small
    ``A``, by cyclic Jacobi rotations (accurate to rounding; a diagonal ``A`` is left exact)."""
    n = A.shape[0]
    M = 0.5 * (A + A.T)
    V = np.eye(n)
    for _ in range(50):
        off = 0.0
        diag = 0.0
        for p in range(n):
            diag += M[p, p] * M[p, p]
            for q in range(p + 1, n):
                off += M[p, q] * M[p, q]
        if off <= 1e-36 * diag or off == 0.0:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = M[p, q]
                if apq == 0.0:
                    continue
                theta = (M[q, q] - M[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                # the rotation on both sides, M kept symmetric: rows p and q once
                app, aqq = M[p, p], M[q, q]
                for k in range(n):
                    if k != p and k != q:
                        mkp, mkq = M[k, p], M[k, q]
                        M[k, p] = M[p, k] = c * mkp - s * mkq
                        M[k, q] = M[q, k] = s * mkp + c * mkq
                M[p, p] = c * c * app - 2.0 * s * c * apq + s * s * aqq
                M[q, q] = s * s * app + 2.0 * s * c * apq + c * c * aqq
                M[p, q] = 0.0
                M[q, p] = 0.0
                for k in range(n):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    vals = np.empty(n)
    for i in range(n):
        vals[i] = M[i, i]
    order = np.argsort(vals)
    return vals[order], V[:, order].copy()


@compiled
def expm_pair(X: FloatArray, Y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(expm(X), phi1(X) Y)`` with ``phi1(X) = sum_j X^j / (j + 1)!``."""
    n = X.shape[0]
    norm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(X[i, j])
        norm = max(norm, col)
    s = 0
    while norm > 0.5 and s < 1100:  # (2^1100 exceeds every finite norm: bounded for inf too)
        norm *= 0.5
        s += 1
    scale = 0.5**s
    Xs = X * scale
    S = np.eye(n) * _INV_FACT[_TERMS + 1]
    for j in range(_TERMS - 1, -1, -1):
        S = matmul(Xs, S)
        for i in range(n):
            S[i, i] += _INV_FACT[j + 1]
    E = matmul(Xs, S)
    for i in range(n):
        E[i, i] += 1.0
    G = matmul(S, Y * scale)
    for _ in range(s):
        G = matmul(E, G) + G
        E = matmul(E, E)
    return E, G


@compiled
def closed_loop_into(lam: FloatArray, K: FloatArray, D: FloatArray, A: FloatArray) -> FloatArray:
    """``A = [[0, I], [-Lambda^-1 K, -Lambda^-1 D]]`` into ``A`` (12, 12); returns ``Lambda^-1``."""
    n = lam.shape[0]
    inv = np.asarray(np.linalg.inv(lam), np.float64)
    A[:, :] = 0.0
    for i in range(n):
        A[i, n + i] = 1.0
    A[n:, :n] = -matmul(inv, K)
    A[n:, n:] = -matmul(inv, D)
    return inv


@compiled
def discretize_into(
    lam: FloatArray,
    K: FloatArray,
    D: FloatArray,
    ts: FloatArray,
    phi: FloatArray,
    gamma: FloatArray,
) -> None:
    """Zero-order-hold ``(Phi, Gamma)`` of U systems (U, 6, 6) into (U, 12, 12) and (U, 12, 6)."""
    n = lam.shape[1]
    A = np.empty((2 * n, 2 * n))
    B = np.zeros((2 * n, n))
    for r in range(lam.shape[0]):
        inv = closed_loop_into(lam[r], K[r], D[r], A)
        B[n:, :] = inv
        E, G = expm_pair(A * ts[r], B * ts[r])
        phi[r] = E
        gamma[r] = G


@compiled
def simulate_into(
    phi: FloatArray, gamma: FloatArray, run: IntArray, u: FloatArray, out: FloatArray
) -> None:
    """``z[n+1] = Phi[run[n]] z[n] + Gamma[run[n]] u[n]``; ``out`` (N + 1, 6, 2) holds ``z[0]``.

    ``out[n, i, 0]`` is ``x_i``, ``out[n, i, 1]`` is ``x_i'``.
    """
    n_ax = u.shape[1]
    z = np.empty(2 * n_ax)
    nxt = np.empty(2 * n_ax)
    for i in range(n_ax):
        z[i] = out[0, i, 0]
        z[n_ax + i] = out[0, i, 1]
    for n in range(u.shape[0]):
        p = phi[run[n]]
        g = gamma[run[n]]
        for a in range(2 * n_ax):
            acc = 0.0
            for b in range(2 * n_ax):
                acc += p[a, b] * z[b]
            for b in range(n_ax):
                acc += g[a, b] * u[n, b]
            nxt[a] = acc
        for a in range(2 * n_ax):
            z[a] = nxt[a]
        for i in range(n_ax):
            out[n + 1, i, 0] = z[i]
            out[n + 1, i, 1] = z[n_ax + i]


@compiled
def invert_into(
    g_next: FloatArray,
    g_now: FloatArray,
    run: IntArray,
    x: FloatArray,
    v: FloatArray,
    out: FloatArray,
) -> None:
    """``u[n] = G z[n+1] - (G Phi) z[n]`` with the (U, 6, 12) maps of each run; out (N-1, 6)."""
    n_ax = x.shape[1]
    for n in range(out.shape[0]):
        a1 = g_next[run[n]]
        a0 = g_now[run[n]]
        for i in range(n_ax):
            acc = 0.0
            for b in range(n_ax):
                acc += a1[i, b] * x[n + 1, b] + a1[i, n_ax + b] * v[n + 1, b]
                acc -= a0[i, b] * x[n, b] + a0[i, n_ax + b] * v[n, b]
            out[n, i] = acc


@compiled
def weight_into(lam: FloatArray, K: FloatArray, eps: float, W: FloatArray) -> None:
    """``W = [[Lambda, eps Lambda], [eps Lambda, Lambda K^-1 Lambda]]`` into (12, 12)."""
    n = lam.shape[0]
    W[:n, :n] = lam
    W[:n, n:] = eps * lam
    W[n:, :n] = eps * lam
    L, _ = cholesky(K)
    Y = lower_solve(L, lam)  # L^-1 Lambda, so Lambda K^-1 Lambda = Y^T Y
    H = matmul(Y.T.copy(), Y)
    W[n:, n:] = 0.5 * (H + H.T)


@compiled
def step_matrix(lam: FloatArray, K: FloatArray, D: FloatArray, ts: float) -> FloatArray:
    """``Phi = expm(A ts)`` (12, 12) of the closed loop ``A = [[0, I], [M, N]]``,
    ``M = -Lambda^-1 K``, ``N = -Lambda^-1 D``.

    The Taylor series of the module docstring with scaling and squaring, summed by Horner's
    rule, ``E <- I + X E / j``; ``X E`` costs half a 12x12 product (its top rows are the
    bottom rows of ``E`` times ``ts``), and the series stops at the first ``m`` with
    ``||X||_1^(m+1) / (m+1)! <= 2^-60`` (14 terms at ``||X||_1 = 1/2``, 9 at 0.03).
    """
    n = lam.shape[0]
    inv = np.asarray(np.linalg.inv(lam), np.float64)
    M = -matmul(inv, K)
    N = -matmul(inv, D)
    norm = 0.0
    for j in range(n):
        cm, cn = 0.0, ts
        for i in range(n):
            cm += abs(M[i, j])
            cn += abs(N[i, j])
        norm = max(norm, ts * cm, ts * cn)
    s = 0
    while norm > 0.5 and s < 1100:  # (2^1100 exceeds every finite norm: bounded for inf too)
        norm *= 0.5
        s += 1
    h = ts * 0.5**s
    M *= h
    N *= h
    terms = 1
    term = norm
    while term > 8.7e-19 and terms < _TERMS:  # 2^-60
        terms += 1
        term *= norm / terms
    E = np.eye(2 * n)
    XE = np.empty((2 * n, 2 * n))
    for j in range(terms, 0, -1):
        inv_j = 1.0 / j
        for i in range(n):
            for c in range(2 * n):
                XE[i, c] = h * E[n + i, c]
                XE[n + i, c] = 0.0
            for k in range(n):
                m, q = M[i, k], N[i, k]
                for c in range(2 * n):
                    XE[n + i, c] += m * E[k, c] + q * E[n + k, c]
        for a in range(2 * n):
            for c in range(2 * n):
                E[a, c] = XE[a, c] * inv_j
            E[a, a] += 1.0
    for _ in range(s):
        E = matmul(E, E)
    return E


@compiled
def stiffness_floor(
    lam0: FloatArray,
    K0: FloatArray,
    D0: FloatArray,
    lam1: FloatArray,
    ts: float,
    eps: float,
    margin: float,
    floor: FloatArray,
) -> bool:
    """The least stiffness (Loewner order) for the next step, into ``floor`` (6, 6).

    With ``Phi`` the step of ``(Lambda0, K0, D0)``, ``W0`` the weight of ``(Lambda0, K0)``,
    ``Delta = W0 - Phi^T W0 Phi`` and ``R = W0 - margin Delta - Phi^T [[L1, e L1], [e L1, 0]] Phi``
    (``L1 = Lambda1``), every ``K1 >= floor = L1 B R^-1 B^T L1`` (``B`` the velocity rows of
    ``Phi``) gives ``Phi^T W1 Phi <= W0 - margin Delta``. Returns False (floor untouched)
    when ``R`` is not positive definite: then no stiffness keeps the step's decrease.
    """
    n = lam0.shape[0]
    phi = step_matrix(lam0, K0, D0, ts)
    phi_t = phi.T.copy()
    W0 = np.empty((2 * n, 2 * n))
    weight_into(lam0, K0, eps, W0)
    G = margin * W0  # margin W0 - [[L1, e L1], [e L1, 0]]
    for i in range(n):
        for j in range(n):
            G[i, j] -= lam1[i, j]
            G[i, n + j] -= eps * lam1[i, j]
            G[n + i, j] -= eps * lam1[i, j]
    R = (1.0 - margin) * W0 + matmul(phi_t, matmul(G, phi))
    C, ok = cholesky(R)
    if not ok:
        return False
    Y = lower_solve(C, phi_t[:, n:].copy())  # C^-1 B^T, so B R^-1 B^T = Y^T Y
    G = matmul(Y.T.copy(), Y)
    F = matmul(lam1, matmul(0.5 * (G + G.T), lam1))
    floor[:, :] = 0.5 * (F + F.T)
    return True


@compiled
def raise_to_floor(target: FloatArray, floor: FloatArray, out: FloatArray) -> bool:
    """``out = target + [floor - target]_+`` (the positive part); True where it differs.

    The result is ``>= target`` and ``>= floor`` in the Loewner order, and equals ``target``
    when ``target >= floor``.
    """
    out[:, :] = target
    if cholesky(target - floor)[1]:  # target > floor: the usual case, without the eigenvalues
        return False
    vals, vecs = sym_eig(floor - target)
    if vals[-1] <= 0.0:
        return False
    for j in range(vals.shape[0]):
        if vals[j] > 0.0:
            for a in range(out.shape[0]):
                for b in range(out.shape[1]):
                    out[a, b] += vals[j] * vecs[a, j] * vecs[b, j]
    return True


@compiled
def modal_damping_into(lam: FloatArray, K: FloatArray, zeta: float, out: FloatArray) -> None:
    """``D = 2 zeta Lambda # K`` (the geometric mean, see :mod:`.matrices`) into ``out``.

    With ``Lambda = L L^T``: ``Lambda # K = L (L^-1 K L^-T)^(1/2) L^T``.
    """
    L, _ = cholesky(lam)
    Y = lower_solve(L, K)
    Kt = lower_solve(L, Y.T.copy())
    w2, U = sym_eig(Kt)
    root = matmul(U * np.sqrt(np.maximum(w2, 0.0)), U.T.copy())
    D = matmul(L, matmul(root, L.T.copy()))
    out[:, :] = zeta * (D + D.T)
