"""Synthetic identification experiments with known m, d_intrinsic, k, as arrays and as logs.

Every trial: the damping gain is set to 0, the base is pushed to ``x0`` (a smooth ramp),
held, released, and the free response ``m x'' + d_intrinsic x' + k x = 0`` from
``(x0, 0)`` is sampled from its closed form; then the damping gain returns and the motion
dies out. Gains, ``trial_start`` / ``trial_end`` events and the truth are recorded.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from impplan_cli.core.dynamics.free_response import response
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.writers import Compression, LogWriter, McapProfile
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]

PAPER_D = {"x": 50.4885, "y": 64.4859, "z": 75.6533}
"""The paper's identified intrinsic damping, N s/m."""
PAPER_X0 = {
    "x": (0.010, 0.020, 0.035, 0.050),
    "y": (0.010, 0.020, 0.035, 0.050),
    "z": (0.050, 0.100, 0.150, 0.170),
}
"""The paper's displacements, m."""
PAPER_K = (800.0, 1000.0, 1200.0)


@dataclass(frozen=True)
class TrialTruth:
    """One trial as designed: axis, k, x0, and its release time (s from the start)."""

    axis: str
    k: float
    x0: float
    release_s: float
    start_s: float
    end_s: float
    number: int


@dataclass
class Experiment:
    """A synthetic experiment on one time base."""

    t: FloatArray
    x: FloatArray
    xdot: FloatArray
    gains_t: FloatArray
    gains: FloatArray
    events: list[tuple[float, dict[str, Any]]]
    trials: list[TrialTruth]
    m: dict[str, float]
    d: dict[str, float]
    valid: NDArray[np.bool_] = field(default_factory=lambda: np.ones(0, dtype=bool))


def experiment(
    design: list[tuple[str, float, float]],
    *,
    m: dict[str, float],
    d: dict[str, float],
    noise: float = 0.0,
    seed: int = 0,
    fs: float = 400.0,
    free_s: float = 2.0,
    hold_s: float = 0.4,
    push_s: float = 0.25,
    idle_s: float = 0.3,
    start_event_at_release: bool = False,
    d_nominal: float = 200.0,
) -> Experiment:
    """Trials ``(axis, k, x0)`` one after another, sampled at ``fs``.

    Args:
        design: The trials in order.
        m, d: Per-axis mass and intrinsic damping of the truth.
        noise: Standard deviation of white position noise (m, rad on rotational axes).
        seed: Noise seed.
        start_event_at_release: Put ``trial_start`` at the release instead of the push.
    """
    h = 1.0 / fs
    pieces: list[FloatArray] = []
    gains_t: list[float] = []
    gains_v: list[list[float]] = []
    events: list[tuple[float, dict[str, Any]]] = []
    trials: list[TrialTruth] = []
    k_base = [1000.0] * 6
    t_now = 0.0
    n_idle, n_push, n_hold, n_free = (round(s * fs) for s in (idle_s, push_s, hold_s, free_s))

    def gains_msg(t: float, k: list[float], dd: list[float]) -> None:
        gains_t.append(t)
        gains_v.append([*k, *dd])

    gains_msg(0.0, k_base, [d_nominal] * 6)
    rows: list[FloatArray] = []
    for number, (axis, k, x0) in enumerate(design):
        col = AXES.index(axis)
        block = np.zeros((n_idle + n_push + n_hold + n_free + n_idle, 6))
        t_start = t_now + n_idle * h
        ks = list(k_base)
        ks[col] = k
        dd = [d_nominal] * 6
        dd[col] = 0.0
        gains_msg(t_start, ks, dd)
        s = np.arange(n_push) / n_push
        block[n_idle : n_idle + n_push, col] = x0 * (3 * s**2 - 2 * s**3)
        block[n_idle + n_push : n_idle + n_push + n_hold, col] = x0
        i_rel = n_idle + n_push + n_hold - 1  # last held sample = release
        t_rel = t_now + i_rel * h
        tf = np.arange(n_free + 1) * h
        free = response(m[axis], d[axis], k, tf, x0=x0)
        block[i_rel : i_rel + n_free + 1, col] = free
        tail = np.arange(1, n_idle + 1) * h
        block[i_rel + n_free + 1 :, col] = free[-1] * np.exp(-tail / 0.05)
        t_end = t_rel + n_free * h
        events.append(
            (
                t_rel if start_event_at_release else t_start,
                {"event": "trial_start", "axis": axis, "k": k, "x0": x0, "trial": number},
            )
        )
        events.append((t_end + 0.5 * h, {"event": "trial_end", "axis": axis, "trial": number}))
        gains_msg(t_end + 0.5 * h, k_base, [d_nominal] * 6)
        trials.append(TrialTruth(axis, k, x0, t_rel, t_start, t_end, number))
        rows.append(block)
        t_now += len(block) * h
    x = np.concatenate(rows)
    del pieces
    t = np.arange(len(x)) * h
    rng = np.random.default_rng(seed)
    if noise:
        x = x + rng.normal(scale=noise, size=x.shape)
    xdot = np.gradient(x, h, axis=0)
    return Experiment(
        t=t,
        x=x,
        xdot=xdot,
        gains_t=np.asarray(gains_t),
        gains=np.asarray(gains_v),
        events=events,
        trials=trials,
        m=m,
        d=d,
        valid=np.ones(len(t), dtype=bool),
    )


