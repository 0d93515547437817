"""``impplan simulate``: write a realistic log of a scenario, with its ground truth.

Example:
    >>> from impplan_cli.api.simulate import simulate
    >>> result = simulate("walk-rough", "walk.mcap", duration_s=10.0)  # doctest: +SKIP
    >>> result.truth["x0_max"]                                         # doctest: +SKIP

The log holds, at the log rate, the measured state ``/odom`` (nav_msgs/Odometry, twist in
the body frame), the reference ``/base_ref/pose`` and ``/base_ref/twist`` (world frame), the
gains ``/impedance/gains`` (``k`` then ``d`` per axis) and the inertia diagonal
``/impedance/inertia`` (``walk-coupled``: the full 6x6 matrix, row-major); events on
``/experiment/event`` (JSON in std_msgs/String); and the
ground truth as one JSON message on ``/impplan_truth`` and, in MCAP files and ROS 2 bags, as
metadata ``impplan_truth`` (key ``json``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from impplan_cli.errors import ConfigError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.writers import Compression
from impplan_cli.report.jsonout import json_object

ProgressCallback = Callable[[int, int], None]

TOPICS: dict[str, tuple[str, str]] = {
    "odom": ("/odom", "nav_msgs/msg/Odometry"),
    "pose": ("/base_ref/pose", "geometry_msgs/msg/PoseStamped"),
    "twist": ("/base_ref/twist", "geometry_msgs/msg/TwistStamped"),
    "gains": ("/impedance/gains", "std_msgs/msg/Float64MultiArray"),
    "inertia": ("/impedance/inertia", "std_msgs/msg/Float64MultiArray"),
    "event": ("/experiment/event", "std_msgs/msg/String"),
    "truth": ("/impplan_truth", "std_msgs/msg/String"),
}
"""Role -> (topic, message type) of everything ``simulate`` writes."""

TRUTH_METADATA = "impplan_truth"
"""Name of the metadata record (MCAP) / custom-data prefix (ROS 2) holding the truth."""

CHUNK = 8192
"""Samples generated, serialised and written at a time."""


@dataclass(frozen=True)
class SimulateResult:
    """What :func:`simulate` wrote.

    Attributes:
        path: The log.
        format: Its container format.
        scenario: The scenario name.
        seed: The seed used.
        samples: Samples per state topic.
        duration_s: From the first to the last sample, s.
        messages: Messages per topic.
        truth: The ground truth (the JSON of ``/impplan_truth``).
        truth_json: The ``--truth-json`` file, if one was written.
        elapsed_s: Wall time of simulating and writing, s.
    """

    path: Path
    format: LogFormat
    scenario: str
    seed: int
    samples: int
    duration_s: float
    messages: dict[str, int]
    truth: dict[str, Any]
    truth_json: Path | None
    elapsed_s: float

    def to_json(self) -> dict[str, Any]:
        """A JSON-able summary (the truth without its config)."""
        return json_object(
            {
                "path": str(self.path),
                "format": self.format.value,
                "scenario": self.scenario,
                "seed": self.seed,
                "samples": self.samples,
                "duration_s": self.duration_s,
                "messages": self.messages,
                "truth_json": None if self.truth_json is None else str(self.truth_json),
                "elapsed_s": self.elapsed_s,
                "truth": {k: v for k, v in self.truth.items() if k != "config"},
            }
        )


def infer_format(path: str | Path, fmt: LogFormat | str | None = None) -> LogFormat:
    """The format to write: ``fmt`` if given, else from the suffix (``.mcap`` MCAP, ``.bag``
    ROS 1, anything else a ROS 2 sqlite3 bag directory)."""
    suffix = Path(path).suffix.lower()
    if fmt is not None:
        try:
            chosen = LogFormat(fmt)
        except ValueError:
            raise ConfigError(
                "unknown log format",
                value=str(fmt),
                hint=f"use one of {', '.join(f.value for f in LogFormat)}",
            ) from None
    elif suffix == ".mcap":
        chosen = LogFormat.MCAP
    elif suffix == ".bag":
        chosen = LogFormat.ROS1
    else:
        chosen = LogFormat.ROS2_SQLITE3
    named = {".mcap": LogFormat.MCAP, ".bag": LogFormat.ROS1}.get(suffix)
    if named is not None and chosen in _SUFFIX and named is not chosen:
        raise ConfigError(
            f"--format {chosen.value} contradicts the suffix of the output",
            value=str(path),
            hint=f"name it {Path(path).with_suffix(_SUFFIX[chosen]).name}, or leave --format "
            "out to write the format its suffix names",
        )
    folder = chosen in (LogFormat.ROS2_SQLITE3, LogFormat.ROS2_MCAP)
    if folder and suffix in _FILE_SUFFIXES | {".mcap", ".bag"}:
        raise ConfigError(
            "a ROS 2 bag is a folder, and this names a file",
            value=str(path),
            hint="name the bag's folder (e.g. -o walk), or use .mcap or .bag for a file",
        )
    return chosen


_SUFFIX = {LogFormat.MCAP: ".mcap", LogFormat.ROS1: ".bag"}
"""The suffix of each single-file format."""

_FILE_SUFFIXES = frozenset(
    {".db3", ".sqlite", ".sqlite3", ".db", ".json", ".yaml", ".yml", ".csv", ".txt", ".zip"}
)
"""Suffixes of files, refused as a ROS 2 bag's folder name (``-o walk.db3``)."""


