"""Read gain schedules back from JSON, CSV, NPZ and MCAP (the layouts are in
:mod:`impplan_cli.files.schedule_write`), checking every field: a schedule may be written by hand.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.planning.schedule import LIMIT_CODES, LIMIT_NAMES, Schedule
from impplan_cli.errors import ConfigError, InputError
from impplan_cli.files.schedule_format import OPTIONAL, REQUIRED
from impplan_cli.files.textfile import load_json, parse_json, read_text
from impplan_cli.naming import AXES
from impplan_cli.outputs import note_input

FloatArray = NDArray[np.float64]

READABLE = ("json", "csv", "npz", "mcap")
TOP_KEYS = (
    "ts",
    "t",
    "axes",
    "constraint",
    "zeta",
    "d_intrinsic",
    "inputs",
    "units",
    "format",
    "matrices",
)
MATRIX_NAMES = ("K", "D", "Lambda")
"""The 6x6 series of a coupled schedule."""


def _npz_arrays(path: Path) -> dict[str, NDArray[Any]]:
    """The arrays of an ``.npz``; large uncompressed ones are mapped read-only from the file.

    A mapped array is read from the page cache as it is used, without a copy (an hour's
    schedule is ~0.4 GB). Small, compressed (``savez_compressed``) or unusual members are
    read as numpy reads them; no member may hold Python objects.
    """
    import zipfile

    from numpy.lib import format as npy

    note_input(path)
    out: dict[str, NDArray[Any]] = {}
    with (
        np.load(path, allow_pickle=False) as whole,
        zipfile.ZipFile(path) as archive,
        open(path, "rb") as raw,
    ):
        for info in archive.infolist():
            name = info.filename.removesuffix(".npy")
            if info.compress_type != zipfile.ZIP_STORED or info.file_size < _MAP_BYTES:
                out[name] = whole[name]
                continue
            raw.seek(info.header_offset)
            local = raw.read(30)  # the member's local header; its name and extra field follow
            if local[:4] != b"PK\x03\x04":
                raise ValueError(f"bad zip member {info.filename}")
            skip = int.from_bytes(local[26:28], "little") + int.from_bytes(local[28:30], "little")
            raw.seek(info.header_offset + 30 + skip)
            version = npy.read_magic(raw)
            if version not in ((1, 0), (2, 0)):
                out[name] = whole[name]
                continue
            header = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
            shape, fortran, dtype = header(raw)
            if dtype.hasobject:
                raise ValueError(f"{name} holds Python objects, which are not read")
            out[name] = np.memmap(
                path,
                dtype=dtype,
                mode="r",
                offset=raw.tell(),
                shape=shape,
                order="F" if fortran else "C",
            )
    return out


_MAP_BYTES = 1 << 20
"""Members of an ``.npz`` at least this large are mapped, not read."""


_NPZ_KINDS = {"limit": "i", "feasible": "b"}
"""The dtype kind of the series that are not floating point."""


def _from_npz(path: str | Path) -> Schedule:
    import zipfile

    if not Path(path).is_file():
        raise InputError("no such file", path=path, hint="check the path")
    if not zipfile.is_zipfile(path):
        raise ConfigError(
            "not a schedule .npz (not a zip archive)",
            path=path,
            hint="write it with `impplan plan -o NAME.npz`",
        )
    try:
        contents = _npz_arrays(Path(path))
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ConfigError(
            f"not a schedule .npz ({exc})".replace("\n", " "),
            path=path,
            hint="write it with `impplan plan -o NAME.npz`",
        ) from None
    known = sorted({"t", "meta", *REQUIRED, *OPTIONAL, *(f"matrices_{m}" for m in MATRIX_NAMES)})
    _refuse_unknown(
        sorted(contents), known, "unknown array in the schedule", path, f"known: {', '.join(known)}"
    )
    for key in ("meta", "t", *REQUIRED):
        if key not in contents:
            raise ConfigError(f"the schedule has no {key!r}", path=path)
    try:
        meta = parse_json(str(contents["meta"][()]), path=path)
    except (ConfigError, IndexError):
        meta = None
    if not isinstance(meta, Mapping):
        raise ConfigError("the schedule's 'meta' must be a JSON object", path=path)
    check_format(meta.get("format"), path)
    if list(meta.get("axes") or AXES) != list(AXES):
        raise ConfigError("the schedule's axes must be " + " ".join(AXES), path=path)
    if list(meta.get("limit_names") or LIMIT_NAMES) != list(LIMIT_NAMES):
        raise ConfigError("the schedule's limit names are not impplan's", path=path)
    t = contents["t"]
    if t.ndim != 1 or t.dtype.kind != "f" or len(t) == 0:
        raise ConfigError("'t' must be a non-empty 1-D float array", path=path)
    check_times(t.astype(np.float64, copy=False), path)
    n = len(t)
    stacked: dict[str, Any] = {}
    for name in (*REQUIRED, *OPTIONAL):
        arr = contents.get(name)
        if arr is None:
            stacked[name] = None
            continue
        kind = _NPZ_KINDS.get(name, "f")
        if arr.ndim != 2 or arr.shape[1] != len(AXES) or arr.shape[0] not in (1, n):
            shapes = "(1, 6)" if n == 1 else f"({n}, 6) or (1, 6)"
            raise ConfigError(f"{name} must be {shapes}", value=f"shape {arr.shape}", path=path)
        if arr.dtype.kind != kind and not (kind == "i" and arr.dtype.kind == "u"):
            raise ConfigError(f"{name} has the wrong type", value=str(arr.dtype), path=path)
        if name == "limit":
            if arr.size and (arr.min() < 0 or arr.max() >= len(LIMIT_NAMES)):
                raise ConfigError("unknown limit code", value=int(arr.max()), path=path)
            arr = arr.astype(np.int8, copy=False)
        elif kind == "f":
            arr = arr.astype(np.float64, copy=False)
        stacked[name] = np.broadcast_to(arr, (n, len(AXES))) if len(arr) == 1 < n else arr
    d_int_arr = d_intrinsic_of(meta.get("d_intrinsic"), path)
    if "ts" not in meta:
        raise ConfigError("the schedule has no 'ts'", path=path)
    return checked(
        ts=_scalar(meta["ts"], "ts", path),
        t=t.astype(np.float64, copy=False),
        stacked=stacked,
        constraint=meta.get("constraint"),
        zeta=_scalar(meta.get("zeta", 1.0), "zeta", path),
        d_intrinsic=d_int_arr,
        inputs=inputs_of(meta.get("inputs"), path),
        path=path,
        matrices=matrices_of(
            {m: contents[f"matrices_{m}"] for m in MATRIX_NAMES if f"matrices_{m}" in contents}
            or None,
            n,
            path,
        ),
    )


def read_schedule(path: str | Path) -> Schedule:
    """A schedule from JSON or CSV, as written by :func:`write_schedule` or by hand.

    Required: ``ts`` (JSON; in CSV a ``# ts:`` comment or evenly spaced ``t``), ``t``
    strictly increasing, and per axis ``m`` > 0, ``b`` > 0, ``d`` and ``k`` >= 0, each with
    one value per ``t`` or one value for all.

    Raises:
        ConfigError: Unknown format or key, a missing field, wrong lengths, bad values.
    """
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in READABLE:
        raise ConfigError(
            "schedules are read from .json, .csv, .npz or .mcap",
            value=Path(path).name,
            path=path,
            hint="write the schedule with `impplan plan -o NAME.json`",
        )
    fmt = suffix
    if fmt == "json":
        return _from_json(load_json(path), path)
    if fmt == "npz":
        return _from_npz(path)
    if fmt == "mcap":
        return _from_mcap(path)
    return _from_csv(read_text(path), path)


def check_format(value: Any, path: str | Path) -> None:
    """A schedule's ``format`` tag, where it has one, is the one this version writes."""
    from impplan_cli.files.schedule_format import FORMAT_TAG

    if value is None or value == FORMAT_TAG:
        return
    newer = isinstance(value, str) and value.startswith("impplan-schedule/")
    raise ConfigError(
        "the schedule's format is not one this impplan reads",
        value=repr(value)[:60],
        path=path,
        hint=f"this version reads {FORMAT_TAG}"
        + ("; a newer impplan wrote it: upgrade, or plan it again" if newer else ""),
    )


def _from_mcap(path: str | Path) -> Schedule:
    from impplan_cli.files.schedule_mcap import read_mcap_series

    series = read_mcap_series(path)
    check_times(series["t"], path)
    stacked: dict[str, Any] = {name: series.get(name) for name in (*REQUIRED, *OPTIONAL)}
    if (codes := stacked["limit"]) is not None:
        if codes.size and (codes.min() < 0 or codes.max() >= len(LIMIT_NAMES)):
            raise ConfigError("unknown limit code", value=int(codes.max()), path=path)
        stacked["limit"] = codes.astype(np.int8)
    return checked(
        ts=_scalar(series["ts"], "ts", path),
        t=series["t"],
        stacked=stacked,
        constraint=series["constraint"],
        zeta=_scalar(series["zeta"], "zeta", path),
        d_intrinsic=d_intrinsic_of(series["d_intrinsic"], path),
        inputs=inputs_of(series["inputs"], path),
        path=path,
        matrices=matrices_of(series.get("matrices"), len(series["t"]), path),
    )


def schedule_from_json(data: Any, path: str | Path) -> Schedule:
    """A schedule from the JSON of a schedule file already parsed (``path`` for messages).

    Raises:
        ConfigError: As :func:`read_schedule`.
    """
    return _from_json(data, path)


def _from_json(data: Any, path: str | Path) -> Schedule:
    if not isinstance(data, Mapping):
        raise ConfigError("a schedule must be a JSON object", path=path)
    _refuse_unknown(
        data, TOP_KEYS, "unknown key in the schedule", path, f"known keys: {', '.join(TOP_KEYS)}"
    )
    for key in ("ts", "t", "axes"):
        if key not in data:
            raise ConfigError(f"the schedule has no {key!r}", path=path)
    check_format(data.get("format"), path)
    t = _float_array(data["t"], "t", path)
    axes = data["axes"]
    if not isinstance(axes, Mapping):
        raise ConfigError("'axes' must be a mapping axis -> series", path=path)
    extra = [k for k in axes if k not in AXES]
    missing = [a for a in AXES if a not in axes]
    if extra or missing:
        raise ConfigError(
            "the schedule's axes must be " + " ".join(AXES),
            value=",".join(f"+{a}" for a in extra) + ",".join(f"-{a}" for a in missing),
            path=path,
        )
    series: dict[str, list[Any]] = {name: [] for name in (*REQUIRED, *OPTIONAL)}
    for axis in AXES:
        entry = axes[axis]
        if not isinstance(entry, Mapping):
            raise ConfigError(f"axis {axis} must be a mapping of series", path=path)
        names = (*REQUIRED, *OPTIONAL)
        _refuse_unknown(
            entry, names, f"unknown series in axis {axis}", path, f"known: {', '.join(names)}"
        )
        for name in (*REQUIRED, *OPTIONAL):
            if name not in entry:
                if name in REQUIRED:
                    raise ConfigError(f"axis {axis} has no {name!r}", path=path)
                series[name].append(None)
                continue
            series[name].append(_axis_series(entry[name], name, axis, len(t), path))
    d_int_arr = d_intrinsic_of(data.get("d_intrinsic"), path)
    return _build(
        matrices=matrices_of(data.get("matrices"), len(t), path),
        ts=_scalar(data["ts"], "ts", path),
        t=t,
        series=series,
        constraint=data.get("constraint"),
        zeta=_scalar(data.get("zeta", 1.0), "zeta", path),
        d_intrinsic=d_int_arr,
        inputs=inputs_of(data.get("inputs"), path),
        path=path,
    )


def _refuse_unknown(
    found: Iterable[str], known: Collection[str], message: str, path: str | Path, hint: str
) -> None:
    """Raise ConfigError naming the entries of ``found`` (in order) that are not ``known``."""
    unknown = [name for name in found if name not in known]
    if unknown:
        raise ConfigError(message, value=",".join(unknown), path=path, hint=hint)


def d_intrinsic_of(value: Any, path: str | Path) -> FloatArray | None:
    """The six intrinsic dampings of a schedule's ``d_intrinsic`` entry, or None without one."""
    if value is None:
        return None
    from impplan_cli.files.plan_inputs import six_numbers

    out = np.array(six_numbers(value, name="d_intrinsic", path=path))
    if (out < 0.0).any():
        j = int(np.argmin(out))
        raise ConfigError(
            f"the schedule's d_intrinsic on {AXES[j]} must be >= 0",
            value=f"{out[j]:g}",
            path=path,
            hint="a negative intrinsic damping is not physical; plan again, or give 0",
        )
    return out


def _axis_series(value: Any, name: str, axis: str, n: int, path: str | Path) -> NDArray[Any]:
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{name} of axis {axis} must be a non-empty list", path=path)
    if len(value) not in (1, n):
        raise ConfigError(
            f"{name} of axis {axis} has {len(value)} values for {n} times",
            path=path,
            hint="give one value per t, or one value for all",
        )
    if name == "limit":
        try:
            names = set(value)
        except TypeError:  # lists or objects in the series
            names = {repr(v) for v in value}
        unknown = sorted(str(v) for v in names if v not in LIMIT_CODES)
        if unknown:
            raise ConfigError(
                f"unknown limit in axis {axis}",
                value=unknown[0],
                path=path,
                hint=f"known: {', '.join(LIMIT_NAMES)}",
            )
        codes = map(LIMIT_CODES.__getitem__, value)
        arr: NDArray[Any] = np.fromiter(codes, dtype=np.int8, count=len(value))
    elif name == "feasible":
        if not all(isinstance(v, bool) for v in value):
            raise ConfigError(f"feasible of axis {axis} must be true or false", path=path)
        arr = np.array(value, dtype=bool)
    else:
        arr = _numbers(value, name, axis, path)
    return np.broadcast_to(arr, (n,)) if len(arr) == 1 else arr


def _numbers(value: list[Any], name: str, axis: str, path: str | Path) -> NDArray[np.float64]:
    """JSON numbers as float64, ``null`` as inf; anything else (true, strings) is an error."""
    try:
        raw = np.array(value)
    except ValueError:  # lists of different lengths
        raise ConfigError(f"{name} of axis {axis} must be numbers", path=path) from None
    if raw.ndim != 1:
        raise ConfigError(
            f"{name} of axis {axis} must be a list of numbers",
            value=f"shape {raw.shape}",
            path=path,
        )
    if raw.dtype.kind in "if":  # numbers only: numpy checked every element
        return raw.astype(np.float64, copy=False)
    if any(isinstance(v, bool) or not isinstance(v, (int, float, type(None))) for v in value):
        raise ConfigError(f"{name} of axis {axis} must be numbers", path=path)
    return np.array([math.inf if v is None else v for v in value], dtype=np.float64)


def _from_csv(text: str, path: str | Path) -> Schedule:
    meta: dict[str, str] = {}
    lines = text.splitlines()
    body_start = 0
    for i, line in enumerate(lines):
        if line.startswith("#"):
            key, _, value = line[1:].partition(":")
            meta[key.strip()] = value.strip()
            body_start = i + 1
        elif line.strip():
            body_start = i
            break
    check_format(meta.get("format"), path)
    body = [line for line in lines[body_start:] if line.strip()]
    if not body:
        raise ConfigError("the CSV schedule has no header row", path=path)
    header = [h.strip() for h in body[0].split(",")]
    rows = [line.split(",") for line in body[1:]]
    if not rows:
        raise ConfigError("the CSV schedule has no rows", path=path)
    for i, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise ConfigError(f"row {i} has {len(row)} cells, the header {len(header)}", path=path)
    known = {"t"} | {f"{f}_{a}" for f in (*REQUIRED, *OPTIONAL) for a in AXES}
    hint = "columns are t and <m|b|d|k|...>_<axis>"
    _refuse_unknown(header, known, "unknown column in the schedule", path, hint)
    cols = {name: [row[j].strip() for row in rows] for j, name in enumerate(header)}
    if "t" not in cols:
        raise ConfigError("the CSV schedule has no 't' column", path=path)
    t = _float_array([_cell(v, "t", path) for v in cols["t"]], "t", path)
    series: dict[str, list[Any]] = {name: [] for name in (*REQUIRED, *OPTIONAL)}
    for field in (*REQUIRED, *OPTIONAL):
        for axis in AXES:
            name = f"{field}_{axis}"
            if name not in cols:
                if field in REQUIRED:
                    raise ConfigError(f"the CSV schedule has no {name!r} column", path=path)
                series[field].append(None)
                continue
            raw = cols[name]
            if field == "limit":
                values: list[Any] = raw
            elif field == "feasible":
                values = [v not in ("0", "false", "False") for v in raw]
            else:
                values = [_cell(v, name, path) for v in raw]
            series[field].append(_axis_series(values, field, axis, len(t), path))
    if "ts" in meta:
        ts = _scalar(_cell(meta["ts"], "ts", path), "ts", path)
    elif len(t) >= 2 and np.allclose(np.diff(t), t[1] - t[0], rtol=1e-6):
        ts = float(t[1] - t[0])
    else:
        raise ConfigError(
            "the CSV schedule gives no ts", path=path, hint="add a line '# ts: 0.0025'"
        )
    d_int = None
    if meta.get("d_intrinsic"):
        d_int = np.array([_cell(v, "d_intrinsic", path) for v in meta["d_intrinsic"].split()])
        if d_int.shape != (len(AXES),):
            raise ConfigError("d_intrinsic needs 6 values", value=meta["d_intrinsic"], path=path)
    constraint = meta.get("constraint")
    inputs: Any = {}
    if meta.get("inputs"):
        try:
            loaded = parse_json(meta["inputs"], path=path)
        except ConfigError:
            raise ConfigError(
                "the CSV schedule's '# inputs:' line is not valid JSON",
                value=meta["inputs"][:60],
                path=path,
            ) from None
        inputs = inputs_of(loaded, path)
    return _build(
        ts=ts,
        t=t,
        series=series,
        constraint=None if constraint in (None, "None") else constraint,
        zeta=_scalar(_cell(meta.get("zeta", "1.0"), "zeta", path), "zeta", path),
        d_intrinsic=d_int,
        inputs=inputs,
        path=path,
    )


def inputs_of(value: Any, path: str | Path) -> dict[str, Any]:
    """A schedule's ``inputs`` (what it was planned from): a JSON object, or none."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(
            "the schedule's inputs must be a JSON object", value=repr(value)[:60], path=path
        )
    return dict(value)


def _cell(text: str, name: str, path: str | Path) -> float:
    try:
        return float(text)
    except ValueError:
        raise ConfigError(f"{name} must be numbers", value=text, path=path) from None


def _scalar(value: Any, name: str, path: str | Path) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name} must be a number", value=value, path=path)
    out = float(value)
    if not (math.isfinite(out) and out > 0.0):
        raise ConfigError(f"{name} must be > 0", value=value, path=path)
    return out


def _float_array(value: Any, name: str, path: str | Path) -> FloatArray:
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{name} must be a non-empty list of numbers", path=path)
    try:
        raw = np.array(value)
    except ValueError:  # lists of different lengths
        raw = np.array([None])
    if raw.ndim != 1 or raw.dtype.kind not in "if":  # nested lists, or not numbers
        raise ConfigError(
            f"{name} must be a list of numbers",
            value=repr(value)[:60],
            path=path,
            hint="one number per sample, e.g. [0.0, 0.0025, 0.005]",
        )
    arr = raw.astype(np.float64, copy=False)
    if name == "t":
        check_times(arr, path)
    elif not np.isfinite(arr).all():
        raise ConfigError(f"{name} must be finite", path=path)
    return arr


def check_times(t: FloatArray, path: str | Path) -> None:
    """Raise unless the times ``t`` are finite and strictly increasing."""
    if not np.isfinite(t).all():
        raise ConfigError("t must be finite", path=path)
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise ConfigError(
            "t must be strictly increasing", value=f"t[{i + 1}] = {t[i + 1]:g}", path=path
        )


def _build(
    *,
    ts: float,
    t: FloatArray,
    series: dict[str, list[Any]],
    constraint: Any,
    zeta: float,
    d_intrinsic: FloatArray | None,
    inputs: dict[str, Any],
    path: str | Path,
    matrices: dict[str, FloatArray] | None = None,
) -> Schedule:
    stacked: dict[str, Any] = {}
    for name, cols in series.items():
        if all(c is None for c in cols):
            stacked[name] = None
        elif any(c is None for c in cols):
            raise ConfigError(f"{name} is given for some axes only", path=path)
        elif all(c.strides == (0,) for c in cols):  # one value per axis: a read-only view
            stacked[name] = np.broadcast_to(np.array([c[0] for c in cols]), (len(t), len(cols)))
        else:
            stacked[name] = np.stack(cols, axis=1)
    return checked(
        ts=ts,
        t=t,
        stacked=stacked,
        constraint=constraint,
        zeta=zeta,
        d_intrinsic=d_intrinsic,
        inputs=inputs,
        path=path,
        matrices=matrices,
    )


def matrices_of(value: Any, n: int, path: str | Path) -> dict[str, FloatArray] | None:
    """A coupled schedule's ``K``, ``D`` and ``Lambda``: each (n, 6, 6) or (1, 6, 6), finite.

    Raises:
        ConfigError: Not a mapping of the three, a wrong shape, a value that is not a number.
    """
    if value is None:
        return None
    if not isinstance(value, Mapping) or sorted(value) != sorted(MATRIX_NAMES):
        raise ConfigError(
            "'matrices' must hold K, D and Lambda",
            value=", ".join(map(str, value))
            if isinstance(value, Mapping)
            else type(value).__name__,
            path=path,
        )
    out: dict[str, FloatArray] = {}
    for name in MATRIX_NAMES:
        try:
            arr = np.array(value[name], dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigError(f"matrices.{name} must be numbers", path=path) from None
        if arr.ndim != 3 or arr.shape[1:] != (len(AXES), len(AXES)) or arr.shape[0] not in (1, n):
            shapes = "(1, 6, 6)" if n == 1 else f"({n}, 6, 6) or (1, 6, 6)"
            raise ConfigError(
                f"matrices.{name} must be {shapes}",
                value=f"shape {arr.shape}",
                path=path,
            )
        if not np.isfinite(arr).all():
            raise ConfigError(f"matrices.{name} must be finite", path=path)
        out[name] = arr
    return out


def checked(
    *,
    ts: float,
    t: FloatArray,
    stacked: dict[str, Any],
    constraint: Any,
    zeta: float,
    d_intrinsic: FloatArray | None,
    inputs: dict[str, Any],
    path: str | Path,
    matrices: dict[str, FloatArray] | None = None,
) -> Schedule:
    for name, strict in (("m", True), ("b", True), ("d", False), ("k", False)):
        arr = stacked[name]
        bad = ~(np.isfinite(arr) & ((arr > 0) if strict else (arr >= 0)))
        if bad.any():
            i, j = (int(v) for v in np.argwhere(bad)[0])
            raise ConfigError(
                f"{name} must be {'> 0' if strict else '>= 0'} (axis {AXES[j]}, sample {i + 1})",
                value=f"{arr[i, j]:g}",
                path=path,
            )
    if constraint is not None and constraint not in ("exact", "linear"):
        raise ConfigError("unknown constraint", value=constraint, path=path)
    return Schedule(
        ts=ts,
        t=t,
        m=stacked["m"],
        b=stacked["b"],
        d=stacked["d"],
        k=stacked["k"],
        d_total=stacked["d_total"],
        mdot=stacked["mdot"],
        limit=stacked["limit"],
        feasible=stacked["feasible"],
        peak=stacked["peak"],
        constraint=constraint,
        zeta=zeta,
        d_intrinsic=d_intrinsic,
        inputs=inputs,
        matrices=matrices,
    )
