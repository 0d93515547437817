"""Write gain schedules (JSON, CSV, NPZ, MCAP, ROS 2 parameters);
:mod:`impplan_cli.files.schedule_read` reads them back (JSON, CSV, NPZ).

JSON: ``{"ts": ..., "t": [...], "axes": {"x": {"m": [...], "b": [...], "d": [...],
"k": [...], "limit": [...], "feasible": [...], "peak": [...], "mdot": [...]}, ...},
"constraint": ..., "zeta": ..., "inputs": {...}}``. A per-axis series whose samples are all
equal is written as a one-element list; with intrinsic damping an axis also carries
``d_total`` and the file ``d_intrinsic``. A reader needs only ``ts``, ``t`` and per axis
``m``, ``b``, ``d``, ``k``, so a schedule can be written by hand.

CSV: comment lines ``# key: value`` (``ts``, ``constraint``, ``zeta``, ``d_intrinsic``, and
``inputs`` as one line of JSON), a header ``t, m_x, ..., k_yaw, ...`` and one row per sample.

NPZ (numpy's ``savez``, uncompressed, no pickled objects): for long schedules, which JSON
and CSV hold as text (an hour at 400 Hz is ~0.6 GB of JSON). ``t`` (N,) and per series an
(N, 6) array in the axis order x y z roll pitch yaw, or (1, 6) when every sample is equal;
``limit`` as int8 codes into ``meta["limit_names"]``; ``meta`` a JSON string with
``format``, ``ts``, ``constraint``, ``zeta``, ``d_intrinsic``, ``inputs``, ``axes``.

MCAP: the gains as ``std_msgs/Float64MultiArray`` on ``/impedance/gains`` (k for the six
axes, then d), the bounds on ``/impedance/bounds`` and the inertia on
``/impedance/planned_inertia`` (each where it changes: at the first and last sample and on
both sides of each change), stamped on the source log's clock, so the schedule opens beside
the log in Foxglove or PlotJuggler. ``/impplan/schedule`` holds per sample the rest of the plan
(``t`` exactly, then ``d_total``, ``mdot``, ``peak``, ``feasible`` as 0/1 and ``limit`` codes,
six each, those the schedule has: metadata ``state_layout`` names them), and the metadata
record ``impplan_schedule`` the scalar fields and ``inputs`` as JSON, so that
:func:`impplan_cli.files.schedule_read.read_schedule` reads back the schedule written.

A coupled schedule adds ``/impedance/gains_matrix`` (72 values per sample: K then D, each
6x6 row-major; metadata ``matrix_layout``) and ``/impedance/planned_inertia_matrix`` (Lambda,
36 values row-major, where it changes). A coupled series keeps in ``inputs`` (JSON
``inputs``, NPZ ``meta["inputs"]``, MCAP metadata ``impplan_schedule`` key ``inputs``) the
``lyapunov`` ``eps`` (s) and ``margin`` of its stability condition, which ``impplan replay``
checks again.

ROS 2 parameters: a parameter YAML with the (constant) gains.
"""

from __future__ import annotations

import io
import json
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.planning.schedule import LIMIT_NAMES, Schedule
from impplan_cli.errors import ConfigError
from impplan_cli.files.schedule_format import (
    BOUNDS_TOPIC,
    FORMAT_TAG,
    FORMATS,
    GAINS_TOPIC,
    INERTIA_TOPIC,
    MATRIX_GAINS_TOPIC,
    MATRIX_INERTIA_TOPIC,
    MATRIX_LAYOUT,
    OPTIONAL,
    REQUIRED,
    STATE_TOPIC,
)
from impplan_cli.naming import AXES
from impplan_cli.outputs import atomic_output, write_text

FloatArray = NDArray[np.float64]

MCAP_BLOCK_ROWS = 4096
"""Samples of gains and state written at once into an MCAP schedule."""


def schedule_format(path: str | Path) -> str:
    """``json``, ``csv`` or ``mcap`` from the suffix of ``path``."""
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise ConfigError(
            "unknown schedule format",
            value=Path(path).suffix or Path(path).name,
            hint="name the output .json, .csv, .npz or .mcap",
        )
    return suffix


def write_schedule(schedule: Schedule, path: str | Path, *, force: bool = False) -> Path:
    """Write ``schedule`` in the format its suffix names (atomically; ``force`` to replace)."""
    fmt = schedule_format(path)
    if fmt == "json":
        return write_schedule_json(schedule, path, force=force)
    if fmt == "csv":
        return write_schedule_csv(schedule, path, force=force)
    if fmt == "npz":
        return write_schedule_npz(schedule, path, force=force)
    return write_schedule_mcap(schedule, path, force=force)


