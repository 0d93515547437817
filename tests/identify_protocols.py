"""Identification logs of every protocol, made independently of ``impplan simulate``.

Each trial's free response is the exact closed form of ``m x'' + (d + d_c) x' + k x = 0``
from the state the protocol leaves it in; a push is a constant force, whose response is a
closed form too. The pose is sampled at 250 Hz; the gains are published on their own
100 Hz clock of another phase (a change shows at the first tick after it); the events are
texts as labs write them: key=value (``release k=1200 x0=0.050 axis=x rep=3``), a lab's own
sentences (read with a profile's ``event_patterns``), the project's JSON, or none (the
gains alone). Logs are written with the real writers (:class:`LogWriter`), on a clock that
starts at an arbitrary time.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.dynamics.free_response import basis, response
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.writers import Compression, LogWriter, McapProfile
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]

FS = 250.0
GAINS_HZ = 100.0
GAINS_PHASE_S = 0.0033
T0_NS = 1_234_567_890_987_654_321
HOLD_GAINS = (4000.0, 350.0)

PATTERNS = {
    "start": r"Trial (?P<trial>\d+): releasing axis (?P<axis>[xyz]) \(k = (?P<k>[\d.]+) N/m, "
    r"x0 = (?P<x0>[\d.]+ ?mm)\)",
    "end": r"Trial (?P<trial>\d+) complete",
}
"""The ``event_patterns`` of a profile that reads the ``lab`` event texts."""


@dataclass
class ProtocolLog:
    """One synthetic experiment: pose errors, reference offsets, gains, event texts, truth."""

    t: FloatArray
    x: FloatArray  # (N, 6) errors
    offset: FloatArray  # (N, 3) reference displacement (step protocol)
    gains_t: FloatArray
    gains: FloatArray  # (G, 12)
    events: list[tuple[float, str]]
    releases: list[tuple[str, float]]  # (axis, time the free response starts)
    m: float
    d: float


def _event(style: str, kind: str, axis: str, k: float, x0: float, rep: int, n: int) -> str:
    if style == "kv":
        word = {"start": "release", "push": "push", "end": "end"}[kind]
        if kind == "end":
            return f"{word} axis={axis} rep={rep}"
        return f"{word} k={k:g} x0={x0:.3f} axis={axis} rep={rep}"
    if style == "lab":
        if kind == "end":
            return f"[exp] Trial {n} complete"
        return f"[exp] Trial {n}: releasing axis {axis} (k = {k:g} N/m, x0 = {x0 * 1000:g} mm)"
    data: dict[str, Any] = {"event": "trial_end" if kind == "end" else "trial_start"}
    data.update({"axis": axis, "trial": n} if kind == "end" else {"axis": axis, "k": k, "trial": n})
    return json.dumps(data)


def protocol_log(
    protocol: str,
    *,
    axis: str = "x",
    m: float = 30.0,
    d: float = 50.0,
    ks: tuple[float, ...] = (800.0, 1200.0),
    x0s: tuple[float, ...] = (0.02, 0.04),
    reps: int = 2,
    d_cs: tuple[float, ...] = (0.0,),
    noise: float = 5e-4,
    seed: int = 0,
    free_s: float = 1.5,
    events: str = "kv",
) -> ProtocolLog:
    """Trials of ``protocol`` (``hold``, ``step``, ``push``, ``switch``) on one axis.

    ``d_cs`` are the controller's damping gains, one per repetition in turn (hold only).
    """
    h = 1.0 / FS
    col = AXES.index(axis)
    rng = np.random.default_rng(seed)
    pieces: list[FloatArray] = []
    offsets: list[FloatArray] = []
    changes: list[tuple[float, float, float]] = [(0.0, *HOLD_GAINS)]  # (t, k, d) of the axis
    texts: list[tuple[float, str]] = []
    releases: list[tuple[str, float]] = []
    t_now = 0.0

    def times(count: int) -> FloatArray:
        return t_now + np.arange(count) * h

    design = [(k, x0, rep) for k in ks for x0 in x0s for rep in range(1, reps + 1)]
    if protocol == "switch":  # one long motion whose stiffness switches mid-swing
        design = [(k, x0s[-1], rep) for k in ks for rep in range(1, reps + 1)]
    for n, (k, x0, rep) in enumerate(design, start=1):
        d_c = d_cs[(rep - 1) % len(d_cs)] if protocol == "hold" else 0.0
        c = d + d_c
        idle = np.zeros(round(0.4 * FS))
        pieces.append(idle)
        offsets.append(np.zeros_like(idle))
        t_now += len(idle) * h
        if protocol == "hold":
            changes.append((t_now, k, d_c))
            ramp = np.arange(round(0.3 * FS)) / round(0.3 * FS)
            held = np.concatenate([x0 * (3 * ramp**2 - 2 * ramp**3), np.full(round(0.4 * FS), x0)])
            pieces.append(held)
            offsets.append(np.zeros_like(held))
            t_now += len(held) * h
            t_rel = t_now - h  # released at the last held sample, at rest
            texts.append((t_rel, _event(events, "start", axis, k, x0, rep, n)))
            tt = times(round(free_s * FS)) - t_rel
            free = response(m, c, k, tt, x0=x0)
        elif protocol == "step":
            # Tracking the displaced reference under stiff gains: a small lag that dies out.
            approach = round(0.6 * FS)
            lag = (
                0.002
                * np.exp(-np.arange(approach) * h / 0.08)
                * np.sin(np.arange(approach) * h * 25)
            )
            pieces.append(lag)
            offsets.append(np.full(approach, x0))
            t_now += approach * h
            t_sw = t_now - 0.4 * h  # between two pose samples
            changes.append((t_sw, k, 0.0))
            texts.append((t_sw, _event(events, "start", axis, k, x0, rep, n)))
            tt = times(round(free_s * FS)) - t_sw
            free = response(m, c, k, tt, x0=x0 + 0.0004, v0=0.01)
            t_rel = float(t_now)
        elif protocol == "push":
            changes.append((t_now - 0.3, k, 0.0))
            force = 2.0 * m * np.sqrt(k / m) * x0 / 0.03  # a 30 ms push to about x0
            duration = 0.03
            texts.append((t_now, _event(events, "push", axis, k, x0, rep, n)))
            t_p = t_now
            count = round(free_s * FS)
            tt = times(count) - t_p
            h0, _ = basis(m, c, k, np.minimum(tt, duration))
            pushed = force / k * (1.0 - h0)
            he0, he1 = basis(m, c, k, np.array([duration]))
            x_end = float(force / k * (1.0 - he0[0]))
            v_end = float(force / m * he1[0])
            free = np.where(
                tt <= duration,
                pushed,
                response(m, c, k, np.maximum(tt - duration, 0.0), x0=x_end, v0=v_end),
            )
            t_rel = t_p + duration
        else:  # switch: a free response under (k_prev, 0); the stiffness changes mid-swing
            k_prev = 600.0
            changes.append((t_now, k_prev, 0.0))
            t_a = t_now
            before = round(0.7 * FS)
            tt = times(before) - t_a
            swing = response(m, c, k_prev, tt, x0=x0)
            pieces.append(swing)
            offsets.append(np.zeros_like(swing))
            t_now += before * h
            t_sw = t_now - 0.5 * h
            changes.append((t_sw, k, 0.0))
            # The state at the switch: x0 h0 and its rate, -(k_prev / m) x0 h1.
            hs0, hs1 = basis(m, c, k_prev, np.array([t_sw - t_a]))
            xs = float(x0 * hs0[0])
            vs = float(-k_prev / m * x0 * hs1[0])
            texts.append((t_sw, _event(events, "start", axis, k, x0, rep, n)))
            tt = times(round(free_s * FS)) - t_sw
            free = response(m, c, k, tt, x0=xs, v0=vs)
            t_rel = float(t_now)
        pieces.append(free)
        offsets.append(np.zeros_like(free))
        t_now += len(free) * h
        releases.append((axis, t_rel))
        texts.append((t_now - h, _event(events, "end", axis, k, x0, rep, n)))
        changes.append((t_now - 0.5 * h, *HOLD_GAINS))
        # Back to rest under the holding gains, from where the trial left the axis.
        ts_settle = np.arange(1, round(0.3 * FS) + 1) * h
        v_end = (free[-1] - free[-2]) / h
        settle = response(m, d + HOLD_GAINS[1], HOLD_GAINS[0], ts_settle, x0=free[-1], v0=v_end)
        pieces.append(settle)
        offsets.append(np.zeros_like(settle))
        t_now += len(settle) * h
    err = np.concatenate(pieces)
    t = np.arange(len(err)) * h
    x = np.zeros((len(t), 6))
    x[:, col] = err + rng.normal(scale=noise, size=len(t))
    off = np.zeros((len(t), 3))
    if col < 3:
        off[:, col] = np.concatenate(offsets)
    tick = np.arange(GAINS_PHASE_S, float(t[-1]), 1.0 / GAINS_HZ)
    ct = np.array([c[0] for c in changes])
    idx = np.searchsorted(ct, tick, side="right") - 1
    gains = np.tile(np.array([*([HOLD_GAINS[0]] * 6), *([HOLD_GAINS[1]] * 6)]), (len(tick), 1))
    gains[:, col] = [changes[i][1] for i in idx]
    gains[:, 6 + col] = [changes[i][2] for i in idx]
    return ProtocolLog(t, x, off, tick, gains, texts if events != "none" else [], releases, m, d)


def write_protocol_log(
    path: Path,
    exp: ProtocolLog,
    fmt: LogFormat = LogFormat.MCAP,
    *,
    mcap_profile: McapProfile = "ros2",
    compression: Compression | None = None,
) -> Path:
    """Write ``exp``: measured pose ``/state/odom``, reference ``/ctrl/base_target`` (which
    carries the step's displacement), gains ``/ctrl/gains``, event texts ``/lab/events``."""
    p_ref0 = np.array([0.3, 0.1, 0.42])
    q = np.array([0.0, 0.0, 0.0, 1.0])
    msgs: list[tuple[int, int, Any]] = []
    with LogWriter(path, fmt, mcap_profile=mcap_profile, compression=compression) as log:
        odom = log.add_topic("/state/odom", "nav_msgs/msg/Odometry")
        ref = log.add_topic("/ctrl/base_target", "geometry_msgs/msg/PoseStamped")
        gains = log.add_topic("/ctrl/gains", "std_msgs/msg/Float64MultiArray")
        events = log.add_topic("/lab/events", "std_msgs/msg/String") if exp.events else 0
        for tg, values in zip(exp.gains_t, exp.gains, strict=True):
            msgs.append((T0_NS + round(tg * 1e9), gains, log.float64_array(values)))
        for te, text in exp.events:
            msgs.append((T0_NS + round(te * 1e9), events, log.string(text)))
        msgs.sort(key=lambda item: item[0])
        j = 0
        zero = [0.0, 0.0, 0.0]
        for i, ti in enumerate(exp.t.tolist()):
            t_ns = T0_NS + round(ti * 1e9)
            while j < len(msgs) and msgs[j][0] <= t_ns:
                log.write(msgs[j][1], msgs[j][0], msgs[j][2])
                j += 1
            p_r = p_ref0 + exp.offset[i]
            p_m = p_r + exp.x[i, :3]
            log.write(odom, t_ns, log.odometry(t_ns, "odom", "base", p_m, q, zero, zero))
            log.write(ref, t_ns, log.pose_stamped(t_ns, "odom", p_r, q))
        for t_ns, topic, msg in msgs[j:]:
            log.write(topic, t_ns, msg)
    return path
