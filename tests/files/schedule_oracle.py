"""The schedule writers one Python string or message per value: the oracle the streaming
writers must match byte for byte (JSON, CSV) and topic by topic, message for message (MCAP)."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.planning.schedule import LIMIT_NAMES, Schedule
from impplan_cli.files.schedule_format import (
    BOUNDS_TOPIC,
    FORMAT_TAG,
    GAINS_TOPIC,
    INERTIA_TOPIC,
    OPTIONAL,
    REQUIRED,
    STATE_TOPIC,
)
from impplan_cli.files.schedule_write import _jsonable
from impplan_cli.naming import AXES
from impplan_cli.outputs import atomic_output

FloatArray = NDArray[np.float64]
_QUOTED = np.array([json.dumps(name) for name in LIMIT_NAMES], dtype=object)
_NAMES = np.array(LIMIT_NAMES, dtype=object)


def _series(values: NDArray[Any]) -> str:
    """A JSON list of ``values``; one element when they are all equal; ``null`` for inf/NaN."""
    if values.size and np.all(values == values[0]):
        values = values[:1]
    if values.dtype == np.bool_:
        return "[" + ", ".join("true" if v else "false" for v in values.tolist()) + "]"
    if np.issubdtype(values.dtype, np.integer):
        return "[" + ", ".join(_QUOTED[values].tolist()) + "]"
    items = values.tolist()
    if not np.isfinite(values).all():
        return "[" + ", ".join(repr(v) if math.isfinite(v) else "null" for v in items) + "]"
    return "[" + ", ".join(map(repr, items)) + "]"


def schedule_json_text(schedule: Schedule) -> str:
    """The JSON text of a schedule (see the module docstring)."""
    out = io.StringIO()
    out.write("{\n")
    out.write(f'  "format": "{FORMAT_TAG}",\n')
    out.write(f'  "ts": {schedule.ts!r},\n')
    out.write(f'  "constraint": {json.dumps(schedule.constraint)},\n')
    out.write(f'  "zeta": {schedule.zeta!r},\n')
    if schedule.d_intrinsic is not None:
        d_int = dict(zip(AXES, schedule.d_intrinsic.tolist(), strict=True))
        out.write(f'  "d_intrinsic": {json.dumps(d_int)},\n')
    out.write(f'  "t": {_series_full(schedule.t)},\n')
    out.write('  "axes": {\n')
    for j, axis in enumerate(AXES):
        fields = [(name, getattr(schedule, name)) for name in (*REQUIRED, *OPTIONAL)]
        parts = [f'      "{name}": {_series(arr[:, j])}' for name, arr in fields if arr is not None]
        comma = "," if j < len(AXES) - 1 else ""
        out.write(f'    "{axis}": {{\n' + ",\n".join(parts) + f"\n    }}{comma}\n")
    out.write("  },\n")
    inputs = json.dumps(_jsonable(schedule.inputs), indent=2, allow_nan=False)
    inputs = inputs.replace("\n", "\n  ")
    out.write(f'  "inputs": {inputs}\n')
    out.write("}\n")
    return out.getvalue()


def _series_full(values: FloatArray) -> str:
    return "[" + ", ".join(map(repr, values.tolist())) + "]"


def schedule_csv_text(schedule: Schedule) -> str:
    """The CSV text of a schedule: ``# key: value`` comments, a header, one row per sample."""
    names = ["t"]
    columns: list[list[str]] = [[repr(v) for v in schedule.t.tolist()]]
    for field in (*REQUIRED, *OPTIONAL):
        arr = getattr(schedule, field)
        if arr is None:
            continue
        for j, axis in enumerate(AXES):
            names.append(f"{field}_{axis}")
            col = arr[:, j]
            if field == "limit":
                columns.append(_NAMES[col].tolist())
            elif field == "feasible":
                columns.append(["1" if v else "0" for v in col.tolist()])
            else:
                columns.append([repr(v) if math.isfinite(v) else "inf" for v in col.tolist()])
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
    rows = [",".join(cells) for cells in zip(*columns, strict=True)]
    return "\n".join([*head, ",".join(names), *rows]) + "\n"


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
    state = np.ascontiguousarray(
        np.hstack(
            [schedule.t[:, None]]
            + [np.asarray(getattr(schedule, name), np.float64) for name in fields]
        ),
        dtype="<f8",
    )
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
            },
        )
        prefix = {
            "gains": _cdr_prefix(log, topics["gains"], 12),
            "bounds": _cdr_prefix(log, topics["bounds"], 6),
            "inertia": _cdr_prefix(log, topics["inertia"], 6),
            "state": _cdr_prefix(log, topics["state"], state.shape[1]),
        }
        rows_b, rows_m = _changes(bounds), _changes(inertia)
        for i, t_ns in enumerate(stamps.tolist()):
            log.write_raw(topics["gains"], t_ns, prefix["gains"] + gains[i].tobytes())
            if i in rows_b:
                log.write_raw(topics["bounds"], t_ns, prefix["bounds"] + bounds[i].tobytes())
            if i in rows_m:
                log.write_raw(topics["inertia"], t_ns, prefix["inertia"] + inertia[i].tobytes())
            log.write_raw(topics["state"], t_ns, prefix["state"] + state[i].tobytes())
    return Path(path)


def _cdr_prefix(log: Any, handle: int, size: int) -> bytes:
    """The CDR bytes of a Float64MultiArray of ``size`` values, without the values.

    The values are the message's last ``8 * size`` bytes, so a message is this prefix
    followed by the little-endian doubles.
    """
    data = log.serialize(handle, log.float64_array(np.zeros(size)))
    if data[:2] != b"\x00\x01":
        raise AssertionError("expected little-endian CDR")
    return bytes(data[: len(data) - 8 * size])
