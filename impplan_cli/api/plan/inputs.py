"""The inputs of a plan besides the inertia: the disturbance box, the limits, the intrinsic
damping, the bounds and a constant inertia rate, each from a file, a log or values, each
recorded in the schedule's ``inputs`` (JSON-ready).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from impplan_cli.api.plan.options import (
    FloatArray,
    LogOptions,
    PerAxis,
    is_log,
    json_of,
    load_log,
    note_recovered,
    six,
    warn,
)
from impplan_cli.core.planning.planner import Limits, check_positive
from impplan_cli.core.planning.schedule import BoundsTable
from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES
from impplan_cli.signals.series import ProgressCallback

if TYPE_CHECKING:
    from impplan_cli.api.errors import ErrorsResult
    from impplan_cli.api.identify import IdentifyResult


def _per_axis(values: FloatArray) -> dict[str, float]:
    return dict(zip(AXES, values.tolist(), strict=True))


def disturbance(
    errors: str | Path | Mapping[str, Any] | ErrorsResult | None,
    walk_log: str | Path | None,
    x0_max: PerAxis | None,
    xdot0_max: PerAxis | None,
    opts: LogOptions,
    progress: ProgressCallback | None,
    inputs: dict[str, Any],
) -> tuple[FloatArray, FloatArray]:
    """``(x0_max, xdot0_max)``, m (rad) and m/s (rad/s), from the one source given."""
    given = [name for name, v in (("--errors", errors), ("--walk-log", walk_log)) if v is not None]
    if x0_max is not None or xdot0_max is not None:
        given.append("--x0-max/--xdot0-max")
    if len(given) > 1:
        raise ConfigError(
            "give the disturbances once", value=" and ".join(given), hint="use one source"
        )
    if not given:
        raise ConfigError(
            "no disturbances given",
            hint="give --errors ERRORS.json, --walk-log LOG or --x0-max and --xdot0-max",
        )
    if errors is not None:
        from impplan_cli.files.plan_inputs import load_errors_file

        if isinstance(errors, (str, Path)) and is_log(errors):
            raise ConfigError(
                "--errors takes the JSON that `impplan errors` writes, not a log",
                path=errors,
                hint="give the walking log with --walk-log, or write its errors with "
                "`impplan errors LOG -o errors.json`",
            )

        x0, xd, about = load_errors_file(json_of(errors, "errors"))
        # In memory, the result's own log names where the errors come from.
        from_file = {"errors": str(errors)} if isinstance(errors, (str, Path)) else {}
        inputs["disturbance"] = {**from_file, **about}
    elif walk_log is not None:
        from impplan_cli.api.errors import compute_errors

        result = compute_errors(
            walk_log,
            profile=opts.profile,
            overrides=opts.overrides,
            distro=opts.distro,
            msg_dirs=opts.msg_dirs,
            progress=progress,
            strict=opts.strict,
        )
        note_recovered(result.data.path, result.data.recovered, inputs, warn=False)
        x0, xd = np.asarray(result.x0_max, float), np.asarray(result.xdot0_max, float)
        inputs["disturbance"] = {
            "walk_log": str(walk_log),
            "frame": "world",
            "window": list(result.window),
            "warnings": result.warnings,
        }
    else:
        if x0_max is None or xdot0_max is None:
            raise ConfigError("give both --x0-max and --xdot0-max")
        x0, xd = six(x0_max, "x0_max"), six(xdot0_max, "xdot0_max")
        inputs["disturbance"] = {"values": True}
    check_positive(x0, "x0_max", strict=False)
    check_positive(xd, "xdot0_max", strict=False)
    inputs["x0_max"] = _per_axis(x0)
    inputs["xdot0_max"] = _per_axis(xd)
    return x0, xd


def limits_of(limits: Limits | str | Path | None, inputs: dict[str, Any]) -> Limits:
    """The limits: the paper's, given, or from a limits YAML."""
    if limits is None:
        out = Limits()
        source = "paper"
    elif isinstance(limits, Limits):
        out = limits
        source = "given"
    else:
        from impplan_cli.files.plan_inputs import load_limits

        out = load_limits(limits)
        source = str(limits)
    inputs["limits"] = {"source": source, **out.to_json()}
    return out