# -- JSON and CSV -------------------------------------------------------------------------------


def write_schedule_json(schedule: Schedule, path: str | Path, *, force: bool = False) -> Path:
    """Write ``schedule`` as JSON (see the module docstring), streamed, atomically."""
    from impplan_cli.files.schedule_text import write_json

    with atomic_output(path, force=force) as tmp, open(tmp, "w", encoding="utf-8") as out:
        write_json(schedule, out, _jsonable(schedule.inputs))
    return Path(path)


def schedule_json_text(schedule: Schedule) -> str:
    """The JSON text of a schedule (see the module docstring)."""
    from impplan_cli.files.schedule_text import write_json

    out = io.StringIO()
    write_json(schedule, out, _jsonable(schedule.inputs))
    return out.getvalue()


def _jsonable(value: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays converted, non-finite floats to null."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    return value


def _csv_head(schedule: Schedule) -> str:
    """The comment lines and the header line of a CSV schedule."""
    from impplan_cli.files.schedule_text import csv_header

    head = [
        f"# format: {FORMAT_TAG}",
        f"# ts: {schedule.ts!r}",
        f"# constraint: {schedule.constraint}",
        f"# zeta: {schedule.zeta!r}",
    ]
    if schedule.d_intrinsic is not None:
        head.append("# d_intrinsic: " + " ".join(repr(v) for v in schedule.d_intrinsic.tolist()))
    if schedule.inputs:  # what it was planned from, as one line of JSON (as the JSON file has it)
        head.append("# inputs: " + json.dumps(_jsonable(schedule.inputs), allow_nan=False))
    return "\n".join([*head, ",".join(csv_header(schedule))]) + "\n"


def write_schedule_csv(schedule: Schedule, path: str | Path, *, force: bool = False) -> Path:
    """Write ``schedule`` as CSV (see the module docstring), streamed, atomically.

    Raises:
        ConfigError: A coupled schedule (its matrices have no CSV columns).
    """
    from impplan_cli.files.schedule_text import write_csv_rows

    _refuse_coupled_csv(schedule, path)
    with atomic_output(path, force=force) as tmp, open(tmp, "w", encoding="utf-8") as out:
        out.write(_csv_head(schedule))
        write_csv_rows(schedule, out)
    return Path(path)


def schedule_csv_text(schedule: Schedule) -> str:
    """The CSV text of a schedule: ``# key: value`` comments, a header, one row per sample."""
    from impplan_cli.files.schedule_text import write_csv_rows

    _refuse_coupled_csv(schedule, None)
    out = io.StringIO()
    out.write(_csv_head(schedule))
    write_csv_rows(schedule, out)
    return out.getvalue()


def _refuse_coupled_csv(schedule: Schedule, path: str | Path | None) -> None:
    if schedule.matrices is not None:
        raise ConfigError(
            "CSV holds per-axis schedules; write .json, .npz or .mcap",
            path=path,
            hint="a coupled plan's damping and inertia are full 6x6 matrices",
        )


# -- NPZ --------------------------------------------------------------------------------------


def write_schedule_npz(schedule: Schedule, path: str | Path, *, force: bool = False) -> Path:
    """Write ``schedule`` as an uncompressed ``.npz`` (see the module docstring), atomically."""
    arrays: dict[str, NDArray[Any]] = {"t": np.ascontiguousarray(schedule.t, dtype=np.float64)}
    for name in (*REQUIRED, *OPTIONAL):
        arr = getattr(schedule, name)
        if arr is None:
            continue
        arr = np.asarray(arr)
        one = len(arr) > 0 and bool(np.all(arr == arr[0]))
        arrays[name] = np.ascontiguousarray(arr[:1] if one else arr)
    for name, arr in (schedule.matrices or {}).items():
        arrays[f"matrices_{name}"] = np.ascontiguousarray(arr, dtype=np.float64)
    meta = {
        "format": FORMAT_TAG,
        "ts": schedule.ts,
        "constraint": schedule.constraint,
        "zeta": schedule.zeta,
        "d_intrinsic": None if schedule.d_intrinsic is None else schedule.d_intrinsic.tolist(),
        "inputs": _jsonable(schedule.inputs),
        "axes": list(AXES),
        "limit_names": list(LIMIT_NAMES),
    }
    arrays["meta"] = np.array(json.dumps(meta, allow_nan=False))
    with atomic_output(path, force=force) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)  # type: ignore[arg-type]
    return Path(path)


