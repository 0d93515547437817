"""Replay under a coupled schedule: the full 12-state model ``Lambda x'' + D x' + K x = u``.

The external force is reconstructed with the schedule's full inertia ``Lambda`` from the
logged error under the logged (per-axis, so diagonal) gains, then the six axes are simulated
together under the schedule's ``K`` and ``D`` (:mod:`impplan_cli.core.coupled.replay_step`).
The checks stay per axis (:mod:`impplan_cli.api.replay`): bounds, limits on the diagonals,
verdicts. For a diagonal ``Lambda`` this is the per-axis replay.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.coupled.replay_step import reconstruct, simulate
from impplan_cli.core.replay import model as rp
from impplan_cli.core.replay.model import IC_SAMPLES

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