COMPRESSIONS: dict[LogFormat, tuple[str, ...]] = {
    LogFormat.MCAP: ("none", "lz4", "zstd"),
    LogFormat.ROS1: ("none", "bz2", "lz4"),
    LogFormat.ROS2_SQLITE3: ("none", "zstd"),
    LogFormat.ROS2_MCAP: ("none", "zstd"),
}
"""The compressions each format can be written with."""


def check_compression(fmt: LogFormat, compression: str | None) -> None:
    """Raise :class:`ConfigError` if ``fmt`` cannot be written with ``compression``."""
    if compression is not None and compression not in COMPRESSIONS[fmt]:
        raise ConfigError(
            f"{fmt.value} logs cannot be compressed with {compression}",
            hint=f"use one of {', '.join(COMPRESSIONS[fmt])}",
        )


def simulate(
    scenario: str,
    output: str | Path,
    *,
    fmt: LogFormat | str | None = None,
    seed: int | None = None,
    duration_s: float | None = None,
    config: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    truth_json: str | Path | None = None,
    force: bool = False,
    compression: Compression | None = None,
    progress: ProgressCallback | None = None,
    protocol: str | None = None,
) -> SimulateResult:
    """Simulate ``scenario`` and write it as a log at ``output``.

    Args:
        scenario: One of :data:`impplan_cli.core.simulation.scenarios.SCENARIOS`.
        output: The log to write (a directory for ROS 2 bags).
        fmt: The container format; inferred from ``output`` when None.
        seed: Overrides the configured seed.
        duration_s: Overrides the configured duration, s.
        config: A YAML file overriding the defaults.
        overrides: Further overrides, shaped like the config file (applied after it).
        truth_json: Also write the ground truth to this JSON file.
        force: Replace existing outputs.
        compression: Container compression (MCAP: none, lz4, zstd; ROS 1: none, bz2, lz4;
            ROS 2: none, zstd); None for each format's default.
        progress: Called with ``(samples written, samples in all)``.
        protocol: ``identify`` only: how each trial's free response starts, ``hold``,
            ``step``, ``push`` or ``damped`` (overrides the configured ``protocol``).

    Raises:
        ConfigError: Unknown scenario or format, or a bad parameter.
        OutputExistsError: An output exists and ``force`` is false.
    """
    from impplan_cli.core.simulation.registry import build
    from impplan_cli.files.scenario_config import scenario_config
    from impplan_cli.outputs import atomic_output, check_outputs, write_text

    started = time.perf_counter()
    log_format = infer_format(output, fmt)
    check_compression(log_format, compression)
    if protocol is not None:
        if scenario != "identify":
            raise ConfigError(
                "--protocol applies to the identify scenario only",
                value=scenario,
                hint="leave --protocol out, or simulate identify",
            )
        section = dict((overrides or {}).get("identify") or {})
        overrides = {**(overrides or {}), "identify": {**section, "protocol": protocol}}
    cfg = scenario_config(
        scenario, config=config, overrides=overrides, seed=seed, duration_s=duration_s
    )
    check_outputs(output, truth_json, force=force)
    output = Path(output)
    truth_path = None if truth_json is None else Path(truth_json)
    data = build(scenario, cfg)
    with atomic_output(
        output, force=force, directory=log_format.is_rosbag and log_format is not LogFormat.ROS1
    ) as tmp:
        counts = write_log(data, tmp, log_format, compression=compression, progress=progress)
    if truth_path is not None:
        write_text(
            truth_path, json.dumps(data.truth, indent=2, allow_nan=False) + "\n", force=force
        )
    return SimulateResult(
        path=output,
        format=log_format,
        scenario=scenario,
        seed=data.seed,
        samples=data.n,
        duration_s=(data.n - 1) * data.ts,
        messages=counts,
        truth=data.truth,
        truth_json=truth_path,
        elapsed_s=time.perf_counter() - started,
    )


