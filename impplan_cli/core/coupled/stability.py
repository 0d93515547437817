"""Stability while the coupled gains change: a Lyapunov function that every step decreases.

For ``Lambda(t) x'' + D(t) x' + K(t) x = 0`` take, with ``z = (x, x')`` and a constant
``eps > 0``,

    V = z^T W z,   W = [[Lambda, eps Lambda], [eps Lambda, H]],   H = Lambda K^-1 Lambda,

positive definite while ``H > eps^2 Lambda`` (every modal frequency ``w < 1/eps``). Its
derivative is ``z^T (W' + A^T W + W A) z``; ``W A`` has the blocks ``-eps K``,
``Lambda - eps D``, ``-Lambda`` and ``eps Lambda - Lambda K^-1 D`` (``H Lambda^-1 K = Lambda``:
the spring's cross terms cancel), which leaves

    N = [[Lambda' - 2 eps K,    eps (Lambda' - D)],
         [eps (Lambda' - D),    H' - 2 sym(Lambda K^-1 D) + 2 eps Lambda]],

to be negative definite. The gains enter ``W`` only through ``H``: raising ``K`` lowers
``H``, so increases are free and decreases are limited, as in the paper's eq. 23 (for one
axis with constant ``m`` and ``eps -> 0`` the condition on ``N`` is eq. 23; with
``D = 2 zeta Lambda # K`` each mode may lose frequency at ``w' > -2 zeta w^2 (1 - eps w)``
for ``zeta = 1``). ``D`` is free to jump.

The schedule holds gains and inertia over each sample (zero-order hold), so the condition
is enforced exactly for that sampled system: with ``Phi_n = expm(A_n ts)``,

    Phi_n^T W_{n+1} Phi_n <= W_n - margin (W_n - Phi_n^T W_n Phi_n),

i.e. ``V`` falls over each step by at least ``margin`` times what it would with frozen gains,
so it decreases geometrically. ``W_{n+1}`` is affine in ``H_{n+1}``, and the condition is
``K_{n+1} >= Lambda_{n+1} B R^-1 B^T Lambda_{n+1}`` (Loewner order, ``B`` the velocity rows of
``Phi_n``, ``R = W_n - margin Delta_n - Phi_n^T [[L, eps L], [eps L, 0]] Phi_n`` with
``L = Lambda_{n+1}``): a floor on the next stiffness. The limiter keeps a target that is above
the floor and otherwise raises it by the positive part of the difference,
``K = K* + [floor - K*]_+``, the least change that clears both; ``D`` follows as
``2 zeta Lambda # K``. Where ``R`` is not positive definite (the inertia grows faster than
``-2 eps K`` can absorb), no stiffness keeps the decrease; the target is kept and the step
is reported. docs/method.md has the derivation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.coupled import design_kernels, kernels
from impplan_cli.core.coupled.matrices import N_AXES, change_rows, closed_loop

FloatArray = NDArray[np.float64]

DEFAULT_MARGIN = 1e-3
"""Default share of the frozen-gain decrease of ``V`` that every step keeps."""
EPS_SHARE = 0.5
"""``eps`` as a share of the largest admissible ``1 / w_max``."""


def default_eps(w_max: float, zeta: float = 1.0) -> float:
    """``eps`` for modal frequencies up to ``w_max`` (rad/s), s.

    ``V`` needs ``eps w < 1``, and frozen modally damped gains decrease it while
    ``eps w < 2 zeta / (1 + zeta^2)``; this takes half of the smaller.
    """
    if not w_max > 0.0:
        raise ValueError("w_max must be > 0")
    return EPS_SHARE * min(1.0, 2.0 * zeta / (1.0 + zeta * zeta)) / w_max


def lyapunov_weight(lam: ArrayLike, K: ArrayLike, eps: float) -> FloatArray:
    """``W`` (..., 12, 12) of ``V = z^T W z`` for inertia and stiffness (..., 6, 6)."""
    lam_a, K_a = np.asarray(lam, np.float64), np.asarray(K, np.float64)
    H = lam_a @ np.linalg.solve(K_a, lam_a)
    top = np.concatenate([lam_a, eps * lam_a], axis=-1)
    bottom = np.concatenate([eps * lam_a, 0.5 * (H + np.swapaxes(H, -1, -2))], axis=-1)
    return np.concatenate([top, bottom], axis=-2)


def _transitions(lam: FloatArray, K: FloatArray, D: FloatArray, ts: float) -> FloatArray:
    """``Phi_n = expm(A_n ts)`` (N, 12, 12), once per run of equal matrices."""
    starts = change_rows(lam, K, D)
    none = np.zeros((2 * N_AXES, 1))
    phis = np.stack(
        [kernels.expm_pair(closed_loop(lam[s], K[s], D[s]) * ts, none)[0] for s in starts]
    )
    lengths = np.diff(np.r_[starts, len(lam)])
    return np.repeat(phis, lengths, axis=0)


def _relative_max_eig(M: FloatArray, W: FloatArray) -> FloatArray:
    """Largest eigenvalue of ``M`` relative to ``W`` (both (..., 12, 12), ``W`` > 0)."""
    C = np.linalg.cholesky(W)
    Y = np.linalg.solve(C, M)
    Z = np.linalg.solve(C, np.swapaxes(Y, -1, -2))
    return np.asarray(np.linalg.eigvalsh(0.5 * (Z + np.swapaxes(Z, -1, -2)))[..., -1], np.float64)


def lyapunov_decrease(
    lam: ArrayLike, K: ArrayLike, D: ArrayLike, ts: float, eps: float
) -> FloatArray:
    """Per step the largest ``V_{n+1}(z_{n+1}) / V_n(z_n) - 1`` over all states (sampled system).

    Negative at every step means ``V`` decreases along every trajectory of the schedule
    held sample by sample (what :func:`rate_limit` keeps).

    Args:
        lam, K, D: (N, 6, 6) inertia, stiffness and damping per sample.
        ts: Sampling time, s.
        eps: The Lyapunov function's ``eps``, s.

    Returns:
        (N-1,) the worst relative change of ``V`` over each step.
    """
    lam_a, K_a, D_a = (np.asarray(a, np.float64) for a in (lam, K, D))
    phi = _transitions(lam_a, K_a, D_a, ts)[:-1]
    W = lyapunov_weight(lam_a, K_a, eps)
    M = np.swapaxes(phi, -1, -2) @ W[1:] @ phi
    return _relative_max_eig(M, W[:-1]) - 1.0


def schedule_decrease(
    lam: ArrayLike, K: ArrayLike, D: ArrayLike, ts: float, eps: float
) -> FloatArray:
    """:func:`lyapunov_decrease` of a whole schedule, computed once per distinct step.

    A step inside a run of equal ``(Lambda, K, D)`` is the frozen system's, the same for the
    whole run; only the first such step of each run and each step into a change are
    evaluated, so an hour of schedule that changes a few thousand times costs a few thousand
    exponentials. A sample where ``V`` is not positive definite (a modal frequency at or
    above ``1 / eps``) makes its steps ``inf``: ``V`` is no Lyapunov function there.

    Args:
        lam, K, D: (N, 6, 6) inertia, stiffness and (total) damping per sample.
        ts: Sampling time, s.
        eps: The Lyapunov function's ``eps``, s.

    Returns:
        (N-1,) per step the worst relative change of ``V``; negative at every step: ``V``
        decreases along every trajectory.
    """
    lam_a, K_a, D_a = (np.asarray(a, np.float64) for a in (lam, K, D))
    n = len(lam_a)
    if n < 2:
        return np.zeros(0)
    starts = change_rows(lam_a, K_a, D_a)
    into = starts[1:] - 1  # steps into a change
    ends = np.r_[starts[1:], n]
    frozen = starts[(ends - starts) >= 2]  # a run's first step to a sample of the same run
    steps = np.union1d(into, frozen).astype(np.intp)
    none = np.zeros((2 * N_AXES, 1))
    phi = np.stack(
        [kernels.expm_pair(closed_loop(lam_a[i], K_a[i], D_a[i]) * ts, none)[0] for i in steps]
    )
    W0 = lyapunov_weight(lam_a[steps], K_a[steps], eps)
    W1 = lyapunov_weight(lam_a[steps + 1], K_a[steps + 1], eps)
    positive = np.all(np.linalg.eigvalsh(W0)[:, :1] > 0, axis=1)
    positive &= np.all(np.linalg.eigvalsh(W1)[:, :1] > 0, axis=1)
    values = np.full(len(steps), np.inf)
    if positive.any():
        M = np.swapaxes(phi[positive], -1, -2) @ W1[positive] @ phi[positive]
        values[positive] = _relative_max_eig(M, W0[positive]) - 1.0
    per_run = np.full(len(starts), np.nan)
    long_runs = (ends - starts) >= 2
    per_run[long_runs] = values[np.searchsorted(steps, frozen)]
    run = np.searchsorted(starts, np.arange(n - 1), side="right") - 1
    out = per_run[run]  # every step inside a run is its frozen step
    out[into] = values[np.searchsorted(steps, into)]
    return np.asarray(out, np.float64)


def lyapunov_rates(lam: ArrayLike, K: ArrayLike, D: ArrayLike, ts: float, eps: float) -> FloatArray:
    """Per step the largest eigenvalue of ``N = W' + A^T W + W A`` relative to ``W``, 1/s.

    The continuous-time form, with ``W'`` the difference quotient ``(W_{n+1} - W_n) / ts``:
    ``V' <= rate V``; negative means the Lyapunov derivative is negative definite.

    Returns:
        (N-1,) rates.
    """
    lam_a, K_a, D_a = (np.asarray(a, np.float64) for a in (lam, K, D))
    W = lyapunov_weight(lam_a, K_a, eps)
    A = np.stack([closed_loop(lam_a[n], K_a[n], D_a[n]) for n in range(len(lam_a) - 1)])
    Wn = W[:-1]
    N = (W[1:] - Wn) / ts + np.swapaxes(A, -1, -2) @ Wn + Wn @ A
    return _relative_max_eig(0.5 * (N + np.swapaxes(N, -1, -2)), Wn)


def stiffness_floor(
    lam: FloatArray,
    K: FloatArray,
    D: FloatArray,
    lam_next: FloatArray,
    ts: float,
    eps: float,
    margin: float = DEFAULT_MARGIN,
) -> FloatArray | None:
    """The least next stiffness (Loewner order) after a step of ``(lam, K, D)``, or None.

    None when no stiffness keeps the step's decrease (the inertia grows too fast).
    """
    floor = np.empty((N_AXES, N_AXES))
    ok = kernels.stiffness_floor(lam, K, D, lam_next, float(ts), float(eps), float(margin), floor)
    return floor if ok else None


@dataclass(frozen=True)
class Limited:
    """A rate-limited schedule.

    Attributes:
        K, D: (N, 6, 6) gains.
        limited: (N,) samples raised above their target.
        unmet: (N,) samples where no stiffness keeps the decrease (the target is kept).
        how: (N,) how each raised sample was raised: 1 the least raise, 2 a blend with the
            uniform scaling, 3 the uniform scaling (0 not raised); see :func:`rate_limit`.
    """

    K: FloatArray
    D: FloatArray
    limited: NDArray[np.bool_]
    unmet: NDArray[np.bool_]
    how: NDArray[np.int8]


Confirm = Callable[[int, FloatArray, FloatArray], tuple[FloatArray, FloatArray] | None]
"""``confirm(sample, K, D)``: other gains for a raised sample, or None to keep them."""


@dataclass(frozen=True)
class Vet:
    """What raised gains must keep, per target design (``index`` maps samples to designs).

    Attributes:
        beta: (12,) the box ``(x0_max, xdot0_max)``.
        index: (N,) the design of each sample.
        t_peak: (U, 6) each design's worst-case times, s.
        corner: (U, 6, 12) their sign patterns.
        ceiling: (U, 6) the largest worst case allowed per axis, m / rad (the bound, or the
            design's own peak where that is above it).
    """

    beta: FloatArray
    index: NDArray[np.intp]
    t_peak: FloatArray
    corner: FloatArray
    ceiling: FloatArray


def rate_limit(
    lam: FloatArray,
    K_target: FloatArray,
    D_target: FloatArray,
    ts: float,
    *,
    eps: float,
    zeta: float = 1.0,
    margin: float = DEFAULT_MARGIN,
    vet: Vet | None = None,
    steps: int = 4,
    in_place: bool = False,
    confirm: Confirm | None = None,
) -> Limited:
    """Gains that follow the targets, raised where a decrease would break the condition.

    A target below the floor is raised by the positive part, ``K* + [floor - K*]_+``. In a
    coupled loop that can raise an axis' peak (the mode shapes change), so with ``vet`` the
    raise must keep each axis' followed worst case within its ceiling; otherwise it is blended
    with ``s_max K*`` (every modal frequency times ``sqrt(s_max)``, the mode shapes kept,
    ``D = sqrt(s_max) D*``), which clears the floor alone and never raises a peak, the blend
    weight tried smallest first about the previous step's (:func:`~.design_kernels.vet_raise`).

    Only the steps that can bind are computed: those into a sample whose inertia or target
    differs from its predecessor's, and those after a raised sample. With the inertia
    and the target unchanged, and the previous gains at their target, the step keeps the
    frozen decrease and is left as is.

    Args:
        lam: (N, 6, 6) inertia per sample.
        K_target, D_target: (N, 6, 6) the planned gains (``D = 2 zeta Lambda # K``).
        ts: Sampling time, s.
        eps: The Lyapunov function's ``eps`` (see :func:`default_eps`), s.
        zeta: Damping ratio of the raised samples' damping.
        margin: Share of the frozen decrease every step keeps, in (0, 1).
        vet: What raised gains must keep, or None (the least raise is taken).
        steps: Bisection steps of a vetted raise.
        in_place: Write the raised gains into ``K_target`` and ``D_target`` (saves two
            (N, 6, 6) copies on long series).
        confirm: Called with each raised sample and its gains before the next step; may
            return other gains for it (at least as stiff, e.g. after a global check), or None.
    """
    n = len(lam)
    K = K_target if in_place else np.array(K_target, dtype=np.float64, copy=True)
    D = D_target if in_place else np.array(D_target, dtype=np.float64, copy=True)
    limited = np.zeros(n, dtype=bool)
    unmet = np.zeros(n, dtype=bool)
    how = np.zeros(n, dtype=np.int8)
    starts = change_rows(lam, K_target)
    is_start = np.zeros(n, dtype=bool)
    is_start[starts] = True
    floor = np.empty((N_AXES, N_AXES))
    K_new, D_new = np.empty((N_AXES, N_AXES)), np.empty((N_AXES, N_AXES))
    ts_f, eps_f, margin_f, zeta_f = float(ts), float(eps), float(margin), float(zeta)
    k_next = 1
    hint = 0.0
    i = 1
    while i < n:
        if not (is_start[i] or limited[i - 1]):
            while k_next < len(starts) and starts[k_next] <= i:
                k_next += 1
            if k_next == len(starts):
                break
            i = int(starts[k_next])
            continue
        if not kernels.stiffness_floor(
            lam[i - 1], K[i - 1], D[i - 1], lam[i], ts_f, eps_f, margin_f, floor
        ):
            unmet[i] = True
        elif vet is None:
            if kernels.raise_to_floor(K[i], floor, K_new):
                kernels.modal_damping_into(lam[i], K_new, zeta_f, D_new)
                K[i], D[i], limited[i], how[i] = K_new, D_new, True, 1
        else:
            j = vet.index[i]
            code, hint = design_kernels.vet_raise(
                lam[i],
                K[i],
                D[i],
                floor,
                zeta_f,
                vet.beta,
                vet.t_peak[j],
                vet.corner[j],
                vet.ceiling[j],
                hint if limited[i - 1] else 0.0,
                steps,
                K_new,
                D_new,
            )
            if code:
                K[i], D[i], limited[i], how[i] = K_new, D_new, True, code
        if limited[i] and confirm is not None:
            other = confirm(i, K[i], D[i])
            if other is not None:
                K[i], D[i], how[i] = other[0], other[1], 3
        i += 1
    return Limited(K=K, D=D, limited=limited, unmet=unmet, how=how)
