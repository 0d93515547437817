"""Read the planner's input files: limits, bounds tables, errors and identification results.

Every problem is a :class:`~impplan_cli.errors.ConfigError` naming the file, the value
and what to do, so that the command line prints it as one line.

- Limits YAML: a mapping with any of ``l_k``, ``u_k``, ``l_d``, ``u_d``, each six numbers
  in axis order (``.inf`` allowed for upper limits); a missing key keeps the paper's.
- Bounds YAML: a list of rows ``{t: seconds from the log's start, b: [six bounds]}``,
  strictly increasing in ``t``; each row holds from its time on.
- ``impplan errors`` JSON: ``x0_max`` and ``xdot0_max``, each a mapping axis -> value or a
  list of six (other keys are ignored: the file carries more).
- ``impplan identify`` JSON: ``{"axes": {"x": {"d_intrinsic": ..., "m": ...}, ...}}``;
  axes not listed have no intrinsic damping (other keys of an axis are ignored).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.planning.limits import PLANNED_RANGE
from impplan_cli.core.planning.planner import Limits
from impplan_cli.core.planning.schedule import BoundsTable
from impplan_cli.errors import ConfigError
from impplan_cli.files.textfile import kind_of, load_json, load_yaml
from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]

LIMIT_KEYS = ("l_k", "u_k", "l_d", "u_d")


@dataclass(frozen=True)
class Identified:
    """What ``impplan identify`` found: per-axis intrinsic damping and mass.

    Attributes:
        d_intrinsic: (6,) N s/m / N m s/rad; 0 on axes not identified.
        m: (6,) kg / kg m^2; NaN on axes not identified or without a mass.
        axes: The axes the file lists.
    """

    d_intrinsic: FloatArray
    m: FloatArray
    axes: tuple[str, ...]


def six_numbers(
    value: Any, *, name: str, path: str | Path | None = None, allow_inf: bool = False
) -> tuple[float, ...]:
    """``value`` as six finite floats in axis order (a list, or a mapping axis -> number)."""
    if isinstance(value, Mapping):
        unknown = [str(k) for k in value if k not in AXES]
        if unknown:
            raise ConfigError(
                f"{name}: unknown axis", value=",".join(unknown), path=path, hint=_order()
            )
        missing = [a for a in AXES if a not in value]
        if missing:
            raise ConfigError(f"{name}: missing axis", value=",".join(missing), path=path)
        value = [value[a] for a in AXES]
    if not isinstance(value, Sequence) or isinstance(value, (str, bytes)):
        raise ConfigError(f"{name} must be a list of six numbers", value=value, path=path)
    if len(value) != len(AXES):
        raise ConfigError(
            f"{name} needs {len(AXES)} values, got {len(value)}",
            value=",".join(str(v) for v in value),
            path=path,
            hint=_order(),
        )
    return tuple(_number(v, name=name, path=path, allow_inf=allow_inf) for v in value)


def _number(value: Any, *, name: str, path: str | Path | None, allow_inf: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name} must be numbers", value=value, path=path)
    out = float(value)
    if math.isnan(out) or (math.isinf(out) and not allow_inf):
        raise ConfigError(f"{name} must be finite", value=value, path=path)
    return out


def _order() -> str:
    return f"give them in axis order {' '.join(AXES)}"


def _mapping(data: Any, *, what: str, path: str | Path) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{what} must be a mapping", value=kind_of(data), path=path)
    return data


def _no_unknown(keys: Iterable[Any], known: Sequence[str], *, what: str, path: str | Path) -> None:
    unknown = [str(k) for k in keys if k not in known]
    if unknown:
        raise ConfigError(
            f"unknown key in {what}",
            value=",".join(unknown),
            path=path,
            hint=f"known keys: {', '.join(known)}",
        )


# -- limits -----------------------------------------------------------------------------------


def load_limits(path: str | Path) -> Limits:
    """Limits from a YAML file; keys not given keep the paper's values.

    Raises:
        ConfigError: Not a mapping, unknown key, not six numbers, negative, ``l > u``.
    """
    data = load_yaml(path)
    if data is None:
        return Limits()
    data = _mapping(data, what="a limits file", path=path)
    _no_unknown(data, LIMIT_KEYS, what="the limits", path=path)
    values = {
        key: six_numbers(data[key], name=key, path=path, allow_inf=key.startswith("u"))
        for key in LIMIT_KEYS
        if key in data
    }
    try:
        return Limits(**values)
    except ConfigError as err:
        raise ConfigError(err.what, value=err.value, hint=err.hint, path=path) from None


# -- bounds -----------------------------------------------------------------------------------


def bounds_table(
    rows: Sequence[tuple[float, Sequence[float]]], *, path: str | Path | None = None
) -> BoundsTable:
    """A validated :class:`BoundsTable` from ``(t, b)`` rows: b > 0, t strictly increasing."""
    if not rows:
        raise ConfigError("the bounds table is empty", path=path, hint="give at least one row")
    t = np.array([float(r[0]) for r in rows], dtype=np.float64)
    b = np.array([list(r[1]) for r in rows], dtype=np.float64)
    if not np.isfinite(t).all():
        raise ConfigError("bounds row times must be finite", value=t[~np.isfinite(t)][0], path=path)
    bad_order = np.flatnonzero(np.diff(t) <= 0.0)
    if len(bad_order):
        i = int(bad_order[0])
        raise ConfigError(
            "bounds rows out of time order",
            value=f"row {i + 2}: t = {t[i + 1]:g} after t = {t[i]:g}",
            path=path,
            hint="sort the rows by t; each time once",
        )
    bad = np.argwhere(~(b > 0.0))
    if len(bad):
        i, j = (int(v) for v in bad[0])
        raise ConfigError(
            f"bounds must be > 0 (row {i + 1}, axis {AXES[j]})", value=f"{b[i, j]:g}", path=path
        )
    return BoundsTable(t, b)


def load_bounds(path: str | Path) -> BoundsTable:
    """A bounds table from YAML: ``[{t: 0.0, b: [six]}, {t: 38.0, b: [six]}, ...]``, or a
    mapping whose ``bounds`` holds that list (``t`` may be ``t_s``: the ``--truth-json`` of
    ``impplan simulate bound-change`` is one).

    Raises:
        ConfigError: Not a list, unknown key in a row, missing ``t`` or ``b``, not six
            numbers, ``b <= 0``, rows out of time order.
    """
    data = load_yaml(path)
    if isinstance(data, Mapping) and isinstance(data.get("bounds"), list):
        data = data["bounds"]  # a mapping with a bounds list, as the simulator's truth has it
    if not isinstance(data, list):
        raise ConfigError(
            "a bounds file must be a list of {t: seconds, b: [six bounds]} rows",
            value=kind_of(data),
            path=path,
        )
    rows: list[tuple[float, tuple[float, ...]]] = []
    for i, row in enumerate(data, start=1):
        row = _mapping(row, what=f"bounds row {i}", path=path)
        if "t" not in row and "t_s" in row:
            row = {("t" if k == "t_s" else k): v for k, v in row.items()}
        _no_unknown(row, ("t", "b"), what=f"bounds row {i}", path=path)
        for key in ("t", "b"):
            if key not in row:
                raise ConfigError(f"bounds row {i} has no {key!r}", path=path)
        t = _number(row["t"], name=f"t of bounds row {i}", path=path)
        rows.append((t, six_numbers(row["b"], name=f"b of bounds row {i}", path=path)))
    return bounds_table(rows, path=path)


def bounds_from_events(
    events: Iterable[Any], *, path: str | Path | None = None
) -> BoundsTable | None:
    """The bounds table of a log's ``{"event": "bounds", "b": [six]}`` events, or None.

    Args:
        events: Objects with ``.t`` (s) and ``.data`` (parsed JSON dict or None).
        path: The log, for messages.
    """
    rows: list[tuple[float, tuple[float, ...]]] = []
    for event in events:
        data = getattr(event, "data", None)
        if not isinstance(data, Mapping) or data.get("event") != "bounds":
            continue
        if "b" not in data:
            raise ConfigError("a bounds event has no 'b'", value=f"t = {event.t:g} s", path=path)
        b = six_numbers(data["b"], name=f"b of the bounds event at t = {event.t:g} s", path=path)
        if rows and float(event.t) <= rows[-1][0]:
            rows[-1] = (rows[-1][0], b)  # two events at one time: the later wins
            continue
        rows.append((float(event.t), b))
    return bounds_table(rows, path=path) if rows else None


# -- errors and identification -------------------------------------------------------------


def load_errors(path: str | Path) -> tuple[FloatArray, FloatArray]:
    """``(x0_max, xdot0_max)`` from an ``impplan errors --json`` file.

    Raises:
        ConfigError: Missing keys, not six numbers, negative values.
    """
    x0, xd, _ = load_errors_file(path)
    return x0, xd


def load_errors_file(
    source: str | Path | Mapping[str, Any],
) -> tuple[FloatArray, FloatArray, dict[str, Any]]:
    """``(x0_max, xdot0_max, about)`` of an ``impplan errors --json`` file, or of that JSON
    in memory (``ErrorsResult.to_json()``). ``about`` says how they were taken, from the keys
    the file has: ``log``, ``frame``, ``percentile``, ``window``, and ``warnings`` (those
    that command gave, e.g. a window too short; empty in files without the key).

    Raises:
        ConfigError: As :func:`load_errors`.
    """
    path: str | Path = "<errors result>" if isinstance(source, Mapping) else source
    loaded = source if isinstance(source, Mapping) else load_json(source)
    data = _mapping(loaded, what="an errors file", path=path)
    out = []
    for key in ("x0_max", "xdot0_max"):
        if key not in data:
            raise ConfigError(
                f"no {key!r} in the errors file",
                path=path,
                hint="give the JSON written by `impplan errors LOG --json`",
            )
        values = np.array(six_numbers(data[key], name=key, path=path))
        if (values < 0).any():
            raise ConfigError(f"{key} must be >= 0", value=f"{values.min():g}", path=path)
        out.append(values)
    warnings = data.get("warnings", [])
    if not isinstance(warnings, list):
        raise ConfigError("'warnings' must be a list", path=path)
    signals = data.get("signals")
    about = {
        "log": data.get("log"),
        "frame": signals.get("frame") if isinstance(signals, Mapping) else None,
        "percentile": data.get("percentile"),
        "window": data.get("window"),
    }
    about = {k: v for k, v in about.items() if v is not None}
    about["warnings"] = [str(w) for w in warnings]
    return out[0], out[1], about


def load_identified(source: str | Path | Mapping[str, Any]) -> Identified:
    """Intrinsic damping and mass from an ``impplan identify --json`` file, or from that JSON
    in memory (``IdentifyResult.to_json()``).

    Raises:
        ConfigError: No ``axes`` mapping, an unknown axis, an axis without ``d_intrinsic``,
            non-numbers, ``d_intrinsic < 0`` or ``m <= 0``.
    """
    path: str | Path = "<identify result>" if isinstance(source, Mapping) else source
    loaded = source if isinstance(source, Mapping) else load_json(source)
    data = _mapping(loaded, what="an identification file", path=path)
    if "axes" not in data:
        raise ConfigError(
            "no 'axes' in the identification file",
            path=path,
            hint="give the JSON written by `impplan identify ... --json`",
        )
    axes = _mapping(data["axes"], what="'axes'", path=path)
    _no_unknown(axes, AXES, what="'axes'", path=path)
    d_int = np.zeros(len(AXES))
    m = np.full(len(AXES), np.nan)
    for axis, entry in axes.items():
        entry = _mapping(entry, what=f"axis {axis}", path=path)
        j = AXES.index(axis)
        if "d_intrinsic" not in entry:
            raise ConfigError(f"axis {axis} has no 'd_intrinsic'", path=path)
        d_int[j] = _number(entry["d_intrinsic"], name=f"d_intrinsic of {axis}", path=path)
        if d_int[j] < 0.0:
            raise ConfigError(
                f"d_intrinsic of {axis} must be >= 0",
                value=f"{d_int[j]:g}",
                path=path,
                hint="a negative identified damping is not physical; check the identification",
            )
        if entry.get("m") is not None:
            m[j] = _number(entry["m"], name=f"m of {axis}", path=path)
            if m[j] <= 0.0:
                raise ConfigError(f"m of {axis} must be > 0", value=f"{m[j]:g}", path=path)
    return Identified(d_int, m, tuple(str(a) for a in axes))


# -- inertia matrix ---------------------------------------------------------------------------


def load_inertia_matrix(path: str | Path) -> FloatArray:
    """The 6x6 task-space inertia from a YAML or JSON file: a nested list, rows and columns in
    axis order x y z roll pitch yaw (kg, kg m, kg m^2).

    Raises:
        ConfigError: Not a 6x6 list of finite numbers, not symmetric, not positive definite.
    """
    from impplan_cli.core.coupled.matrices import check_matrix

    data = load_json(path) if Path(path).suffix.lower() == ".json" else load_yaml(path)
    n = len(AXES)
    shape_hint = f"a {n}x{n} nested list, rows and columns in axis order {' '.join(AXES)}"
    if not isinstance(data, list) or len(data) != n:
        size = f"{len(data)} rows" if isinstance(data, list) else kind_of(data)
        raise ConfigError(
            f"the inertia matrix must be {n}x{n}", value=size, path=path, hint=shape_hint
        )
    rows = []
    for i, row in enumerate(data):
        if not isinstance(row, list) or len(row) != n:
            size = f"{len(row)} values" if isinstance(row, list) else kind_of(row)
            raise ConfigError(
                f"row {AXES[i]} of the inertia matrix must have {n} values",
                value=size,
                path=path,
                hint=shape_hint,
            )
        rows.append(
            [_number(v, name=f"row {AXES[i]} of the inertia matrix", path=path) for v in row]
        )
    matrix = np.array(rows, dtype=np.float64)
    lo, hi = PLANNED_RANGE["m"]
    diagonal = np.diagonal(matrix)
    tiny = (diagonal > 0.0) & (diagonal < lo)  # <= 0 is not positive definite, said below
    if np.abs(matrix).max() > hi or tiny.any():
        if np.abs(matrix).max() > hi:
            i, j = (int(v) for v in np.unravel_index(int(np.argmax(np.abs(matrix))), matrix.shape))
        else:
            i = j = int(np.flatnonzero(tiny)[0])
        raise ConfigError(
            f"entry [{AXES[i]}, {AXES[j]}] of the inertia matrix is outside the range a plan takes",
            value=f"{matrix[i, j]:g}",
            path=path,
            hint=f"give diagonal entries {lo:g} .. {hi:g} in kg, kg m, kg m^2 (is it in kg?)",
        )
    try:
        return check_matrix(matrix, "the inertia matrix")
    except ConfigError as err:
        raise ConfigError(err.what, value=err.value, hint=err.hint, path=path) from None
