"""The simulation scenarios: the arrays a log is written from, with their ground truth.

Each builder takes the scenario's effective parameters (the validated mapping that
``impplan_cli/data/scenarios.yaml`` and ``--config`` produce) and returns a
:class:`ScenarioData`: the noise-free tracking error at every sample, the reference motion,
the gain and inertia schedules, the events, and the ground truth. Sensor noise is drawn
when the measured state is generated, chunk by chunk, from its own seeded stream
(:meth:`ScenarioData.chunks`), so that the result does not depend on the chunk size.

Scenarios:
    ``walk-rough``: walking on rough terrain with the reference controller's fixed gains.
    ``identify``: the paper's identification procedure (see :mod:`.identify_trials`).
    ``crawl``: walking, a transition and crawling, with the inertia changing (Fig. 4).
    ``bound-change``: walking while the user changes the error bounds (Fig. 5 and Fig. 7).
    ``push``: a step force and an obstacle, with low then high gains (Fig. 2).
    ``walk-coupled``: walking with a base frame away from the centre of mass, the full 6x6
    inertia coupling the axes (:mod:`.coupled_walk`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.simulation.disturbances import Forcing, Obstacle, pulse, trot_touchdowns
from impplan_cli.core.simulation.plant import ErrorTrajectory, Plant, StepSeries, simulate_errors
from impplan_cli.core.simulation.walking import (
    Blend,
    Gait,
    Measured,
    RefSample,
    WalkReference,
    measure,
)
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]
Config = Mapping[str, Any]

SCENARIOS = ("walk-rough", "identify", "crawl", "bound-change", "push", "walk-coupled")
"""The scenario names, in the order the documentation lists them."""

# Independent random streams per purpose, so that e.g. switching the noise off leaves the
# terrain unchanged.
TERRAIN_STREAM = 1
HEADING_STREAM = 2
NOISE_STREAM = 3

FIG7_SCHEDULE = (
    (0.0, (0.06, 0.055, 0.05, math.pi / 6, math.pi / 6, math.pi / 6)),
    (38.0, (0.02, 0.02, 0.02, math.pi / 6, math.pi / 6, math.pi / 6)),
    (53.0, (0.06, 0.055, 0.05, math.pi / 6, math.pi / 6, math.pi / 6)),
)
"""Error bounds of the rough-terrain experiment (paper Fig. 7), ``(t_s, b)``."""

FIG5_SCHEDULE = (
    (0.0, (0.06, 0.055, 0.05, math.pi / 6, math.pi / 6, math.pi / 6)),
    (15.0, (0.025, 0.04, 0.04, 0.01, 0.01, 0.01)),
    (37.0, (0.06, 0.055, 0.05, math.pi / 6, math.pi / 6, math.pi / 6)),
)
"""Error bounds of the task-requirement simulation (paper Fig. 5), ``(t_s, b)``; the paper
gives the relaxation time (37 s), the tightening time is chosen here."""


@dataclass(frozen=True)
class Event:
    """An event on the event topic: a JSON object at a sample.

    Attributes:
        index: The sample it is stamped with.
        data: The JSON object, e.g. ``{"event": "phase", "name": "crawling"}``.
    """

    index: int
    data: dict[str, Any]


@dataclass(frozen=True)
class Noise:
    """White sensor noise on the measured state, standard deviations per quantity.

    Attributes:
        position_m: On the position, m.
        orientation_rad: On the orientation (a rotation vector in the world frame), rad.
        linear_velocity_mps: On the world linear velocity, m/s.
        angular_velocity_radps: On the world angular velocity, rad/s.
    """

    position_m: float = 0.0
    orientation_rad: float = 0.0
    linear_velocity_mps: float = 0.0
    angular_velocity_radps: float = 0.0

    @property
    def sigma(self) -> FloatArray:
        """The 12 standard deviations for ``(x, xdot)`` of the six axes."""
        return np.repeat(
            [
                self.position_m,
                self.orientation_rad,
                self.linear_velocity_mps,
                self.angular_velocity_radps,
            ],
            3,
        )

    @property
    def enabled(self) -> bool:
        """Whether any noise is added."""
        return bool(np.any(self.sigma > 0))


@dataclass(frozen=True)
class Chunk:
    """Everything written for samples ``start`` to ``stop`` (exclusive).

    Attributes:
        start: First sample.
        stop: One past the last sample.
        t_ns: Time stamps, (n,) integer ns.
        reference: The reference pose and world twist.
        measured: The measured state (with noise).
        gains: ``k`` then ``d`` per axis, (n, 12).
        inertia: Inertia diagonal, (n, 6).
    """

    start: int
    stop: int
    t_ns: NDArray[np.int64]
    reference: RefSample
    measured: Measured
    gains: FloatArray
    inertia: FloatArray


@dataclass(frozen=True)
class ScenarioData:
    """A simulated scenario, ready to be written as a log.

    Attributes:
        name: The scenario name.
        seed: The seed of its random streams.
        n: Number of samples.
        period_ns: Sampling period, integer ns.
        start_time_ns: Time stamp of sample 0, ns.
        reference: The reference motion (``sample(start, stop) -> RefSample``).
        errors: The noise-free error at every sample.
        gains: The controller gains (``k`` then ``d``), width 12.
        inertia: The task-space inertia diagonal, width 6.
        events: Events, in sample order.
        noise: The sensor noise.
        truth: The ground truth (JSON-able).
        reference_offset: Added to the reference's position (``x[:, :3]``) and world
            velocity (``xdot[:, :3]``) at every sample, or None (a displaced reference).
    """

    name: str
    seed: int
    n: int
    period_ns: int
    start_time_ns: int
    reference: WalkReference
    errors: ErrorTrajectory
    gains: StepSeries
    inertia: StepSeries
    events: tuple[Event, ...]
    noise: Noise
    truth: dict[str, Any] = field(default_factory=dict)
    reference_offset: ErrorTrajectory | None = None

    @property
    def ts(self) -> float:
        """Sampling time, s."""
        return self.period_ns * 1e-9

    def t_ns(self, start: int, stop: int) -> NDArray[np.int64]:
        """Time stamps of samples ``start`` to ``stop`` (exclusive), ns."""
        return self.start_time_ns + np.arange(start, stop, dtype=np.int64) * self.period_ns

    def chunks(self, size: int = 8192) -> Iterator[Chunk]:
        """The written data in runs of ``size`` samples, with the seeded sensor noise."""
        rng = np.random.default_rng([self.seed, NOISE_STREAM])
        sigma = self.noise.sigma
        for start in range(0, self.n, size):
            stop = min(start + size, self.n)
            ref = self.reference.sample(start, stop)
            if self.reference_offset is not None:
                off = self.reference_offset
                ref = replace(
                    ref,
                    p=ref.p + off.x[start:stop, :3],
                    v=ref.v + off.xdot[start:stop, :3],
                )
            x = self.errors.x[start:stop]
            xdot = self.errors.xdot[start:stop]
            if self.noise.enabled:
                draw = rng.standard_normal((stop - start, 12)) * sigma
                x, xdot = x + draw[:, :6], xdot + draw[:, 6:]
            yield Chunk(
                start=start,
                stop=stop,
                t_ns=self.t_ns(start, stop),
                reference=ref,
                measured=measure(ref, x, xdot),
                gains=self.gains.dense(start, stop),
                inertia=self.inertia.dense(start, stop),
            )


# -- shared pieces -----------------------------------------------------------------------------


def six(value: Any) -> FloatArray:
    """A six-element float array (one value per axis)."""
    return np.asarray(value, dtype=np.float64).reshape(len(AXES))


def sample_grid(cfg: Config, duration_s: float | None = None) -> tuple[int, int, float]:
    """``(n, period_ns, ts)`` of the scenario's sample grid."""
    period_ns = round(1e9 / float(cfg["rate_hz"]))
    ts = period_ns * 1e-9
    duration = float(cfg["duration_s"] if duration_s is None else duration_s)
    n = max(round(duration / ts), 1) + 1  # both ends included
    return n, period_ns, ts