def intrinsic(
    identified: str | Path | Mapping[str, Any] | IdentifyResult | None,
    d_intrinsic: PerAxis | None,
    inputs: dict[str, Any],
) -> FloatArray | None:
    """The intrinsic damping to subtract, N s/m (N m s/rad), from an identification or
    values; None without either. An axis the identification lacks gets 0, with a warning."""
    if identified is not None and d_intrinsic is not None:
        raise ConfigError("give the identification or d_intrinsic, not both")
    if identified is None:
        if d_intrinsic is None:
            return None
        d_int = six(d_intrinsic, "d_intrinsic")
        check_positive(d_int, "d_intrinsic", strict=False)
        inputs["identified"] = {"d_intrinsic": _per_axis(d_int)}
        return d_int
    from impplan_cli.files.plan_inputs import load_identified

    source = json_of(identified, "identified")
    ident = load_identified(source)
    if isinstance(source, Mapping):  # in memory: the identification's own logs
        logs = [s.get("log") for s in source.get("source", []) if isinstance(s, Mapping)]
        where: dict[str, Any] = {"logs": [str(log) for log in logs if log is not None]}
        name = "the identification"
    else:
        where = {"file": str(identified)}
        name = str(identified)
    inputs["identified"] = {**where, "d_intrinsic": _per_axis(ident.d_intrinsic)}
    warn(
        inputs,
        *(
            f"{name} has no {axis} axis: the plan uses d_intrinsic = 0 there (the planned "
            f"damping on {axis} is not reduced by any intrinsic damping)"
            for axis in AXES
            if axis not in ident.axes
        ),
    )
    return ident.d_intrinsic


def mdot_of(
    mdot: PerAxis | None,
    mdot_window_s: float,
    estimated: bool,
    inputs: dict[str, Any],
) -> FloatArray | None:
    """A constant worst-case inertia rate (one value for every axis or six), kg/s; None to
    estimate it from the inertia series (``estimated``: there is one)."""
    if mdot is None:
        if estimated:
            inputs["mdot"] = {"estimated": {"window_s": mdot_window_s}}
        return None
    if not isinstance(mdot, Mapping) and np.size(mdot) == 1:  # one value for every axis
        try:
            mdot = [float(np.ravel(mdot)[0])] * len(AXES)
        except (TypeError, ValueError):
            raise ConfigError("mdot must be one or six numbers", value=repr(mdot)) from None
    out = six(mdot, "mdot")
    inputs["mdot"] = {"constant": out.tolist()}
    return out


def bounds_on(
    bounds: str | Path | None,
    b: PerAxis | None,
    t: FloatArray,
    t0_ns: int | None,
    log_events: tuple[Any, ...],
    inertia_log: str | Path | None,
    opts: LogOptions,
    progress: ProgressCallback | None,
    inputs: dict[str, Any],
) -> FloatArray:
    """(N, 6) or (6,) bounds on the grid ``t``, m / rad: constant, a bounds table, a log's
    bounds events, or (with neither) the inertia log's."""
    from impplan_cli.files.plan_inputs import bounds_from_events, load_bounds

    if bounds is not None and b is not None:
        raise ConfigError("give the bounds once", value="--bounds and --b")
    if b is not None:
        values = check_positive(six(b, "b"), "b")
        inputs["bounds"] = {"constant": values.tolist()}
        return values
    table: BoundsTable | None
    if bounds is None:
        table = bounds_from_events(log_events, path=inertia_log)
        if table is None:
            raise ConfigError(
                "no bounds given",
                hint="give --b b_x,...,b_yaw or --bounds FILE (a table, or a log with "
                "bounds events)",
            )
        inputs["bounds"] = {"events": str(inertia_log), "table": table.to_json()}
    elif is_log(bounds):
        data = load_log(bounds, opts, progress, keys=("events",), inputs=inputs)
        table = bounds_from_events(data.events, path=bounds)
        if table is None:
            raise ConfigError(
                "the log has no bounds events",
                path=bounds,
                hint='bounds events are {"event": "bounds", "b": [six]} on the events topic',
            )
        if t0_ns is not None and data.t0_ns != t0_ns:  # onto the inertia log's clock
            table = BoundsTable(table.t + (data.t0_ns - t0_ns) / 1e9, table.b)
        inputs["bounds"] = {"events": str(bounds), "table": table.to_json()}
    else:
        table = load_bounds(bounds)
        inputs["bounds"] = {"file": str(bounds), "table": table.to_json()}
    if len(t) == 1 and len(table.t) > 1:
        raise ConfigError(
            "nothing sets the schedule's length",
            hint="with a constant --inertia and a bounds table, give --duration S",
        )
    if table.t[0] > t[-1]:  # before its first row a table's first row holds
        warn(
            inputs,
            f"the bounds table starts after the schedule's end (t = {table.t[0]:g} s > "
            f"{t[-1]:g} s): its first row's b holds throughout"
            + (f", its {len(table.t) - 1} other row(s) are not used" if len(table.t) > 1 else ""),
        )
    elif (late := table.t[table.t > t[-1]]).size:
        warn(
            inputs,
            f"{late.size} row(s) of the bounds table start after the schedule's end "
            f"(t = {late[0]:g} s > {t[-1]:g} s) and are not used",
        )
    return table.at(t)


def warn_implausible(m: FloatArray, b: FloatArray, x0: FloatArray, inputs: dict[str, Any]) -> None:
    """Warn (in ``inputs["warnings"]``) about values whose unit looks mistaken."""
    from impplan_cli.core.planning.plausible import errors_beyond_bounds, implausible

    found = implausible("b", b) + implausible("m", m) + errors_beyond_bounds(x0, b)
    if found:
        warn(inputs, *found)
