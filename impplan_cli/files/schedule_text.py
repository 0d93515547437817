"""The text schedules, JSON and CSV, written as a stream of blocks of rows.

Each value is written as Python's ``repr`` writes it (the shortest text that reads back to
the same float), so the files are the same whichever way they are produced. An hour at
400 Hz is 1.44 M rows: the rows are formatted a block at a time, each distinct value of a
block's column once (schedules hold long runs of equal gains and bounds), and written
straight to the file, so memory stays at a block's text whatever the schedule's length.
The layouts are in :mod:`impplan_cli.files.schedule_write`.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Iterator
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.planning.schedule import LIMIT_NAMES, Schedule
from impplan_cli.files.schedule_format import FORMAT_TAG, OPTIONAL, REQUIRED
from impplan_cli.naming import AXES

BLOCK_ROWS = 8192
"""Rows formatted at a time."""

SERIES = (*REQUIRED, *OPTIONAL)
"""The per-axis series in the order the files hold them."""

_QUOTED = np.array([json.dumps(name) for name in LIMIT_NAMES], dtype=object)
_NAMES = np.array(LIMIT_NAMES, dtype=object)
_BOOL_JSON = np.array(["false", "true"], dtype=object)
_BOOL_CSV = np.array(["0", "1"], dtype=object)


def float_texts(values: NDArray[np.float64], nonfinite: str | None = None) -> NDArray[Any]:
    """``repr`` of each value as an object array; inf and NaN as ``nonfinite`` when given
    (``null`` in JSON, ``inf`` in CSV). A run of equal values (equal bit patterns, so
    ``-0.0`` stays ``-0.0``) is formatted once."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    if len(values) == 0:
        return np.empty(0, dtype=object)
    bits = values.view(np.uint64)
    starts = np.flatnonzero(bits[1:] != bits[:-1]) + 1
    if 4 * len(starts) < len(values):  # mostly runs: format each run's value once
        starts = np.concatenate([np.zeros(1, dtype=np.intp), starts])
        lengths = np.diff(np.append(starts, len(values)))
        return np.repeat(np.array(_texts(values[starts], nonfinite), dtype=object), lengths)
    return np.array(_texts(values, nonfinite), dtype=object)


def _texts(values: NDArray[np.float64], nonfinite: str | None) -> list[str]:
    if nonfinite is None or bool(np.isfinite(values).all()):
        return list(map(repr, values.tolist()))
    return [repr(v) if v - v == 0.0 else nonfinite for v in values.tolist()]


def _blocks(n: int) -> Iterator[slice]:
    for start in range(0, n, BLOCK_ROWS):
        yield slice(start, min(start + BLOCK_ROWS, n))


def _present(schedule: Schedule) -> list[tuple[str, NDArray[Any]]]:
    return [(name, arr) for name in SERIES if (arr := getattr(schedule, name)) is not None]


# -- JSON -------------------------------------------------------------------------------------


def _json_list(out: IO[str], texts: Iterator[NDArray[Any]]) -> None:
    """Write ``[a, b, ...]`` from blocks of texts."""
    out.write("[")
    first = True
    for block in texts:
        if len(block) == 0:
            continue
        if not first:
            out.write(", ")
        out.write(", ".join(block.tolist()))
        first = False
    out.write("]")


def _json_texts(values: NDArray[Any]) -> Iterator[NDArray[Any]]:
    """Blocks of a series' JSON texts; one element when all values are equal."""
    if values.size and bool(np.all(values == values[0])):
        values = values[:1]
    for part in _blocks(len(values)):
        block = values[part]
        if block.dtype == np.bool_:
            yield _BOOL_JSON[block.astype(np.intp)]
        elif np.issubdtype(block.dtype, np.integer):
            yield _QUOTED[block]
        else:
            yield float_texts(block, "null")


