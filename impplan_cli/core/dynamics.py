"""Exact sampled dynamics of the per-axis closed loop ``m x'' + c x' + k x = u``.

Each axis of the torso error is a mass-spring-damper. With ``m``, ``c``, ``k`` and
the input force ``u`` held constant over a sampling step of ``ts`` seconds (zero-order
hold), the state ``s = (x, xdot)`` advances exactly as

    s[n+1] = Phi[n] @ s[n] + Gamma[n] * u[n],

with ``Phi = expm(A ts)`` and ``Gamma = (integral of expm(A t) dt over the step) @ B`` for
``A = [[0, 1], [-k/m, -c/m]]`` and ``B = [0, 1/m]``. :func:`discretize` computes both in
closed form for every damping regime (under-, critically and over-damped, and ``k = 0``)
without cancellation near critical damping; :func:`scan_affine` then runs the recursion
as a parallel prefix scan over the affine maps, in numpy, with no Python loop per sample.

Units: ``m`` in kg (kg m^2), ``c`` in N s/m (N m s/rad), ``k`` in N/m (N m/rad),
``u`` in N (N m), ``ts`` in s, ``x`` in m (rad), ``xdot`` in m/s (rad/s).

Example:
    >>> import numpy as np
    >>> phi, gamma = discretize(30.0, 140.0, 500.0, 0.0025)
    >>> states = simulate_affine(phi[None], gamma[None], np.zeros(1), np.array([0.01, 0.0]))
    >>> states.shape
    (2, 2)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

_SERIES_TERMS = 24
"""Terms of the power series used where all eigenvalues times ``ts`` lie in the unit disc."""

_Q_TERMS = 12
"""Terms of the series in ``q`` for ``cosh(sqrt(q))`` and ``sinh(sqrt(q))/sqrt(q)``, |q| <= 1."""

_PIECE = 1 << 15
"""Parameters discretised at a time (working arrays that fit in the cache)."""

DEFAULT_BLOCK = 8192
"""Samples per block of :func:`scan_affine`."""


def _terms(bound: float, most: int, power: int = 1) -> int:
    """Terms of a series with terms ``(j + 1) bound^(power j) / (power j + 1)!`` for a
    truncation error below 1e-17 relative to the leading 1 (at most ``most``)."""
    term = 1.0
    for j in range(1, most):
        for i in range(power * (j - 1) + 2, power * j + 2):
            term /= i
        term *= bound**power
        if (j + 1) * term < 1e-17:
            return j + 1
    return most


def _q_series(q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``cosh(sqrt(q))`` and ``sinh(sqrt(q))/sqrt(q)`` for |q| <= 1, any sign (entire in q)."""
    cosh_ = np.zeros_like(q)
    sinhc = np.zeros_like(q)
    bound = float(np.sqrt(np.max(np.abs(q), initial=0.0)))
    for n in range(_terms(bound, _Q_TERMS, power=2) - 1, -1, -1):
        # Horner: sum q^n/(2n)!, sum q^n/(2n+1)!
        cosh_ = 1.0 + q * cosh_ / ((2 * n + 1) * (2 * n + 2))
        sinhc = 1.0 + q * sinhc / ((2 * n + 2) * (2 * n + 3))
    return cosh_, sinhc