def noise_from(cfg: Config) -> Noise:
    """The sensor noise of the effective parameters (none when disabled)."""
    spec = cfg["noise"]
    if not spec["enabled"]:
        return Noise()
    return Noise(
        position_m=float(spec["position_m"]),
        orientation_rad=float(spec["orientation_rad"]),
        linear_velocity_mps=float(spec["linear_velocity_mps"]),
        angular_velocity_radps=float(spec["angular_velocity_radps"]),
    )


def _gait(walk: Config) -> Gait:
    return Gait(
        frequency_hz=float(walk["gait_frequency_hz"]),
        sway_m=float(walk["sway_m"]),
        bounce_m=float(walk["bounce_m"]),
        roll_rad=float(walk["roll_rad"]),
        pitch_rad=float(walk["pitch_rad"]),
        yaw_rad=float(walk["yaw_rad"]),
    )


def _turns(walk: Config, duration: float, seed: int) -> tuple[tuple[float, float, float], ...]:
    every = float(walk["turn_every_s"])
    if every <= 0.0:
        return ()
    rng = np.random.default_rng([seed, HEADING_STREAM])
    starts = np.arange(every, duration, every)
    angles = rng.uniform(-1.0, 1.0, size=starts.size) * float(walk["turn_max_rad"])
    dur = float(walk["turn_duration_s"])
    return tuple((float(s), dur, float(a)) for s, a in zip(starts, angles, strict=True))


