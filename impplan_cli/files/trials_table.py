"""A user's table of identification trials (``impplan identify --trials FILE``).

CSV with a header row, or YAML or JSON (a list of mappings, or a mapping with a ``trials``
list: the ``--truth-json`` of ``impplan simulate identify`` is one). Columns / keys:

- ``axis``: ``x`` ... ``yaw``;
- ``start``, ``end`` (or ``start_s``, ``end_s``): the trial's span, s from the log's first
  message (the release is found inside it);
- ``k``: the stiffness during the trial, N/m (N m/rad);
- optional ``d`` (the controller's damping gain during the trial, N s/m or N m s/rad;
  default 0), ``x0`` (nominal displacement, m or rad), ``trial`` (a name), and ``log``
  (which log the times refer to: its path as given, file name, stem, or 0-based position;
  needed with several logs).

Example (CSV)::

    axis,start,end,k,x0
    x,12.0,15.0,800,0.02
    x,15.5,18.5,1000,0.02
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from impplan_cli.errors import ConfigError, InputError
from impplan_cli.naming import AXES
from impplan_cli.outputs import note_input

REQUIRED = ("axis", "start", "end", "k")
OPTIONAL = ("d", "x0", "trial", "log")
TIME_TOLERANCE_S = 1e-6
"""Times this close outside a log still count as inside (rounding of printed times)."""


@dataclass(frozen=True)
class TableRow:
    """One row of the table.

    Attributes:
        axis: Axis name.
        start_s, end_s: The span, s from the log's first message.
        k: Stiffness, N/m (N m/rad).
        x0: Nominal displacement or None.
        label: The row's ``trial`` name, or its row number.
        log: The ``log`` column as written, or None.
        line: Row number in the file (1 = first data row), for messages.
        d_c: The controller's damping gain during the trial, N s/m (N m s/rad).
    """

    axis: str
    start_s: float
    end_s: float
    k: float
    x0: float | None
    label: str
    log: str | None
    line: int
    d_c: float = 0.0


def read_trials_table(path: str | Path) -> list[TableRow]:
    """Read and check a trials table (CSV, or YAML or JSON by the ``.yaml``/``.yml``/``.json``
    suffix).

    Raises:
        ConfigError: Unreadable file, missing columns, bad values, no rows.
    """
    from impplan_cli.files.textfile import read_text

    path = Path(path)
    note_input(path)
    try:
        text = read_text(path)
    except InputError as err:
        raise ConfigError("cannot read the trials table", value=err.value, path=path) from None
    if path.suffix.lower() in (".yaml", ".yml", ".json"):  # JSON is YAML
        records = _yaml_records(text, path)
    else:
        records = _csv_records(text, path)
    if not records:
        raise ConfigError("the trials table has no rows", path=path, hint=_columns_hint())
    return [_row(record, i + 1, path) for i, record in enumerate(records)]


def rows_for_logs(
    rows: Sequence[TableRow],
    *,
    logs: Sequence[str | Path],
    durations: Sequence[float],
    path: str | Path,
) -> list[list[TableRow]]:
    """The rows of each log, with their times checked against it.

    Args:
        rows: The table.
        logs: The logs as given (paths), in order.
        durations: Each log's duration, s (its time axis runs from 0 to that).
        path: The table's file, for messages.

    Raises:
        ConfigError: A row names no log when there are several, names an unknown log, or
            has times outside its log.
    """
    out: list[list[TableRow]] = [[] for _ in logs]
    for row in rows:
        index = _which_log(row, logs, path)
        duration = durations[index]
        if row.start_s < -TIME_TOLERANCE_S or row.end_s > duration + TIME_TOLERANCE_S:
            raise ConfigError(
                f"trial table row {row.line} names times outside the log "
                f"{Path(logs[index]).name} (0 .. {duration:.3f} s)",
                value=f"start {row.start_s:g}, end {row.end_s:g}",
                path=path,
                hint="times are seconds from the log's first message (see `impplan inspect`)",
            )
        out[index].append(row)
    return out


def _which_log(row: TableRow, logs: Sequence[str | Path], path: str | Path) -> int:
    if row.log is None:
        if len(logs) == 1:
            return 0
        raise ConfigError(
            f"trial table row {row.line} has no log column but there are {len(logs)} logs",
            path=path,
            hint="add a `log` column naming the file (or its 0-based position) of each row",
        )
    wanted = row.log.strip()
    for i, log in enumerate(logs):
        p = Path(log)
        if wanted in (str(log), p.name, p.stem, str(p.resolve())):
            return i
    if wanted.isdigit() and int(wanted) < len(logs):
        return int(wanted)
    raise ConfigError(
        f"trial table row {row.line} names a log that was not given",
        value=wanted,
        path=path,
        hint="logs given: " + ", ".join(Path(log).name for log in logs),
    )


def _csv_records(text: str, path: Path) -> list[dict[str, Any]]:
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    csv.field_size_limit(MAX_FIELD)
    reader = csv.DictReader(lines, restkey=_EXTRA)
    records: list[dict[str, Any]] = []
    try:
        fields = [f.strip().lower() for f in reader.fieldnames or []]
        _check_columns(fields, path)
        for raw in reader:
            if _EXTRA in raw:
                raise ConfigError(
                    f"trial table row {len(records) + 1} has more cells than the header",
                    value=f"{len(fields) + len(raw[_EXTRA])} cells, {len(fields)} columns",
                    path=path,
                    hint="quote a cell that holds a comma, or add the column to the header",
                )
            records.append({(k or "").strip().lower(): (v or "").strip() for k, v in raw.items()})
    except csv.Error as err:
        raise ConfigError(
            "the trials table is not valid CSV", value=str(err)[:100], path=path
        ) from None
    return records


MAX_FIELD = 1 << 20
"""The longest CSV cell read (characters); a longer one is an error (csv's own limit)."""
_EXTRA = "\0extra"


def _yaml_records(text: str, path: Path) -> list[dict[str, Any]]:
    from impplan_cli.files.textfile import parse_yaml

    data = parse_yaml(text, path=path, what="the trials table is not valid YAML")
    if isinstance(data, Mapping) and "trials" in data:
        data = data["trials"]
    if not isinstance(data, list) or not all(isinstance(r, Mapping) for r in data):
        raise ConfigError(
            "the trials table must be a list of mappings (or have a `trials` list)",
            path=path,
            hint=_columns_hint(),
        )
    records = [{str(k).strip().lower(): v for k, v in r.items()} for r in data]
    for record in records:
        for key in ("start", "end"):  # the simulator's ground truth names them start_s, end_s
            if key not in record and f"{key}_s" in record:
                record[key] = record.pop(f"{key}_s")
        _check_columns(list(record), path)
    return records


def _check_columns(fields: Sequence[str], path: Path) -> None:
    missing = [c for c in REQUIRED if c not in fields]
    if missing:
        raise ConfigError(
            "the trials table lacks columns",
            value=", ".join(missing),
            path=path,
            hint=_columns_hint(),
        )


def _row(record: Mapping[str, Any], line: int, path: Path) -> TableRow:
    axis = str(record["axis"]).strip()
    if axis not in AXES:
        raise ConfigError(
            f"trial table row {line}: unknown axis",
            value=axis,
            path=path,
            hint=f"use one of {' '.join(AXES)}",
        )
    start = _float(record, "start", line, path)
    end = _float(record, "end", line, path)
    k = _float(record, "k", line, path)
    if not end > start:
        raise ConfigError(
            f"trial table row {line}: end must be after start",
            value=f"{start:g} .. {end:g}",
            path=path,
        )
    if not k > 0:
        raise ConfigError(f"trial table row {line}: k must be positive", value=k, path=path)
    x0_raw = record.get("x0")
    x0 = None if x0_raw in (None, "") else _float(record, "x0", line, path)
    label_raw = record.get("trial")
    label = str(line) if label_raw in (None, "") else str(label_raw)
    log_raw = record.get("log")
    log = None if log_raw in (None, "") else str(log_raw)
    d_c = 0.0 if record.get("d") in (None, "") else _float(record, "d", line, path)
    if d_c < 0:
        raise ConfigError(f"trial table row {line}: d must not be negative", value=d_c, path=path)
    return TableRow(axis, start, end, k, x0, label, log, line, d_c)


def _float(record: Mapping[str, Any], key: str, line: int, path: Path) -> float:
    value = record.get(key)
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(
            f"trial table row {line}: {key} must be a number", value=value, path=path
        ) from None
    if out != out or out in (float("inf"), float("-inf")):
        raise ConfigError(f"trial table row {line}: {key} must be finite", value=value, path=path)
    return out


def _columns_hint() -> str:
    return "columns: axis, start, end, k (and optionally d, x0, trial, log)"