def _exp_divided_differences(
    p: FloatArray, q: FloatArray, r: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Symmetric functions of the eigenvalues ``z1, z2`` of ``A ts``.

    With ``z1 + z2 = -2p``, ``z1 z2 = r`` and ``q = p^2 - r`` (so ``z = -p ± sqrt(q)``), returns

    - ``F = (exp(z1) + exp(z2)) / 2 = exp(-p) cosh(sqrt(q))``,
    - ``E = exp[z1, z2] = exp(-p) sinh(sqrt(q)) / sqrt(q)``,
    - ``G = exp[0, z1, z2]``, the second divided difference of ``exp`` at ``0, z1, z2``,

    each evaluated by the formula that is free of cancellation in its region.
    """
    rho = np.abs(p) + np.sqrt(np.abs(q))  # bounds |z1| and |z2|
    small = rho <= 1.0
    if np.all(small):  # the usual case at log rates: no masking needed
        return _small_series(p, q, r, rho)
    F = np.empty_like(p)
    E = np.empty_like(p)
    G = np.empty_like(p)
    if np.any(small):
        F[small], E[small], G[small] = _small_series(p[small], q[small], r[small], rho[small])

    big = ~small
    if np.any(big):
        pb, qb, rb = p[big], q[big], r[big]
        Fb = np.empty_like(pb)
        Eb = np.empty_like(pb)
        mid = np.abs(qb) <= 1.0
        if np.any(mid):
            cosh_, sinhc = _q_series(qb[mid])
            decay = np.exp(-pb[mid])
            Fb[mid] = decay * cosh_
            Eb[mid] = decay * sinhc
        under = qb < -1.0
        if np.any(under):
            w = np.sqrt(-qb[under])
            decay = np.exp(-pb[under])
            Fb[under] = decay * np.cos(w)
            Eb[under] = decay * np.sin(w) / w
        over = qb > 1.0
        if np.any(over):
            mu = np.sqrt(qb[over])
            z_small = -rb[over] / (pb[over] + mu)  # -p + mu without cancellation
            z_large = -pb[over] - mu
            e_small, e_large = np.exp(z_small), np.exp(z_large)
            Fb[over] = 0.5 * (e_small + e_large)
            Eb[over] = (e_small - e_large) / (2.0 * mu)
        Gb = np.empty_like(pb)
        # Well away from r = 0: G = (1 - Phi11) / r, Phi11 = F + p E.
        stiff = rb >= 0.1
        Gb[stiff] = (1.0 - (Fb[stiff] + pb[stiff] * Eb[stiff])) / rb[stiff]
        # r < 0.1 and rho > 1 imply two real eigenvalues at least 0.9 apart.
        soft = ~stiff
        if np.any(soft):
            mu = np.sqrt(qb[soft])
            z_small = -rb[soft] / (pb[soft] + mu)
            z_large = -pb[soft] - mu
            Gb[soft] = (_phi1(z_small) - _phi1(z_large)) / (z_small - z_large)
        F[big], E[big], G[big] = Fb, Eb, Gb
    return F, E, G


def _small_series(
    p: FloatArray, q: FloatArray, r: FloatArray, rho: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``F, E, G`` of :func:`_exp_divided_differences` where all |z| <= 1.

    Power series in the eigenvalues, through the recurrence of the complete homogeneous
    symmetric polynomials of ``z1, z2``: ``h_j = s h_{j-1} - r h_{j-2}`` with ``s = -2p``.
    """
    s = -2.0 * p
    h_prev = np.zeros_like(s)
    h = np.ones_like(s)
    e_sum = np.zeros_like(s)
    g_sum = np.zeros_like(s)
    fact1 = 1.0  # (j+1)!
    fact2 = 2.0  # (j+2)!
    for j in range(_terms(float(np.max(rho, initial=0.0)), _SERIES_TERMS)):
        e_sum += h / fact1
        g_sum += h / fact2
        h, h_prev = s * h - r * h_prev, h
        fact1 *= j + 2
        fact2 *= j + 3
    cosh_, _ = _q_series(q)
    return np.exp(-p) * cosh_, e_sum, g_sum


def _phi1(z: FloatArray) -> FloatArray:
    """``(exp(z) - 1) / z``, equal to 1 at ``z = 0``."""
    out = np.ones_like(z)
    nz = z != 0.0
    out[nz] = np.expm1(z[nz]) / z[nz]
    return out


def discretize(m: ArrayLike, c: ArrayLike, k: ArrayLike, ts: ArrayLike) -> tuple[Any, Any]:
    """Exact zero-order-hold discretisation of ``m x'' + c x' + k x = u``.

    All arguments broadcast together to a shape ``S`` (e.g. samples by axes).

    Args:
        m: Mass or inertia, kg (kg m^2); positive.
        c: Total damping, N s/m (N m s/rad); non-negative.
        k: Stiffness, N/m (N m/rad); non-negative.
        ts: Step length, s; positive.

    Returns:
        ``(Phi, Gamma)``: ``Phi`` of shape ``S + (2, 2)``, the state transition over one step,
        and ``Gamma`` of shape ``S + (2,)``, the response of ``(x, xdot)`` to a unit force held
        over the step, so that ``s[n+1] = Phi @ s[n] + Gamma * u[n]``.

    Raises:
        ValueError: A parameter is not finite or out of its range.
    """
    m_, c_, k_, ts_ = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (m, c, k, ts)))
    for name, value, ok in (
        ("m", m_, m_ > 0),
        ("c", c_, c_ >= 0),
        ("k", k_, k_ >= 0),
        ("ts", ts_, ts_ > 0),
    ):
        bad = ~(np.isfinite(value) & ok)
        if np.any(bad):
            first = value[bad].flat[0]
            raise ValueError(f"{name} out of range ({first}); need m > 0, c >= 0, k >= 0, ts > 0")
    shape = m_.shape
    m_all, c_all, k_all, h_all = (np.ravel(v) for v in (m_, c_, k_, ts_))
    phi = np.empty((m_all.size, 2, 2))
    gamma = np.empty((m_all.size, 2))
    for lo in range(0, m_all.size, _PIECE):  # pieces that stay in cache
        hi = min(lo + _PIECE, m_all.size)
        m1, c1, k1, h = m_all[lo:hi], c_all[lo:hi], k_all[lo:hi], h_all[lo:hi]
        p = 0.5 * c1 / m1 * h
        r = k1 / m1 * h * h
        q = p * p - r
        F, E, G = _exp_divided_differences(p, q, r)
        phi[lo:hi, 0, 0] = F + p * E
        phi[lo:hi, 0, 1] = h * E
        phi[lo:hi, 1, 0] = -(r / h) * E
        phi[lo:hi, 1, 1] = F - p * E
        gamma[lo:hi, 0] = h * h * G / m1
        gamma[lo:hi, 1] = h * E / m1
    return phi.reshape((*shape, 2, 2)), gamma.reshape((*shape, 2))