def _walk_reference(
    cfg: Config,
    n: int,
    ts: float,
    *,
    speed: tuple[Blend, ...] | None = None,
    height: tuple[Blend, ...] | None = None,
) -> WalkReference:
    walk = cfg["walk"]
    v, h = float(walk["speed_mps"]), float(walk["height_m"])
    return WalkReference(
        n,
        ts,
        gait=_gait(walk),
        speed=speed if speed is not None else (Blend(0.0, 0.0, v, v),),
        height=height if height is not None else (Blend(0.0, 0.0, h, h),),
        turns=_turns(walk, n * ts, int(cfg["seed"])),
    )


def _touchdowns(cfg: Config, n: int, ts: float) -> Forcing:
    spec = cfg["touchdown"]
    if not spec["enabled"]:
        return Forcing()
    return trot_touchdowns(
        n,
        ts,
        frequency_hz=float(cfg["walk"]["gait_frequency_hz"]),
        impulse=six(spec["impulse"]),
        pattern=six(spec["pattern"]),
        duration_s=float(spec["duration_s"]),
        rng=np.random.default_rng([int(cfg["seed"]), TERRAIN_STREAM]),
    )


def _step_forces(cfg: Config, ts: float, offset_s: float = 0.0) -> Forcing:
    out = Forcing()
    for item in cfg["step_forces"]:
        force = np.zeros(len(AXES))
        force[AXES.index(item["axis"])] = float(item["force"])
        start = round((offset_s + float(item["start_s"])) / ts)
        out = out + pulse(start, max(1, round(float(item["duration_s"]) / ts)), force)
    return out


def _obstacles(cfg: Config, ts: float, offset_s: float = 0.0) -> tuple[Obstacle, ...]:
    return tuple(
        Obstacle(
            axis=AXES.index(item["axis"]),
            start=round((offset_s + float(item["start_s"])) / ts),
            stop=round((offset_s + float(item["end_s"])) / ts),
            stiffness=float(item["stiffness"]),
            surface=float(item["surface"]),
            side=1.0 if float(item["side"]) >= 0 else -1.0,
            ramp=round(float(item["ramp_s"]) / ts),
        )
        for item in cfg["obstacles"]
    )


def _gains_row(gains: Config) -> FloatArray:
    return np.concatenate([six(gains["k"]), six(gains["d"])])


def initial_state(cfg: Config) -> FloatArray:
    """The error at sample 0, ``(x, xdot)`` per axis, (6, 2)."""
    init = cfg["initial_error"]
    return np.stack([six(init["x"]), six(init["xdot"])], axis=1)


def base_truth(
    cfg: Config, name: str, errors: ErrorTrajectory, n: int, period_ns: int
) -> dict[str, Any]:
    """The ground truth every scenario records.

    ``x0_max`` and ``xdot0_max`` are the largest absolute noise-free errors over all samples.
    """
    return {
        "scenario": name,
        "seed": int(cfg["seed"]),
        "rate_hz": 1e9 / period_ns,
        "samples": n,
        "duration_s": (n - 1) * period_ns * 1e-9,
        "axes": list(AXES),
        "m": six(cfg["robot"]["m"]).tolist(),
        "d_intrinsic": six(cfg["robot"]["d_intrinsic"]).tolist(),
        "noise": bool(cfg["noise"]["enabled"]),
        "x0_max": np.max(np.abs(errors.x), axis=0).tolist(),
        "xdot0_max": np.max(np.abs(errors.xdot), axis=0).tolist(),
        "config": dict(cfg),
    }