def paper_design(
    axes: tuple[str, ...] = ("x", "y", "z"), reps: int = 3
) -> list[tuple[str, float, float]]:
    """The paper's trials: per axis 3 k x 4 displacements x ``reps`` repetitions."""
    return [
        (axis, k, x0)
        for axis in axes
        for k in PAPER_K
        for x0 in PAPER_X0[axis]
        for _ in range(reps)
    ]


def write_log(
    path: Path,
    exp: Experiment,
    fmt: LogFormat = LogFormat.MCAP,
    *,
    mcap_profile: McapProfile = "ros2",
    compression: Compression | None = None,
    window: tuple[float, float] | None = None,
    events: bool = True,
    gains: bool = True,
    truth: bool = True,
) -> Path:
    """Write ``exp`` as a log: ``/odom`` (measured), ``/base_ref/*``, gains, events, truth.

    The reference stands still at a fixed pose; the measured pose is the reference plus the
    error (rotation vector errors on roll, pitch, yaw), the twist its rate in the body frame.

    Args:
        window: Only the samples (and messages) with t in [t0, t1).
    """
    t0_ns = 1_700_000_000_000_000_000
    sel = np.ones(len(exp.t), dtype=bool)
    if window is not None:
        sel = (exp.t >= window[0]) & (exp.t < window[1])
    p_ref = np.array([0.1, -0.2, 0.45])
    q_ref = Rotation.from_euler("z", 0.3).as_quat()
    with LogWriter(path, fmt, mcap_profile=mcap_profile, compression=compression) as log:
        odom = log.add_topic("/odom", "nav_msgs/msg/Odometry")
        rpose = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        rtwist = log.add_topic("/base_ref/twist", "geometry_msgs/msg/TwistStamped")
        g_topic = (
            log.add_topic("/impedance/gains", "std_msgs/msg/Float64MultiArray") if gains else 0
        )
        e_topic = log.add_topic("/experiment/event", "std_msgs/msg/String") if events else 0
        if truth:
            truth_json = json.dumps({"scenario": "identify", "m": exp.m, "d_intrinsic": exp.d})
            tr_topic = log.add_topic("/impplan_truth", "std_msgs/msg/String")
            first = float(exp.t[sel][0])
            log.write(tr_topic, t0_ns + round(first * 1e9), log.string(truth_json))
        msgs: list[tuple[int, int, Any]] = []
        if gains:
            for tg, values in zip(exp.gains_t, exp.gains, strict=True):
                if window is None or window[0] <= tg < window[1]:
                    msgs.append((t0_ns + round(tg * 1e9), g_topic, log.float64_array(values)))
        if events:
            for te, data in exp.events:
                if window is None or window[0] <= te < window[1]:
                    msgs.append((t0_ns + round(te * 1e9), e_topic, log.string(json.dumps(data))))
        rot_ref = Rotation.from_quat(q_ref)
        idx = np.flatnonzero(sel)
        rot_err = Rotation.from_rotvec(exp.x[idx, 3:])
        q_meas = (rot_err * rot_ref).as_quat()
        rot_meas = Rotation.from_quat(q_meas)
        v_body = rot_meas.apply(exp.xdot[idx, :3], inverse=True)
        w_body = rot_meas.apply(exp.xdot[idx, 3:], inverse=True)
        pending = sorted(msgs, key=lambda item: item[0])
        j = 0
        for row, i in enumerate(idx.tolist()):
            t_ns = t0_ns + round(float(exp.t[i]) * 1e9)
            while j < len(pending) and pending[j][0] <= t_ns:
                log.write(pending[j][1], pending[j][0], pending[j][2])
                j += 1
            p_m = p_ref + exp.x[i, :3]
            log.write(
                odom,
                t_ns,
                log.odometry(t_ns, "odom", "base", p_m, q_meas[row], v_body[row], w_body[row]),
            )
            log.write(rpose, t_ns, log.pose_stamped(t_ns, "odom", p_ref, q_ref))
            log.write(
                rtwist, t_ns, log.twist_stamped(t_ns, "odom", [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
            )
        for t_ns, topic, msg in pending[j:]:
            log.write(topic, t_ns, msg)
    return path