def _compose_prefix(
    a: list[FloatArray], b: list[FloatArray]
) -> tuple[list[FloatArray], list[FloatArray]]:
    """Inclusive prefix compositions of affine maps ``s -> A s + b`` along axis 0.

    ``a`` holds the four entries ``(a11, a12, a21, a22)`` and ``b`` the two of ``b``, each an
    array of shape ``(n, ...)``. Entry ``i`` of the result is map ``i`` after map ``i-1`` ...
    after map ``0``. Work-efficient recursive doubling: pairs are combined, the pairs'
    prefixes computed recursively, and the even entries filled in from them.
    """
    n = a[0].shape[0]
    if n == 1:
        return a, b
    a11, a12, a21, a22 = a
    b1, b2 = b
    # Pair (2j, 2j+1): map 2j+1 after map 2j.
    lo, hi = slice(0, n - 1, 2), slice(1, n, 2)
    p11 = a11[hi] * a11[lo] + a12[hi] * a21[lo]
    p12 = a11[hi] * a12[lo] + a12[hi] * a22[lo]
    p21 = a21[hi] * a11[lo] + a22[hi] * a21[lo]
    p22 = a21[hi] * a12[lo] + a22[hi] * a22[lo]
    q1 = a11[hi] * b1[lo] + a12[hi] * b2[lo] + b1[hi]
    q2 = a21[hi] * b1[lo] + a22[hi] * b2[lo] + b2[hi]
    (c11, c12, c21, c22), (d1, d2) = _compose_prefix([p11, p12, p21, p22], [q1, q2])
    out_a = [np.empty_like(v) for v in a]
    out_b = [np.empty_like(v) for v in b]
    for dst, src in zip(out_a + out_b, (c11, c12, c21, c22, d1, d2), strict=True):
        dst[1:n:2] = src  # odd entries are the pairs' prefixes
    for dst, src in zip(out_a + out_b, (a11, a12, a21, a22, b1, b2), strict=True):
        dst[0] = src[0]
    # Even entries 2j (j >= 1): map 2j after prefix 2j-1.
    ev, od = slice(2, n, 2), slice(1, n - 1, 2)
    if n > 2:
        out_a[0][ev] = a11[ev] * c11[: (n - 1) // 2] + a12[ev] * c21[: (n - 1) // 2]
        out_a[1][ev] = a11[ev] * c12[: (n - 1) // 2] + a12[ev] * c22[: (n - 1) // 2]
        out_a[2][ev] = a21[ev] * c11[: (n - 1) // 2] + a22[ev] * c21[: (n - 1) // 2]
        out_a[3][ev] = a21[ev] * c12[: (n - 1) // 2] + a22[ev] * c22[: (n - 1) // 2]
        e1, e2 = out_b[0][od], out_b[1][od]
        out_b[0][ev] = a11[ev] * e1 + a12[ev] * e2 + b1[ev]
        out_b[1][ev] = a21[ev] * e1 + a22[ev] * e2 + b2[ev]
    return out_a, out_b


def scan_affine(
    A: ArrayLike, b: ArrayLike, x0: ArrayLike, *, block: int = DEFAULT_BLOCK
) -> FloatArray:
    """States of ``s[n+1] = A[n] @ s[n] + b[n]`` from ``s[0] = x0``.

    The steps are processed in blocks of ``block`` samples; within a block the affine maps
    are combined by a parallel prefix scan in numpy, and each block starts from the last
    state of the previous one.

    Args:
        A: Transition matrices, shape ``(N, ..., 2, 2)``.
        b: Offsets, shape ``(N, ..., 2)``.
        x0: Initial state, shape ``(..., 2)`` (broadcast to the trailing shape of ``b``).
        block: Samples per block (memory is proportional to it).

    Returns:
        States of shape ``(N + 1, ..., 2)``; row 0 is ``x0``.
    """
    A_ = np.asarray(A, dtype=np.float64)
    b_ = np.asarray(b, dtype=np.float64)
    if A_.shape[-2:] != (2, 2) or b_.shape[-1] != 2 or A_.shape[:-1] != b_.shape:
        raise ValueError(f"need A (N,...,2,2) and b (N,...,2); got {A_.shape} and {b_.shape}")
    if block < 1:
        raise ValueError(f"block must be positive ({block})")
    n = A_.shape[0]
    tail = b_.shape[1:-1]
    out = np.empty((n + 1, *tail, 2))
    state = np.broadcast_to(np.asarray(x0, dtype=np.float64), (*tail, 2)).copy()
    out[0] = state
    for start in range(0, n, block):
        stop = min(start + block, n)
        a_parts = [A_[start:stop, ..., i, j] for i in (0, 1) for j in (0, 1)]
        b_parts = [b_[start:stop, ..., 0], b_[start:stop, ..., 1]]
        (c11, c12, c21, c22), (d1, d2) = _compose_prefix(a_parts, b_parts)
        s1, s2 = state[..., 0], state[..., 1]
        out[start + 1 : stop + 1, ..., 0] = c11 * s1 + c12 * s2 + d1
        out[start + 1 : stop + 1, ..., 1] = c21 * s1 + c22 * s2 + d2
        state = out[stop].copy()
    return out


def simulate_affine(
    Phi: ArrayLike,
    Gamma: ArrayLike,
    u: ArrayLike,
    x0: ArrayLike,
    *,
    block: int = DEFAULT_BLOCK,
) -> FloatArray:
    """States of the sampled system ``s[n+1] = Phi[n] @ s[n] + Gamma[n] * u[n]``.

    Args:
        Phi: Per-step transitions from :func:`discretize`, shape ``(N, ..., 2, 2)``.
        Gamma: Per-step input vectors from :func:`discretize`, shape ``(N, ..., 2)``.
        u: Force held over each step, N (N m), shape ``(N, ...)``.
        x0: Initial ``(x, xdot)``, shape ``(..., 2)``.
        block: Samples per block of the scan.

    Returns:
        States ``(x, xdot)`` at the step boundaries, shape ``(N + 1, ..., 2)``; row 0 is ``x0``.
    """
    gamma = np.asarray(Gamma, dtype=np.float64)
    forcing = gamma * np.asarray(u, dtype=np.float64)[..., None]
    return scan_affine(Phi, forcing, x0, block=block)


def simulate(
    m: ArrayLike,
    c: ArrayLike,
    k: ArrayLike,
    u: ArrayLike,
    x0: ArrayLike,
    ts: float,
    *,
    block: int = DEFAULT_BLOCK,
) -> FloatArray:
    """Simulate ``m x'' + c x' + k x = u`` with per-step parameters held over each step.

    Args:
        m, c, k, u: Per-step mass, damping, stiffness and force, each broadcastable to
            shape ``(N, ...)`` (the shape of ``u``).
        x0: Initial ``(x, xdot)``, shape ``(..., 2)``.
        ts: Step length, s.
        block: Samples per block of the scan.

    Returns:
        States of shape ``(N + 1, ..., 2)``.
    """
    u_ = np.asarray(u, dtype=np.float64)
    m_, c_, k_, _ = np.broadcast_arrays(m, c, k, u_)
    phi, gamma = discretize(m_, c_, k_, ts)
    return simulate_affine(phi, gamma, u_, x0, block=block)