def _contacts_truth(errors: ErrorTrajectory, labels: list[str]) -> list[dict[str, Any]]:
    out = []
    for label, trace in zip(labels, errors.contacts, strict=True):
        out.append(
            {
                "label": label,
                "axis": AXES[trace.obstacle.axis],
                "force_max": float(np.max(np.abs(trace.force), initial=0.0)),
                "force_mean": float(np.mean(np.abs(trace.force))) if trace.force.size else 0.0,
                "penetration_max": float(np.max(trace.penetration, initial=0.0)),
            }
        )
    return out


def walking(
    cfg: Config,
    name: str,
    *,
    inertia: StepSeries | None = None,
    gains: StepSeries | None = None,
    speed: tuple[Blend, ...] | None = None,
    height: tuple[Blend, ...] | None = None,
    forcing: Forcing | None = None,
    obstacles: tuple[Obstacle, ...] | None = None,
    events: tuple[Event, ...] = (),
    errors_of: Callable[..., ErrorTrajectory] = simulate_errors,
) -> ScenarioData:
    """A walking scenario: build the reference, the plant, simulate, add the truth.

    ``inertia`` is the plant's ``m`` (the diagonal, width 6, by default ``robot.m``), as
    ``errors_of`` (with :func:`~impplan_cli.core.simulation.plant.simulate_errors`'s
    arguments) simulates it; the log's inertia topic carries it as it is."""
    n, period_ns, ts = sample_grid(cfg)
    ref = _walk_reference(cfg, n, ts, speed=speed, height=height)
    plant = Plant(
        m=inertia if inertia is not None else StepSeries.constant(six(cfg["robot"]["m"])),
        gains=gains if gains is not None else StepSeries.constant(_gains_row(cfg["gains"])),
        d_intrinsic=six(cfg["robot"]["d_intrinsic"]),
        forcing=(
            forcing if forcing is not None else _touchdowns(cfg, n, ts) + _step_forces(cfg, ts)
        ),
        obstacles=obstacles if obstacles is not None else _obstacles(cfg, ts),
    )
    errors = errors_of(
        plant,
        n,
        ts,
        x0=initial_state(cfg),
        coordinate=ref.coordinate,
        substeps=int(cfg["contact_substeps"]),
    )
    truth = base_truth(cfg, name, errors, n, period_ns)
    if plant.obstacles:
        truth["contacts"] = _contacts_truth(
            errors, [f"obstacle {i + 1}" for i in range(len(plant.obstacles))]
        )
    return ScenarioData(
        name=name,
        seed=int(cfg["seed"]),
        n=n,
        period_ns=period_ns,
        start_time_ns=int(cfg["start_time_ns"]),
        reference=ref,
        errors=errors,
        gains=plant.gains,
        inertia=plant.m,
        events=tuple(sorted(events, key=lambda e: e.index)),
        noise=noise_from(cfg),
        truth=truth,
    )


# -- the scenarios -----------------------------------------------------------------------------


def walk_rough(cfg: Config) -> ScenarioData:
    """Walking on rough terrain with the fixed gains of the reference controller."""
    return walking(cfg, "walk-rough")