# -- MCAP and ROS 2 parameters ------------------------------------------------------------------


def _changes(values: NDArray[Any]) -> set[int]:
    """Rows to write of a held series: first, last, and both sides of every change."""
    changes = np.flatnonzero(np.any(values[1:] != values[:-1], axis=1)) + 1
    return set(np.unique(np.concatenate([[0, len(values) - 1], changes, changes - 1])).tolist())


def state_fields(schedule: Schedule) -> list[str]:
    """The per-sample fields ``/impplan/schedule`` holds for ``schedule`` (after ``t``)."""
    return [name for name in OPTIONAL if getattr(schedule, name) is not None]


def write_schedule_mcap(schedule: Schedule, path: str | Path, *, force: bool = False) -> Path:
    """Write ``schedule`` as an MCAP log (ros2 profile, CDR; layout in the module docstring).

    Stamps are ``inputs["t0_ns"]`` (the source log's first message, when known) plus ``t``.
    """
    from impplan_cli.logs.formats import LogFormat
    from impplan_cli.logs.writers import LogWriter

    t0_ns = int(schedule.inputs.get("t0_ns") or 0)
    stamps = t0_ns + np.round(schedule.t * 1e9).astype(np.int64)
    gains = np.ascontiguousarray(np.hstack([schedule.k, schedule.d]), dtype="<f8")
    bounds = np.ascontiguousarray(schedule.b, dtype="<f8")
    inertia = np.ascontiguousarray(schedule.m, dtype="<f8")
    fields = state_fields(schedule)
    columns = [schedule.t[:, None]] + [getattr(schedule, name) for name in fields]

    def state(rows: slice) -> FloatArray:
        """The ``/impplan/schedule`` values of ``rows``: t, then each field's six."""
        return np.hstack([np.asarray(c[rows], np.float64) for c in columns])

    with atomic_output(path, force=force) as tmp, LogWriter(tmp, LogFormat.MCAP) as log:
        topics = {
            name: log.add_topic(topic, "std_msgs/msg/Float64MultiArray")
            for name, topic in (
                ("gains", GAINS_TOPIC),
                ("bounds", BOUNDS_TOPIC),
                ("inertia", INERTIA_TOPIC),
                ("state", STATE_TOPIC),
            )
        }
        coupled = schedule.matrices is not None
        if coupled:
            topics["gains_matrix"] = log.add_topic(
                MATRIX_GAINS_TOPIC, "std_msgs/msg/Float64MultiArray"
            )
            topics["inertia_matrix"] = log.add_topic(
                MATRIX_INERTIA_TOPIC, "std_msgs/msg/Float64MultiArray"
            )
        d_int = None if schedule.d_intrinsic is None else schedule.d_intrinsic.tolist()
        log.add_metadata(
            "impplan_schedule",
            {
                "format": FORMAT_TAG,
                "ts": repr(schedule.ts),
                "constraint": str(schedule.constraint),
                "zeta": repr(schedule.zeta),
                "gains_layout": "k_x k_y k_z k_roll k_pitch k_yaw d_x d_y d_z d_roll d_pitch d_yaw",
                "state_layout": " ".join(["t", *fields]),
                "t0_ns": str(t0_ns),
                "d_intrinsic": json.dumps(d_int),
                "inputs": json.dumps(_jsonable(schedule.inputs), allow_nan=False),
                **({"matrix_layout": MATRIX_LAYOUT} if coupled else {}),
            },
        )
        prefix = {
            "gains": _cdr_prefix(log, topics["gains"], 12),
            "state": _cdr_prefix(log, topics["state"], 1 + 6 * len(fields)),
        }
        prefix_b = _cdr_prefix(log, topics["bounds"], 6)
        prefix_m = _cdr_prefix(log, topics["inertia"], 6)
        rows_b, rows_m = sorted(_changes(bounds)), sorted(_changes(inertia))
        held_series = [(rows_b, prefix_b, bounds, "bounds"), (rows_m, prefix_m, inertia, "inertia")]
        fixed: list[tuple[str, Any]] = [("gains", gains), ("state", None)]
        if coupled:
            n = len(schedule)
            K, D = (schedule.matrix(name).reshape(n, 36) for name in ("K", "D"))
            lam = np.ascontiguousarray(schedule.matrix("Lambda").reshape(n, 36), dtype="<f8")
            prefix["gains_matrix"] = _cdr_prefix(log, topics["gains_matrix"], 72)
            fixed.append(("gains_matrix", np.hstack([K, D])))
            prefix_lam = _cdr_prefix(log, topics["inertia_matrix"], 36)
            held_series.append((sorted(_changes(lam)), prefix_lam, lam, "inertia_matrix"))
        # Time blocks: every sample's gains and state at once, then the block's held rows.
        for start in range(0, len(stamps), MCAP_BLOCK_ROWS):
            block = slice(start, start + MCAP_BLOCK_ROWS)
            for name, series in fixed:
                values = state(block) if series is None else series[block]
                payload = _float64_arrays(prefix[name], values)
                log.write_fixed(topics[name], stamps[block], payload)
            end = start + MCAP_BLOCK_ROWS
            for held_rows, head, held, name in held_series:
                for i in (r for r in held_rows if start <= r < end):
                    log.write_raw(topics[name], int(stamps[i]), head + held[i].tobytes())
    return Path(path)