def write_json(schedule: Schedule, out: IO[str], inputs: Any) -> None:
    """Write the JSON text of ``schedule`` to ``out`` (``inputs``: its JSON-ready inputs)."""
    out.write("{\n")
    out.write(f'  "format": "{FORMAT_TAG}",\n')
    out.write(f'  "ts": {schedule.ts!r},\n')
    out.write(f'  "constraint": {json.dumps(schedule.constraint)},\n')
    out.write(f'  "zeta": {schedule.zeta!r},\n')
    if schedule.d_intrinsic is not None:
        d_int = dict(zip(AXES, schedule.d_intrinsic.tolist(), strict=True))
        out.write(f'  "d_intrinsic": {json.dumps(d_int)},\n')
    out.write('  "t": ')
    _json_list(out, (float_texts(schedule.t[part]) for part in _blocks(len(schedule.t))))
    out.write(",\n")
    out.write('  "axes": {\n')
    fields = _present(schedule)
    for j, axis in enumerate(AXES):
        out.write(f'    "{axis}": {{\n')
        for i, (name, arr) in enumerate(fields):
            out.write(f'      "{name}": ')
            _json_list(out, _json_texts(arr[:, j]))
            out.write(",\n" if i < len(fields) - 1 else "\n")
        out.write("    }" + ("," if j < len(AXES) - 1 else "") + "\n")
    out.write("  },\n")
    if schedule.matrices is not None:
        out.write('  "matrices": {\n')
        for i, (name, arr) in enumerate(schedule.matrices.items()):
            out.write(f'    "{name}": [')
            out.write(", ".join(json.dumps(sample.tolist()) for sample in np.asarray(arr)))
            out.write("]" + ("," if i < len(schedule.matrices) - 1 else "") + "\n")
        out.write("  },\n")
    text = json.dumps(inputs, indent=2, allow_nan=False).replace("\n", "\n  ")
    out.write(f'  "inputs": {text}\n')
    out.write("}\n")


# -- CSV --------------------------------------------------------------------------------------


def csv_header(schedule: Schedule) -> list[str]:
    """The column names: ``t``, then ``<series>_<axis>`` for each series present."""
    return ["t"] + [f"{name}_{axis}" for name, _ in _present(schedule) for axis in AXES]


def write_csv_rows(schedule: Schedule, out: IO[str]) -> None:
    """Write one line per sample (``t`` and every series present) to ``out``.

    Runs of columns that hold one value over a block are joined into one text first, so a
    line is put together from fewer pieces where the gains are piecewise constant."""
    fields = _present(schedule)
    for part in _blocks(len(schedule.t)):
        cells: list[str | NDArray[Any]] = [float_texts(schedule.t[part])]
        for name, arr in fields:
            block = arr[part]
            for j in range(len(AXES)):
                cells.append(_csv_column(name, block[:, j]))
        out.write("\n".join(map(",".join, zip(*_merged(cells), strict=False))))
        out.write("\n")


def _csv_column(name: str, col: NDArray[Any]) -> str | NDArray[Any]:
    """A column's CSV texts, or its one text when every row of the block holds it."""
    ref = col.view(np.uint64) if col.dtype == np.float64 else col  # -0.0 is not 0.0 here
    same = bool(np.all(ref == ref[0]))
    if name == "limit":
        texts = _NAMES[col[:1] if same else col]
    elif name == "feasible":
        texts = _BOOL_CSV[(col[:1] if same else col).astype(np.intp)]
    else:
        texts = float_texts(col[:1] if same else col, "inf")
    return str(texts[0]) if same else texts


def _merged(cells: list[str | NDArray[Any]]) -> list[Any]:
    """The columns as iterables of texts: adjacent constant columns joined into one text,
    repeated for every row; the others as lists."""
    out: list[Any] = []
    run: list[str] = []
    for cell in cells:
        if isinstance(cell, str):
            run.append(cell)
            continue
        if run:
            out.append(itertools.repeat(",".join(run)))
            run = []
        out.append(cell.tolist())
    if run:
        out.append(itertools.repeat(",".join(run)))
    return out