def crawl(cfg: Config) -> ScenarioData:
    """Walking, a transition, and crawling, with the inertia changing between phases."""
    n, _, ts = sample_grid(cfg)
    t1 = float(cfg["walking_s"])
    dur = float(cfg["transition_s"])
    m_walk, m_crawl = six(cfg["robot"]["m"]), six(cfg["m_crawl"])
    i1, i2 = round(t1 / ts), round((t1 + dur) / ts)
    changes: list[tuple[int, Any]] = [(0, m_walk)]
    for i in range(max(i1, 1), min(i2, n - 1) + 1):
        tau = (i - i1) / max(i2 - i1, 1)
        changes.append((i, m_walk + (m_crawl - m_walk) * 0.5 * (1.0 - math.cos(math.pi * tau))))
    walk = cfg["walk"]
    speed = (Blend(t1, dur, float(walk["speed_mps"]), float(cfg["speed_crawl_mps"])),)
    height = (Blend(t1, dur, float(walk["height_m"]), float(cfg["height_crawl_m"])),)
    events = (
        Event(0, {"event": "phase", "name": "walking"}),
        Event(i1, {"event": "phase", "name": "transition"}),
        Event(i2, {"event": "phase", "name": "crawling"}),
    )
    data = walking(
        cfg,
        "crawl",
        inertia=StepSeries.from_changes(changes),
        speed=speed,
        height=height,
        events=tuple(e for e in events if e.index < n),
    )
    data.truth["m_phases"] = {"walking": m_walk.tolist(), "crawling": m_crawl.tolist()}
    data.truth["phases"] = [
        {"name": "walking", "start_s": 0.0},
        {"name": "transition", "start_s": i1 * ts},
        {"name": "crawling", "start_s": i2 * ts},
    ]
    return data


def bound_schedule(cfg: Config) -> list[tuple[float, list[float]]]:
    """The ``(t_s, b)`` bound changes of the ``bound-change`` scenario."""
    spec = cfg["schedule"]
    if spec == "fig7":
        return [(t, list(b)) for t, b in FIG7_SCHEDULE]
    if spec == "fig5":
        return [(t, list(b)) for t, b in FIG5_SCHEDULE]
    return [(float(item["t_s"]), [float(v) for v in item["b"]]) for item in spec]


def bound_change(cfg: Config) -> ScenarioData:
    """Walking while the user tightens and relaxes the error bounds."""
    n, _, ts = sample_grid(cfg)
    schedule = bound_schedule(cfg)
    events = tuple(
        Event(round(t / ts), {"event": "bounds", "b": b}) for t, b in schedule if round(t / ts) < n
    )
    data = walking(cfg, "bound-change", events=events)
    data.truth["bounds"] = [{"t_s": e.index * ts, "b": e.data["b"]} for e in events]
    return data


def push(cfg: Config) -> ScenarioData:
    """A step force and an obstacle, in a first half with low gains and a second with high."""
    n, _, ts = sample_grid(cfg)
    half = (n - 1) // 2
    half_s = half * ts
    gains = StepSeries.from_changes(
        [(0, _gains_row(cfg["gains"])), (half, _gains_row(cfg["gains_high"]))]
    )
    forcing = _touchdowns(cfg, n, ts) + _step_forces(cfg, ts) + _step_forces(cfg, ts, half_s)
    obstacles = _obstacles(cfg, ts) + _obstacles(cfg, ts, half_s)
    events = [
        Event(0, {"event": "phase", "name": "low_impedance"}),
        Event(half, {"event": "phase", "name": "high_impedance"}),
    ]
    for offset in (0.0, half_s):
        for item in cfg["step_forces"]:
            events.append(
                Event(
                    round((offset + float(item["start_s"])) / ts),
                    {
                        "event": "disturbance",
                        "kind": "step_force",
                        "axis": item["axis"],
                        "force": float(item["force"]),
                        "duration_s": float(item["duration_s"]),
                    },
                )
            )
        for item in cfg["obstacles"]:
            events.append(
                Event(
                    round((offset + float(item["start_s"])) / ts),
                    {
                        "event": "disturbance",
                        "kind": "obstacle",
                        "axis": item["axis"],
                        "duration_s": float(item["end_s"]) - float(item["start_s"]),
                    },
                )
            )
    data = walking(
        cfg,
        "push",
        gains=gains,
        forcing=forcing,
        obstacles=obstacles,
        events=tuple(e for e in events if e.index < n),
    )
    count = len(cfg["obstacles"])
    labels = [f"low_impedance obstacle {i + 1}" for i in range(count)] + [
        f"high_impedance obstacle {i + 1}" for i in range(count)
    ]
    data.truth["contacts"] = _contacts_truth(data.errors, labels)
    data.truth["halves"] = [
        {"name": "low_impedance", "start_s": 0.0, "gains": _gains_row(cfg["gains"]).tolist()},
        {
            "name": "high_impedance",
            "start_s": half_s,
            "gains": _gains_row(cfg["gains_high"]).tolist(),
        },
    ]
    return data
