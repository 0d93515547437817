"""The inertia a plan is made for, and the time grid it sets: constant (per axis or a 6x6
matrix) or a log's inertia signal (the diagonal, or the full matrix with a profile's
``layout: full`` or ``upper``) resampled at ``ts``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from impplan_cli.api.plan.options import FloatArray, LogOptions, PerAxis, load_log, six, warn
from impplan_cli.core.planning.planner import check_positive
from impplan_cli.errors import ConfigError, SignalError
from impplan_cli.naming import AXES
from impplan_cli.signals.series import ProgressCallback

BYTES_PER_SAMPLE = 1024
"""Memory a schedule takes per sample while it is planned (its arrays and their
intermediates), bytes: an estimate on the safe side."""
MAX_PLAN_BYTES = 4 << 30
"""The most memory a plan may take (bytes): a longer schedule is refused before any is used."""


class Inertia(NamedTuple):
    """The inertia on the plan's grid.

    Attributes:
        t: The grid, s (one sample for a constant plan of no length).
        m: (N, 6) or (1, 6) per-axis inertia (the diagonal), kg / kg m^2.
        t0_ns: The inertia log's start, ns, or None without a log.
        events: The inertia log's events (bounds tables among them).
        matrix: The task-space inertia of a coupled plan, (N, 6, 6) over a log or (6, 6)
            constant, kg, kg m, kg m^2; else None.
    """

    t: FloatArray
    m: FloatArray
    t0_ns: int | None
    events: tuple[Any, ...]
    matrix: FloatArray | None


def samples(duration: float, ts: float) -> int:
    """Samples from 0 to ``duration`` inclusive at ``ts``.

    Raises:
        ConfigError: More samples than :data:`MAX_PLAN_BYTES` holds, with the size needed.
    """
    steps = duration / ts + 1e-9
    most = MAX_PLAN_BYTES // BYTES_PER_SAMPLE
    if not steps < most:
        need = (steps + 1) * BYTES_PER_SAMPLE
        size = next(
            f"{need / 2**p:.3g} {unit}"
            for p, unit in ((50, "PiB"), (40, "TiB"), (30, "GiB"), (0, "B"))
            if need >= 2**p or p == 0
        )
        raise ConfigError(
            "the schedule would be too long to plan in memory",
            value=f"{duration:g} s at ts = {ts:g} s: {steps:.3g} samples, about {size}",
            hint=f"plan at most {most:,} samples ({(most - 1) * ts:g} s at this ts): shorten "
            "--duration or raise --ts",
        )
    return math.floor(steps) + 1


def _grid(n: int, ts: float, start: float = 0.0) -> FloatArray:
    return start + ts * np.arange(n, dtype=np.float64)


def _duration_samples(duration: float, ts: float, inputs: dict[str, Any]) -> int:
    """Samples over ``--duration``, with a warning when it is not a whole number of steps
    (the grid stops short of it)."""
    n = samples(duration, ts)
    inputs["duration"] = duration
    end = (n - 1) * ts
    if duration - end > 1e-9 * max(duration, 1.0):
        warn(
            inputs,
            f"--duration {duration:g} s is not a multiple of ts = {ts:g} s: the schedule has "
            f"{n} sample(s) and ends at {end:g} s",
        )
    return n


def inertia_matrix(
    value: ArrayLike | str | Path | None,
    inertia_log: str | Path | None,
    inertia: PerAxis | None,
    inputs: dict[str, Any],
) -> FloatArray | None:
    """The checked constant 6x6 inertia of a coupled plan (a file or values), or None."""
    if value is None:
        return None
    others = [
        n for n, v in (("--inertia-log", inertia_log), ("--inertia", inertia)) if v is not None
    ]
    if others:
        raise ConfigError("give the inertia once", value=f"--inertia-matrix and {others[0]}")
    if isinstance(value, (str, Path)):
        from impplan_cli.files.plan_inputs import load_inertia_matrix

        lam = load_inertia_matrix(value)
        inputs["inertia_matrix"] = {"matrix_file": str(value)}
    else:
        from impplan_cli.core.coupled.matrices import check_matrix

        lam = check_matrix(value, "the inertia matrix")
        inputs["inertia_matrix"] = {}
    inputs["inertia_matrix"]["matrix"] = lam.tolist()
    return lam


def constant_inertia(
    m: FloatArray,
    matrix: FloatArray | None,
    ts: float,
    duration: float | None,
    bounds: str | Path | None,
    inputs: dict[str, Any],
) -> Inertia:
    """A constant inertia ``m`` (the diagonal of ``matrix`` if given) on the grid of
    ``duration``, or on one sample without one."""
    m = check_positive(m, "m")
    inputs["inertia"] = {**inputs.pop("inertia_matrix", {}), "constant": m.tolist()}
    if duration is None:
        if bounds is not None:
            raise ConfigError(
                "nothing sets the schedule's length",
                hint="with a constant --inertia and a bounds table, give --duration S",
            )
        return Inertia(np.zeros(1), m[None, :], None, (), matrix)
    n = _duration_samples(duration, ts, inputs)
    return Inertia(_grid(n, ts), m[None, :], None, (), matrix)  # one row: constant over the grid


def read_inertia(
    inertia_log: str | Path | None,
    inertia: PerAxis | None,
    matrix: FloatArray | None,
    ts: float,
    duration: float | None,
    bounds: str | Path | None,
    opts: LogOptions,
    progress: ProgressCallback | None,
    inputs: dict[str, Any],
) -> Inertia:
    """The inertia on the plan's grid, from the one source given: a constant ``matrix``
    (:func:`inertia_matrix`), constant values, or an inertia log."""
    if inertia_log is not None and inertia is not None:
        raise ConfigError("give the inertia once", value="--inertia-log and --inertia")
    if matrix is not None:
        return constant_inertia(np.diagonal(matrix).copy(), matrix, ts, duration, bounds, inputs)
    if inertia_log is None:
        if inertia is None:
            raise ConfigError(
                "no inertia given", hint="give --inertia-log LOG or --inertia m_x,...,m_yaw"
            )
        return constant_inertia(six(inertia, "inertia"), None, ts, duration, bounds, inputs)

    # its events are read for bounds events only: a shared profile's events entry may name a
    # topic this log lacks (a walking log, where only identification logs record events)
    data = load_log(inertia_log, opts, progress, inputs=inputs, optional=("events",))
    series = data.inertia
    if series is None or len(series.t) == 0:
        raise SignalError(
            "the log has no inertia signal",
            path=inertia_log,
            hint="give the inertia topic with --signal inertia=TOPIC, or --inertia values",
        )
    values = np.asarray(series.values, dtype=np.float64)
    layout = (data.source.get("inertia") or {}).get("layout")
    if layout in ("full", "upper"):
        rows = _matrices(values, layout, inertia_log)
    else:
        if values.ndim != 2 or values.shape[1] != len(AXES):
            raise SignalError(
                f"the inertia signal needs {len(AXES)} values per message",
                value=f"{values.shape[-1]} values",
                path=inertia_log,
                hint="it is the diagonal in axis order x y z roll pitch yaw",
            )
        if not (np.isfinite(values).all() and (values > 0).all()):
            raise SignalError("the inertia signal has values <= 0 or not finite", path=inertia_log)
        rows = values
    t = _log_grid(series.t, ts, duration, inertia_log, inputs)
    if len(series.t) == 1:
        on_grid = np.broadcast_to(rows[0], (len(t), *rows.shape[1:]))
    else:  # entry by entry: a convex combination of two SPD matrices is one too
        flat = rows.reshape(len(rows), -1)
        cols = [np.interp(t, series.t, flat[:, j]) for j in range(flat.shape[1])]
        on_grid = np.stack(cols, axis=1).reshape(len(t), *rows.shape[1:])
    inputs["inertia"] = {
        "log": str(inertia_log),
        "source": data.source.get("inertia"),
        "messages": len(series.t),
    }
    if rows.ndim == 3:
        m = np.ascontiguousarray(np.diagonal(on_grid, axis1=1, axis2=2))
        return Inertia(t, m, int(data.t0_ns), tuple(data.events), on_grid)
    return Inertia(t, on_grid, int(data.t0_ns), tuple(data.events), None)


def _log_grid(
    t_log: FloatArray,
    ts: float,
    duration: float | None,
    inertia_log: str | Path,
    inputs: dict[str, Any],
) -> FloatArray:
    """The grid over an inertia log's span at ``ts`` (shortened to ``duration``)."""
    t_first, t_last = float(t_log[0]), float(t_log[-1])
    span = t_last - t_first
    n = samples(span, ts)
    if duration is not None:
        if duration > span * (1 + 1e-9) + 1e-9:
            raise ConfigError(
                "the schedule would be longer than the inertia log",
                value=f"--duration {duration:g} s > {span:.6g} s",
                path=inertia_log,
                hint="shorten --duration or give a longer log",
            )
        n = _duration_samples(duration, ts, inputs)
    return _grid(n, ts, t_first)


def _matrices(values: FloatArray, layout: str, inertia_log: str | Path) -> FloatArray:
    """(M, 6, 6) matrices of an inertia signal in the ``full`` or ``upper`` layout, each
    checked symmetric positive definite (named by message, counted from 1)."""
    from impplan_cli.core.coupled.matrices import check_stack
    from impplan_cli.signals.inertia import LAYOUT_WIDTHS, inertia_matrices

    width = LAYOUT_WIDTHS[layout]
    if values.ndim != 2 or values.shape[1] != width:
        raise SignalError(
            f"the inertia signal ({layout} layout) needs {width} values per message",
            value=f"{values.shape[-1]} values",
            path=inertia_log,
            hint="full: the 6x6 matrix row-major; upper: its upper triangle row-major",
        )
    try:
        matrices = inertia_matrices(values, layout)
        rows = np.arange(1, len(matrices) + 1)
        return check_stack(matrices, "the inertia signal's matrix", rows=rows)
    except ConfigError as err:
        raise SignalError(
            err.what, value=str(err.value).replace("sample", "message"), path=inertia_log
        ) from None