def _float64_arrays(prefix: bytes, values: FloatArray) -> NDArray[np.uint8]:
    """(N, len(prefix) + 8 K) bytes: each row of the (N, K) ``values`` as a serialised
    Float64MultiArray (``prefix``, then the little-endian doubles)."""
    out = np.empty((len(values), len(prefix) + 8 * values.shape[1]), dtype=np.uint8)
    out[:, : len(prefix)] = np.frombuffer(prefix, dtype=np.uint8)
    out[:, len(prefix) :] = np.ascontiguousarray(values, dtype="<f8").view(np.uint8)
    return out


def _cdr_prefix(log: Any, handle: int, size: int) -> bytes:
    """The CDR bytes of a Float64MultiArray of ``size`` values, without the values.

    The values are the message's last ``8 * size`` bytes, so a message is this prefix
    followed by the little-endian doubles.
    """
    data = log.serialize(handle, log.float64_array(np.zeros(size)))
    if data[:2] != b"\x00\x01":
        raise AssertionError("expected little-endian CDR")
    return bytes(data[: len(data) - 8 * size])


ROS_NODE = re.compile(r"^[A-Za-z0-9_~/*]+$")
"""A node name or pattern of a ROS 2 parameter file: ``/**``, ``/ns/node``, ``/*/node``."""


def check_ros_node(node: str) -> str:
    """``node`` if it can name a node in a ROS 2 parameter file; ConfigError otherwise."""
    if not ROS_NODE.match(node):
        raise ConfigError(
            "--ros-node is not a ROS 2 node name",
            value=repr(node),
            hint="give a name or pattern of letters, digits, _ ~ / and *, e.g. /** or "
            "/robot/impedance_controller",
        )
    return node


def write_ros_params(
    schedule: Schedule, path: str | Path, *, node: str = "/**", force: bool = False
) -> Path:
    """A ROS 2 parameter file with the schedule's gains, which must be constant.

    Raises:
        ConfigError: The gains change over the schedule; ``node`` names no node.
    """
    check_ros_node(node)
    if schedule.matrices is not None:
        raise ConfigError(
            "--ros-params holds per-axis gains, not a coupled plan's 6x6 damping",
            path=path,
            hint="write the schedule with -o NAME.json (its matrices.K and matrices.D)",
        )
    if not schedule.is_constant():
        raise ConfigError(
            "--ros-params needs constant gains, but the planned gains change over time",
            value=f"{len(schedule)} samples",
            hint="plan with a constant --inertia and --b, or write a schedule with -o",
        )
    import yaml

    d, k = schedule.d[0], schedule.k[0]
    doc = {
        node: {
            "ros__parameters": {
                "impedance": {
                    "axes": list(AXES),
                    "stiffness": [float(v) for v in k],
                    "damping": [float(v) for v in d],
                }
            }
        }
    }
    comment = (
        "# Impedance gains planned by impplan "
        f"(constraint {schedule.constraint}, zeta {schedule.zeta:g}).\n"
        "# stiffness: N/m x y z, N m/rad roll pitch yaw; damping: N s/m, N m s/rad.\n"
        f"# b: {', '.join(f'{v:g}' for v in schedule.b[0])}; "
        f"m: {', '.join(f'{v:g}' for v in schedule.m[0])}\n"
    )
    return write_text(
        path, comment + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None), force=force
    )
