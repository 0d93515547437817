"""The coupled design for a whole series: ``Lambda(t)`` (N, 6, 6) and ``b(t)`` (N, 6) in,
``K(t)`` and ``D(t)`` (N, 6, 6) out, stable while they change.

1. Samples whose inertia and bounds equal their predecessor's form runs; each distinct
   ``(Lambda, b)`` is designed once (:func:`~.design.design_gains`), each design starting
   from the previous one, so a schedule that is constant over long runs costs one design per
   run (as :func:`~impplan_cli.core.planning.planner.plan_schedule` computes ``kappa`` once
   per run of equal bounds).
2. The targets are rate-limited (:func:`~.stability.rate_limit`): the Lyapunov function of
   :mod:`.stability` decreases over every step, with ``eps`` from the largest modal
   frequency of the targets.
3. Raised samples get their own guaranteed peaks (their gains are stiffer than planned).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import eigh

from impplan_cli.core.coupled.design import FEASIBLE_RTOL, CoupledGains, design_gains
from impplan_cli.core.coupled.intrinsic import with_intrinsic
from impplan_cli.core.coupled.matrices import N_AXES, change_rows, check_stack, modal_form
from impplan_cli.core.coupled.matrices import series_shape as _series_shape
from impplan_cli.core.coupled.peaks.worst_case import modal_worst_case
from impplan_cli.core.coupled.stability import DEFAULT_MARGIN, Vet, default_eps, rate_limit
from impplan_cli.core.planning.limits import Limits, check_positive, six
from impplan_cli.core.planning.peaks import Constraint
from impplan_cli.core.planning.schedule import LIMIT_CODES
from impplan_cli.errors import ConfigError

FloatArray = NDArray[np.float64]

RATE = np.int8(LIMIT_CODES["rate"])


@dataclass(frozen=True)
class CoupledSchedule:
    """Gains over time for the coupled inertia.

    Attributes:
        ts: Sampling time, s.
        lam: (N, 6, 6) inertia, kg / kg m / kg m^2 (a read-only broadcast view when one
            inertia was given for every sample).
        b: (N, 6) bounds, m / rad.
        K, D: (N, 6, 6) stiffness and damping.
        peak: (N, 6) guaranteed worst-case peak with the sample's gains, m / rad.
        feasible: (N, 6) whether ``peak <= b``.
        limit: (N, 6) what decided each axis (``LIMIT_CODES``; ``rate`` where raised).
        limited: (N,) samples raised by the rate limit.
        unmet: (N,) samples where no stiffness keeps the Lyapunov decrease.
        eps: The Lyapunov function's ``eps``, s.
        designs: The distinct designs, in the order they first occur.
        design_index: (N,) the design of each sample's target.
    """

    ts: float
    lam: FloatArray
    b: FloatArray
    K: FloatArray
    D: FloatArray
    peak: FloatArray
    feasible: NDArray[np.bool_]
    limit: NDArray[np.int8]
    limited: NDArray[np.bool_]
    unmet: NDArray[np.bool_]
    eps: float
    designs: tuple[CoupledGains, ...]
    design_index: NDArray[np.intp]


def plan_series(
    lam: ArrayLike,
    b: ArrayLike,
    *,
    x0_max: ArrayLike,
    xdot0_max: ArrayLike,
    ts: float,
    limits: Limits | None = None,
    constraint: Constraint = "exact",
    zeta: float = 1.0,
    margin: float = DEFAULT_MARGIN,
    eps: float | None = None,
    d_intrinsic: ArrayLike | None = None,
) -> CoupledSchedule:
    """Plan ``K`` and ``D`` for every sample of ``Lambda(t)`` and ``b(t)``.

    Args:
        lam: (N, 6, 6) inertia per sample, or (6, 6) for all (N from ``b``).
        b: (N, 6) bounds per sample, or (6,) for all.
        x0_max, xdot0_max: (6,) the disturbance box, m (rad) and m/s (rad/s).
        ts: Sampling time, s.
        limits: Actuation limits (default the paper's).
        constraint: ``"exact"`` or ``"linear"``.
        zeta: Damping ratio of every mode.
        margin: Share of the frozen-gain decrease of ``V`` every step keeps, in (0, 1).
        eps: The Lyapunov function's ``eps``, s; default from the targets' largest modal
            frequency (:func:`~.stability.default_eps`).
        d_intrinsic: (6,) intrinsic damping, N s/m / N m s/rad: ``D`` stays the total
            damping, each design raised where the commanded ``D - diag(d_intrinsic)`` would
            not be positive definite (:func:`~.intrinsic.with_intrinsic`).

    Returns:
        The schedule.

    Raises:
        ConfigError: Malformed inputs (named with the sample), ``ts <= 0``, a margin or
            ``eps`` out of range.
    """
    if not (np.isfinite(ts) and ts > 0.0):
        raise ConfigError("ts must be > 0", value=ts)
    if not 0.0 < margin < 1.0:
        raise ConfigError("margin must be in (0, 1)", value=margin)
    lam_a, b_a = np.asarray(lam, np.float64), np.asarray(b, np.float64)
    n = lam_a.shape[0] if lam_a.ndim == 3 else (b_a.shape[0] if b_a.ndim == 2 else 1)
    lam_s = _series_shape(lam_a, "Lambda", n)
    b_s = b_a if b_a.ndim == 2 else np.broadcast_to(b_a, (n, N_AXES))
    if b_s.shape != (n, N_AXES):
        raise ConfigError(f"b must be (6,) or ({n}, 6)", value=f"shape {b_a.shape}")
    starts = change_rows(lam_s, b_s)
    check_stack(lam_s[starts], "Lambda", rows=starts)
    check_positive(b_s[starts], "b")
    keys = np.concatenate([lam_s[starts].reshape(len(starts), -1), b_s[starts]], axis=1)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # designs in the order they first occur
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    designs: list[CoupledGains] = []
    previous: CoupledGains | None = None
    for u in order:
        s = int(starts[first[u]])
        previous = design_gains(
            lam_s[s],
            b_s[s],
            x0_max=x0_max,
            xdot0_max=xdot0_max,
            limits=limits,
            constraint=constraint,
            zeta=zeta,
            compare=False,
            start=previous,
        )
        designs.append(previous)
    beta = np.concatenate([six(x0_max, "x0_max"), six(xdot0_max, "xdot0_max")])
    if d_intrinsic is not None:
        d_int = check_positive(six(d_intrinsic, "d_intrinsic"), "d_intrinsic", strict=False)
        at = [int(starts[first[u]]) for u in order]
        designs = [
            with_intrinsic(
                g, lam_s[i], b_s[i], d_int, beta=beta, zeta=zeta, limits=limits or Limits()
            )
            for g, i in zip(designs, at, strict=True)
        ]
    index = np.repeat(rank[inverse.ravel()], np.diff(np.r_[starts, n])).astype(np.intp)
    K_t = np.stack([g.K for g in designs])[index]
    D_t = np.stack([g.D for g in designs])[index]
    if eps is None:
        eps = default_eps(max(float(g.w.max()) for g in designs), zeta)
    elif not (np.isfinite(eps) and eps > 0.0):
        raise ConfigError("eps must be > 0", value=eps)
    lam_full = lam_s  # a broadcast view when one inertia holds for every sample
    peak = np.stack([g.peak for g in designs])[index]
    limit = np.stack([g.limit for g in designs])[index]
    vet = Vet(
        beta=beta,
        index=index,
        t_peak=np.ascontiguousarray([g.t_peak for g in designs]),
        corner=np.ascontiguousarray([g.corner for g in designs]),
        ceiling=np.stack(
            [np.maximum(b_s[starts[first[u]]], g.peak) for u, g in zip(order, designs, strict=True)]
        )
        * (1.0 + FEASIBLE_RTOL),
    )
    raised_peak: dict[int, FloatArray] = {}

    def confirm(i: int, K: FloatArray, D: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """The global worst case of a raised sample; the uniformly scaled target instead
        when another maximum took over (scaling never raises a peak)."""
        value = modal_worst_case(modal_form(lam_full[i], K, zeta), beta).peak
        raised_peak[i] = value
        if np.all(value <= vet.ceiling[index[i]]):
            return None
        g = designs[index[i]]
        scale = max(1.0, float(eigh(K, g.K, eigvals_only=True)[-1]))  # s K* >= K >= floor
        K_s, D_s = scale * g.K, np.sqrt(scale) * g.D
        raised_peak[i] = modal_worst_case(modal_form(lam_full[i], K_s, zeta), beta).peak
        return K_s, D_s

    limited = rate_limit(
        lam_full,
        K_t,
        D_t,
        ts,
        eps=eps,
        zeta=zeta,
        margin=margin,
        vet=vet,
        in_place=True,
        confirm=confirm,
    )
    for i, value in raised_peak.items():
        peak[i] = value
        limit[i] = RATE
    return CoupledSchedule(
        ts=float(ts),
        lam=lam_full,
        b=np.ascontiguousarray(b_s),
        K=limited.K,
        D=limited.D,
        peak=peak,
        feasible=peak <= b_s * (1.0 + FEASIBLE_RTOL),
        limit=limit,
        limited=limited.limited,
        unmet=limited.unmet,
        eps=float(eps),
        designs=tuple(designs),
        design_index=index,
    )