def truth_text(truth: dict[str, Any]) -> str:
    """The ground truth as the JSON text of ``/impplan_truth``."""
    return json.dumps(truth, allow_nan=False)


def write_log(
    data: Any,
    path: str | Path,
    fmt: LogFormat,
    *,
    compression: Compression | None = None,
    progress: ProgressCallback | None = None,
    fast: bool = True,
) -> dict[str, int]:
    """Write the scenario ``data`` (a :class:`~impplan_cli.core.simulation.scenarios.ScenarioData`)
    as a log; returns the number of messages per topic.

    Args:
        data: The simulated scenario.
        path: The log to create (must not exist).
        fmt: The container format.
        compression: Container compression (see :func:`simulate`).
        progress: Called with ``(samples written, samples in all)``.
        fast: Serialise the fixed-layout messages in bulk (byte-identical to rosbags);
            False serialises every message with rosbags.
    """
    import numpy as np

    from impplan_cli.logs.fastwrite import CompressingLogWriter, probe, split

    world = str(data.truth["config"]["frames"]["world"])
    body = str(data.truth["config"]["frames"]["body"])
    counts = {topic: 0 for role, (topic, _) in TOPICS.items() if role != "event" or data.events}
    with CompressingLogWriter(path, fmt, compression=compression) as log:
        # The event topic only when there are events: readers see an empty topic as a
        # missing signal.
        roles = [r for r in TOPICS if r != "event" or data.events]
        h = {role: log.add_topic(*TOPICS[role]) for role in roles}
        builders: dict[str, Callable[[int, Sequence[float]], Any]] = {
            "odom": lambda t, v: log.odometry(t, world, body, v[0:3], v[3:7], v[7:10], v[10:13]),
            "pose": lambda t, v: log.pose_stamped(t, world, v[0:3], v[3:7]),
            "twist": lambda t, v: log.twist_stamped(t, world, v[0:3], v[3:6]),
            "gains": lambda t, v: log.float64_array(v),
            "inertia": lambda t, v: log.float64_array(v),
        }
        widths = {"odom": 13, "pose": 7, "twist": 6, "gains": 12, "inertia": data.inertia.width}

        def serializer(role: str) -> Callable[[int, Sequence[float]], bytes]:
            return lambda t, v: log.serialize(h[role], builders[role](t, v))

        layouts = {
            role: (
                probe(serializer(role), widths[role], stamped=role in {"odom", "pose", "twist"})
                if fast
                else None
            )
            for role in builders
        }
        t0 = int(data.t_ns(0, 1)[0])
        text = truth_text(data.truth)
        log.write(h["truth"], t0, log.string(text))
        counts[TOPICS["truth"][0]] += 1
        log.add_metadata(TRUTH_METADATA, {"json": text})
        events = list(data.events)
        next_event = 0
        for chunk in data.chunks(CHUNK):
            ref, meas = chunk.reference, chunk.measured
            values = {
                "odom": np.hstack([meas.p, meas.q, meas.v_body, meas.w_body]),
                "pose": np.hstack([ref.p, ref.q]),
                "twist": np.hstack([ref.v, ref.w]),
                "gains": chunk.gains,
                "inertia": chunk.inertia,
            }
            stamps = chunk.t_ns.tolist()
            payloads: dict[str, list[bytes]] = {}
            for role, layout in layouts.items():
                if layout is not None:
                    payloads[role] = split(layout.pack(chunk.t_ns, values[role]), layout.size)
                else:
                    rows = values[role].tolist()
                    payloads[role] = [
                        log.serialize(h[role], builders[role](t, row))
                        for t, row in zip(stamps, rows, strict=True)
                    ]
            handles = [h[role] for role in builders]
            columns = [payloads[role] for role in builders]
            # event samples of this chunk, relative to its start
            marks: dict[int, list[str]] = {}
            while next_event < len(events) and events[next_event].index < chunk.stop:
                ev = events[next_event]
                marks.setdefault(ev.index - chunk.start, []).append(json.dumps(ev.data))
                next_event += 1
            h0, h1, h2, h3, h4 = handles
            write = log.write_raw
            for i, (t, m0, m1, m2, m3, m4) in enumerate(zip(stamps, *columns, strict=True)):
                write(h0, t, m0)
                write(h1, t, m1)
                write(h2, t, m2)
                write(h3, t, m3)
                write(h4, t, m4)
                if i in marks:
                    for text in marks[i]:
                        log.write(h["event"], t, log.string(text))
            if progress is not None:
                progress(chunk.stop, data.n)
        for role in builders:
            counts[TOPICS[role][0]] += data.n
        if data.events:
            counts[TOPICS["event"][0]] += next_event
    return counts
