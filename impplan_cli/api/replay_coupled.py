"""Replay under a coupled schedule: the full 12-state model ``Lambda x'' + D x' + K x = u``.

The external force is reconstructed with the schedule's full inertia ``Lambda`` from the
logged error under the logged (per-axis, so diagonal) gains, then the six axes are simulated
together under the schedule's ``K`` and ``D`` (:mod:`impplan_cli.core.coupled.replay_step`).
The checks stay per axis (:mod:`impplan_cli.api.replay`): bounds, limits on the diagonals,
verdicts; the stability check is the plan's own matrix condition (:func:`lyapunov_check`)
when the schedule stores its Lyapunov parameter. For a diagonal ``Lambda`` this is the
per-axis replay.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.coupled.replay_step import reconstruct, simulate
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.core.replay import model as rp
from impplan_cli.core.replay.model import IC_SAMPLES
from impplan_cli.errors import ConfigError

FloatArray = NDArray[np.float64]


def diagonal(values: FloatArray) -> FloatArray:
    """(N, 6) per-axis gains as (N, 6, 6) diagonal matrices (one matrix when all rows are
    equal, broadcast)."""
    v = np.asarray(values, np.float64)
    if len(v) and (v.strides[0] == 0 or bool(np.all(v == v[0]))):
        return np.broadcast_to(np.diag(v[0]), (len(v), 6, 6))
    out = np.zeros((len(v), 6, 6))
    out[:, np.arange(6), np.arange(6)] = v
    return out


def coupled_input(
    x: FloatArray,
    xdot: FloatArray,
    lam: FloatArray,
    c_log: FloatArray,
    k_log: FloatArray,
    steps: FloatArray,
    *,
    reconstruction: str,
    window: int,
) -> FloatArray:
    """The input ``u = -F_ext`` (N - 1, 6) held over each step, with the full inertia.

    Args:
        x, xdot: (N, 6) logged error and rate.
        lam: (N, 6, 6) the schedule's inertia at each sample.
        c_log, k_log: (N, 6) the logged total damping and stiffness (diagonal gains).
        steps: (N - 1,) step lengths, s.
        reconstruction: ``zoh`` (the exact inverse of the sampled 12-state model) or
            ``savgol`` (``Lambda x'' + c x' + k x`` with Savitzky–Golay derivatives, averaged
            over each step).
        window: The Savitzky–Golay window, samples.
    """
    if reconstruction == "zoh":
        return reconstruct(x, xdot, lam[:-1], diagonal(k_log)[:-1], diagonal(c_log)[:-1], steps)
    ts = float(np.median(steps))
    m_diag = np.ascontiguousarray(np.diagonal(lam, axis1=1, axis2=2))
    u = rp.reconstruct_savgol(x, m_diag, c_log, k_log, ts, window=window, held=True)
    xdd = rp.reconstruct_savgol(x, 1.0, 0.0, 0.0, ts, window=window, held=True)
    off = lam[:-1] - diagonal(m_diag)[:-1]  # the coupling: Lambda minus its diagonal
    return np.asarray(u + np.einsum("nij,nj->ni", off, xdd), np.float64)


def coupled_states(
    lam: FloatArray,
    K: FloatArray,
    D: FloatArray,
    u: FloatArray,
    s0: FloatArray,
    steps: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """``(x, xdot)`` (N, 6) of the coupled loop under ``K``, ``D`` (N, 6, 6, total damping)
    driven by ``u`` (N - 1, 6) from ``s0`` (6, 2)."""
    states = simulate(lam[:-1], K[:-1], D[:-1], u, s0, steps)
    return states[..., 0], states[..., 1]


def coupled_initial_state(
    lam: FloatArray,
    K: FloatArray,
    D: FloatArray,
    u: FloatArray,
    s0: FloatArray,
    steps: FloatArray,
    reference: FloatArray,
    valid: NDArray[np.bool_],
    samples: int = IC_SAMPLES,
) -> FloatArray:
    """The initial state (6, 2) from which the coupled loop fits ``reference`` (N, 6) best over
    the valid samples among the first ``samples``: :func:`~impplan_cli.core.replay.model.
    estimate_initial_state` with the 12 free responses of the coupled loop."""
    n = min(len(reference), max(int(samples), 2))
    use = np.asarray(valid, bool)[:n]
    start = np.array(s0, np.float64)
    if use.sum() < 3:
        return start
    lam_, K_, D_, u_, st = lam[:n], K[:n], D[:n], u[: n - 1], steps[: n - 1]
    residual = (reference[:n] - coupled_states(lam_, K_, D_, u_, start, st)[0])[use].ravel()
    zero = np.zeros_like(u_)
    basis = np.empty((residual.size, 12))
    for i in range(12):
        unit = np.zeros((6, 2))
        unit[i % 6, i // 6] = 1.0
        basis[:, i] = coupled_states(lam_, K_, D_, zero, unit, st)[0][use].ravel()
    delta, _, rank, _ = np.linalg.lstsq(basis, residual, rcond=None)
    if rank == 12 and np.all(np.isfinite(delta)):
        start += delta.reshape(2, 6).T
    return start


def coupled_force(x: FloatArray, xdot: FloatArray, K: FloatArray, D: FloatArray) -> FloatArray:
    """The controller's force ``K x + D x'`` (N, 6), N (N m)."""
    return np.asarray(np.einsum("nij,nj->ni", K, x) + np.einsum("nij,nj->ni", D, xdot))


EQ24_NOTE = (
    "the coupled schedule stores no Lyapunov parameter (inputs.lyapunov.eps: written before "
    "it was stored, or by hand): its stability is checked with eq. 24 on the diagonals, not "
    "with the plan's own matrix condition"
)
"""The note of a coupled schedule checked with eq. 24 on its diagonals."""


def lyapunov_check(
    schedule: Schedule, path: str | Path
) -> tuple[FloatArray | None, dict[str, Any]]:
    """The coupled plan's own stability condition on ``schedule``: the Lyapunov function
    ``V`` of docs/method.md ("Stability while the gains change") decreases over every step.

    Returns:
        ``(slack, about)``: ``slack`` (6,) the same for every axis, ``-max_n (V_{n+1} / V_n
        - 1)`` over the schedule's steps (> 0: ``V`` decreases at every step; inf for one
        sample), or None when the schedule stores no ``inputs.lyapunov.eps`` (then eq. 24 on
        the diagonals applies); ``about`` what was checked, for the replay's inputs.

    Raises:
        ConfigError: ``inputs.lyapunov.eps`` is there but not a positive number.
    """
    from impplan_cli.core.coupled.stability import schedule_decrease

    lyap = schedule.inputs.get("lyapunov") if isinstance(schedule.inputs, dict) else None
    if not isinstance(lyap, dict) or "eps" not in lyap:
        return None, {"check": "eq24", "note": EQ24_NOTE}
    eps = lyap["eps"]
    if (
        isinstance(eps, bool)
        or not isinstance(eps, int | float)
        or not (math.isfinite(eps) and eps > 0)
    ):
        raise ConfigError(
            "the schedule's inputs.lyapunov.eps must be a positive number of seconds",
            value=repr(eps),
            path=path,
            hint="plan the schedule again, or remove inputs.lyapunov to check eq. 24 instead",
        )
    D = schedule.matrix("D")
    if schedule.d_intrinsic is not None:
        D = D + np.diag(np.asarray(schedule.d_intrinsic, np.float64))
    decrease = schedule_decrease(
        schedule.matrix("Lambda"), schedule.matrix("K"), D, schedule.ts, float(eps)
    )
    about: dict[str, Any] = {"check": "lyapunov", "eps": float(eps)}
    if not decrease.size:
        about.update(max_decrease=None, violated_steps=0, first_violated_t=None)
        return np.full(6, math.inf), about
    bad = np.flatnonzero(~(decrease < 0.0))
    worst = float(np.max(np.where(np.isnan(decrease), np.inf, decrease)))
    about.update(
        max_decrease=worst if math.isfinite(worst) else None,
        violated_steps=int(bad.size),
        first_violated_t=float(schedule.t[bad[0]]) if bad.size else None,
    )
    return np.full(6, -worst), about
