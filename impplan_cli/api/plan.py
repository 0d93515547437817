"""``impplan plan`` as a library function: :func:`plan` returns a :class:`PlanResult`.

Inputs come from files or values: the disturbance box from an ``impplan errors`` JSON, a
walking log or values; the inertia from a log's inertia signal (resampled at ``ts``) or
constant; the bounds from a bounds YAML, a log's ``bounds`` events or constant; the
limits from a YAML file or :class:`~impplan_cli.core.planning.planner.Limits`; the intrinsic
damping from an ``impplan identify`` JSON.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.planning.peaks import CONSTRAINTS, Constraint
from impplan_cli.core.planning.planner import Limits, check_positive, d_star_range, plan_schedule
from impplan_cli.core.planning.ratelimit import DEFAULT_MARGIN
from impplan_cli.core.planning.schedule import LIMIT_CODES, LIMIT_NAMES, BoundsTable, Schedule
from impplan_cli.errors import ConfigError, SignalError
from impplan_cli.naming import AXES, per_axis_text, unit
from impplan_cli.report.jsonout import json_object
from impplan_cli.signals.profile import Profile, SignalSpec
from impplan_cli.signals.series import ProgressCallback

if TYPE_CHECKING:
    from impplan_cli.api.errors import ErrorsResult
    from impplan_cli.api.identify import IdentifyResult

FloatArray = NDArray[np.float64]
PerAxis = ArrayLike | Mapping[str, float]
"""Six values in axis order, or a mapping axis -> value (as the JSON outputs key them)."""
LOG_SUFFIXES = (".mcap", ".bag", ".db3")


@dataclass(frozen=True)
class LogOptions:
    """How to read logs: a profile, single-signal overrides, type definitions."""

    profile: Profile | str | Path | None = None
    overrides: Sequence[tuple[str, SignalSpec]] = ()
    distro: str = "humble"
    msg_dirs: Sequence[str | Path] = ()
    strict: bool = False
    """Refuse a log that is not whole instead of reading what is there."""


@dataclass(frozen=True)
class PlanResult:
    """A planned schedule and what it says.

    Attributes:
        schedule: The gains at every sample (with limits, feasibility and peaks).
        d_star: Per constraint (``exact``, ``linear``), per axis ``(min, max)`` of the
            damping before the limits, N s/m / N m s/rad.
        outputs: Files written for this result (filled in by the caller).
        coupled: With the full coupled inertia, how its plan compares with the per-axis one
            (:func:`~impplan_cli.core.coupled.to_schedule.plan_coupled`), else None.
    """

    schedule: Schedule
    d_star: dict[str, tuple[FloatArray, FloatArray]]
    outputs: dict[str, str] = field(default_factory=dict)
    coupled: dict[str, Any] | None = None

    def __repr__(self) -> str:
        s = self.schedule
        span = f"{float(s.t[0]):.3f} .. {float(s.t[-1]):.3f} s" if len(s) > 1 else "constant"
        return (
            f"PlanResult({len(s)} sample(s), {span}, ts = {s.ts:g} s, {s.constraint}; "
            f"d {per_axis_text(s.d.max(axis=0), 'd')} (max); feasible: {self.feasible})"
        )

    @property
    def warnings(self) -> list[str]:
        """What to know before using the schedule: the warnings of the errors it was planned
        from (a short window, repeated stamps), then the plan's own (bounds rows after its
        end, a duration that is not a whole number of steps)."""
        inputs = self.schedule.inputs
        disturbance = inputs.get("disturbance", {})
        infeasible = [] if (text := self.infeasible_warning()) is None else [text]
        return (
            [str(w) for w in disturbance.get("warnings", [])]
            + [str(w) for w in inputs.get("warnings", [])]
            + infeasible
        )

    def infeasible_warning(self) -> str | None:
        """Per axis where b cannot be guaranteed on some samples (the paper's Remark 2): the
        share of samples, the time spans, and what would make it feasible; or None."""
        from impplan_cli.core.planning.spans import false_spans, spans_text

        s = self.schedule
        assert s.feasible is not None
        parts = []
        for j, axis in enumerate(AXES):
            bad = ~s.feasible[:, j]
            if not bad.any():
                continue
            share = 100.0 * np.count_nonzero(bad) / len(s)
            where = spans_text(false_spans(s.t, s.feasible[:, j])) if len(s) > 1 else "always"
            parts.append(f"{axis} on {share:.3g} % of the samples ({where}): {self._remedy(j)}")
        if not parts:
            return None
        return "b cannot be guaranteed within the limits (the paper's Remark 2) on " + "; ".join(
            parts
        )

    def _remedy(self, j: int) -> str:
        """What would make axis ``j`` feasible: the smallest b the limits allow, or the limit
        to raise."""
        s = self.schedule
        assert s.feasible is not None
        axis = AXES[j]
        bad = ~s.feasible[:, j]
        u = unit("b", axis)
        x0 = s.inputs.get("x0_max", {}).get(axis) if isinstance(s.inputs, dict) else None
        b_bad = s.b[bad, j]
        if isinstance(x0, int | float) and np.any(b_bad <= x0):
            return (
                f"b ({b_bad.min():.4g} {u}) is at or below x0_max ({x0:.4g} {u}): raise b above it"
            )
        text = []
        if s.peak is not None:
            peak = s.peak[bad, j]
            finite = peak[np.isfinite(peak)]
            if finite.size:
                text.append(f"b of at least {finite.max():.4g} {u} is guaranteed there")
        if s.limit is not None and s.constraint in self.d_star:
            codes = {LIMIT_NAMES[c] for c in np.unique(s.limit[bad, j])}
            need = float(self.d_star[s.constraint][1][j])  # the most the constraint asks for
            total = "" if s.d_intrinsic is None else " (closed-loop damping)"
            if "u_d" in codes and math.isfinite(need):
                text.append(f"or raise u_d to {need:.4g} {unit('d', axis)}{total}")
            elif others := sorted(codes & {"u_k", "l_k", "l_d"}):
                text.append(f"or relax the {', '.join(others)} limit")
        return ", ".join(text) or "relax b or the limits"

    def axis_summary(self) -> dict[str, dict[str, Any]]:
        """Per axis: ranges of d and k, share of samples at each limit, infeasible samples."""
        s = self.schedule
        assert s.limit is not None
        assert s.feasible is not None
        assert s.peak is not None
        out: dict[str, dict[str, Any]] = {}
        n = len(s)
        for j, axis in enumerate(AXES):
            codes = np.bincount(s.limit[:, j].astype(np.intp), minlength=len(LIMIT_NAMES))
            entry: dict[str, Any] = {
                "d": [float(s.d[:, j].min()), float(s.d[:, j].max())],
                "k": [float(s.k[:, j].min()), float(s.k[:, j].max())],
                "d_star": {
                    name: [float(lo[j]), float(hi[j])] for name, (lo, hi) in self.d_star.items()
                },
                "at_limit": float(1.0 - codes[LIMIT_CODES["none"]] / n),
                "limits": {
                    name: float(codes[i] / n) for i, name in enumerate(LIMIT_NAMES) if codes[i]
                },
                "infeasible": int(n - np.count_nonzero(s.feasible[:, j])),
                "peak_max": float(s.peak[:, j].max()),
                "peak_over_b_max": float((s.peak[:, j] / s.b[:, j]).max()),
            }
            if s.d_total is not None:
                entry["d_total"] = [float(s.d_total[:, j].min()), float(s.d_total[:, j].max())]
            out[axis] = entry
        return out

    @property
    def feasible(self) -> bool:
        """Whether every sample of every axis is guaranteed within its bound and limits."""
        return bool(self.schedule.feasible is not None and self.schedule.feasible.all())

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``impplan plan --json``: the summary, inputs and outputs (no series)."""
        s = self.schedule
        return json_object(
            {
                "constraint": s.constraint,
                "zeta": s.zeta,
                "ts": s.ts,
                "samples": len(s),
                "t": [float(s.t[0]), float(s.t[-1])],
                "constant": s.is_constant(),
                "feasible": self.feasible,
                "axes": self.axis_summary(),
                "inputs": s.inputs,
                "warnings": self.warnings,
                "outputs": dict(self.outputs),
                **({} if self.coupled is None else {"coupled": self.coupled}),
            }
        )

    def write(self, path: str | Path, *, force: bool = False) -> Path:
        """Write the schedule as JSON, CSV or MCAP (from the suffix)."""
        from impplan_cli.files.schedule_write import write_schedule

        written = write_schedule(self.schedule, path, force=force)
        self.outputs["schedule"] = str(written)
        return written


def plan(
    *,
    errors: str | Path | Mapping[str, Any] | ErrorsResult | None = None,
    walk_log: str | Path | None = None,
    x0_max: PerAxis | None = None,
    xdot0_max: PerAxis | None = None,
    inertia_log: str | Path | None = None,
    inertia: PerAxis | None = None,
    inertia_matrix: ArrayLike | str | Path | None = None,
    bounds: str | Path | None = None,
    b: PerAxis | None = None,
    limits: Limits | str | Path | None = None,
    identified: str | Path | Mapping[str, Any] | IdentifyResult | None = None,
    d_intrinsic: PerAxis | None = None,
    ts: float = 0.0025,
    duration: float | None = None,
    constraint: Constraint = "exact",
    zeta: float = 1.0,
    mdot: PerAxis | None = None,
    mdot_window_s: float = 0.1,
    margin: float = DEFAULT_MARGIN,
    log_options: LogOptions | None = None,
    progress: ProgressCallback | None = None,
) -> PlanResult:
    """Plan a gain schedule.

    Args:
        errors: An ``impplan errors --json`` file giving ``x0_max`` and ``xdot0_max``, or
            the :class:`~impplan_cli.api.errors.ErrorsResult` itself.
        walk_log: A walking log to compute them from instead.
        x0_max, xdot0_max: Or the six values directly, m (rad) and m/s (rad/s). Per-axis
            values here (also ``inertia``, ``b``, ``d_intrinsic``, ``mdot``) are six numbers in
            axis order or a mapping axis -> number, as the JSON outputs key them.
        inertia_log: A log with an inertia signal: the schedule spans it, resampled at ``ts``.
        inertia: Or six constant inertias, kg / kg m^2.
        inertia_matrix: Or the full 6x6 task-space inertia (kg, kg m, kg m^2; rows and
            columns in axis order), or a YAML/JSON file holding it: the plan is coupled
            (docs/method.md, "Coupled inertia"), the limits hold on the diagonals of K and D,
            and the schedule carries the matrices.
        bounds: A bounds YAML table, or a log whose ``{"event": "bounds"}`` events set them.
        b: Or six constant bounds, m / rad. Without either, the inertia log's bounds events.
        limits: Limits or a limits YAML (default the paper's).
        identified: An ``impplan identify --json`` file (or the
            :class:`~impplan_cli.api.identify.IdentifyResult`): its intrinsic damping is
            subtracted.
        d_intrinsic: Or the six intrinsic dampings directly, N s/m (N m s/rad).
        ts: Sampling time, s.
        duration: Length of the schedule, s: required when nothing else sets it (constant
            inertia with a bounds table); with an inertia log it may shorten it.
        constraint: ``"exact"`` or ``"linear"``.
        zeta: Damping ratio.
        mdot: A constant worst-case inertia rate (one or six values, kg/s) instead of the
            estimate from the inertia series.
        mdot_window_s: Smoothing window of that estimate, s.
        margin: Relative strict margin of the eq. 24 rate limit.
        log_options: How to read the logs.
        progress: ``callback(done, total)`` while reading logs.

    Raises:
        ConfigError, InputError, LogError, SignalError: Bad or missing inputs.
    """
    opts = log_options or LogOptions()
    if not (math.isfinite(ts) and ts > 0.0):
        raise ConfigError("--ts must be > 0", value=ts, hint="e.g. --ts 0.0025 for 400 Hz")
    if constraint not in CONSTRAINTS:
        raise ConfigError("unknown constraint", value=constraint, hint="use exact or linear")
    if not (isinstance(zeta, int | float) and MIN_ZETA <= zeta <= MAX_ZETA):
        raise ConfigError(
            f"--zeta must be a damping ratio in [{MIN_ZETA:g}, {MAX_ZETA:g}]",
            value=zeta,
            hint="1 is critical damping (the paper's)",
        )
    if duration is not None and not (math.isfinite(duration) and duration >= 0.0):
        raise ConfigError("--duration must be >= 0", value=duration)
    if not (math.isfinite(mdot_window_s) and mdot_window_s >= 0.0):
        raise ConfigError(
            "--mdot-window must be >= 0 s", value=mdot_window_s, hint="0 takes no average"
        )
    inputs: dict[str, Any] = {"ts": ts, "constraint": constraint, "zeta": zeta}

    x0, xd = _disturbance(errors, walk_log, x0_max, xdot0_max, opts, progress, inputs)
    limits_obj = _limits(limits, inputs)
    d_int = None
    if identified is not None and d_intrinsic is not None:
        raise ConfigError("give the identification or d_intrinsic, not both")
    if identified is not None:
        from impplan_cli.files.plan_inputs import load_identified

        source = json_of(identified, "identified")
        ident = load_identified(source)
        d_int = ident.d_intrinsic
        if isinstance(source, Mapping):  # in memory: the identification's own logs
            logs = [s.get("log") for s in source.get("source", []) if isinstance(s, Mapping)]
            where: dict[str, Any] = {"logs": [str(log) for log in logs if log is not None]}
        else:
            where = {"file": str(identified)}
        inputs["identified"] = {
            **where,
            "d_intrinsic": dict(zip(AXES, d_int.tolist(), strict=True)),
        }
        missing = [axis for axis in AXES if axis not in ident.axes]
        name = str(identified) if not isinstance(source, Mapping) else "the identification"
        inputs.setdefault("warnings", []).extend(
            f"{name} has no {axis} axis: the plan uses d_intrinsic = 0 there (the planned "
            f"damping on {axis} is not reduced by any intrinsic damping)"
            for axis in missing
        )
    elif d_intrinsic is not None:
        d_int = _six(d_intrinsic, "d_intrinsic")
        check_positive(d_int, "d_intrinsic", strict=False)
        inputs["identified"] = {"d_intrinsic": dict(zip(AXES, d_int.tolist(), strict=True))}

    lam = _inertia_matrix(inertia_matrix, inertia_log, inertia, d_int, mdot, inputs)
    if lam is not None:
        inertia = np.diagonal(lam)
    t, m, t0_ns, log_events, lam_log = _inertia(
        inertia_log, inertia, ts, duration, bounds, opts, progress, inputs
    )
    if lam_log is not None:  # a log's inertia matrices: the coupled plan over Lambda(t)
        if d_int is not None or mdot is not None:
            raise ConfigError(
                "the coupled plan (an inertia log with matrices) takes no "
                + ("intrinsic damping" if d_int is not None else "--mdot"),
                hint="plan without --identified/--mdot, or with the inertia's diagonal",
            )
        lam = lam_log
    elif lam is not None:
        inputs["inertia"] = {**inputs.pop("inertia_matrix"), "constant": m[0].tolist()}
    b_rows = _bounds(bounds, b, t, t0_ns, log_events, inertia_log, opts, progress, inputs)
    if mdot is not None:
        if not isinstance(mdot, Mapping) and np.size(mdot) == 1:  # one value for every axis
            try:
                mdot = [float(np.ravel(mdot)[0])] * len(AXES)
            except (TypeError, ValueError):
                raise ConfigError("mdot must be one or six numbers", value=repr(mdot)) from None
        mdot = _six(mdot, "mdot")
        inputs["mdot"] = {"constant": mdot.tolist()}
    elif len(t) > 1 and inertia_log is not None:
        inputs["mdot"] = {"estimated": {"window_s": mdot_window_s}}
    inputs["margin"] = margin
    if t0_ns is not None:
        inputs["t0_ns"] = t0_ns
    _warn_implausible(m, b_rows, x0, inputs)
    if lam is not None:
        from impplan_cli.core.coupled.to_schedule import compare_text, plan_coupled

        coupled = plan_coupled(
            lam,
            b_rows,
            x0_max=x0,
            xdot0_max=xd,
            ts=ts,
            t=t,
            limits=limits_obj,
            constraint=constraint,
            zeta=zeta,
            margin=margin,
            inputs=inputs,
        )
        inputs.setdefault("warnings", []).append(compare_text(coupled.compare))
        return PlanResult(
            coupled.schedule, _d_star(coupled.schedule, x0, xd, zeta), coupled=coupled.compare
        )

    schedule = plan_schedule(
        m,
        b_rows,
        x0_max=x0,
        xdot0_max=xd,
        ts=ts,
        t=t,
        limits=limits_obj,
        constraint=constraint,
        zeta=zeta,
        d_intrinsic=d_int,
        mdot=mdot,
        margin=margin,
        mdot_window_s=mdot_window_s,
        inputs=inputs,
    )
    return PlanResult(schedule, _d_star(schedule, x0, xd, zeta))


def _d_star(
    schedule: Schedule, x0: FloatArray, xd: FloatArray, zeta: float
) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Per constraint, the per-axis damping before the limits: ``(min, max)`` per axis."""
    return {c: d_star_range(schedule.b, schedule.m, x0, xd, c, zeta) for c in CONSTRAINTS}


def _inertia_matrix(
    value: ArrayLike | str | Path | None,
    inertia_log: str | Path | None,
    inertia: PerAxis | None,
    d_int: FloatArray | None,
    mdot: PerAxis | None,
    inputs: dict[str, Any],
) -> FloatArray | None:
    """The checked 6x6 inertia of a coupled plan (a file or values), or None."""
    if value is None:
        return None
    others = [
        n for n, v in (("--inertia-log", inertia_log), ("--inertia", inertia)) if v is not None
    ]
    if others:
        raise ConfigError("give the inertia once", value=f"--inertia-matrix and {others[0]}")
    if d_int is not None:
        raise ConfigError(
            "the coupled plan takes no intrinsic damping",
            hint="plan without --identified/d_intrinsic, or per axis with --inertia",
        )
    if mdot is not None:
        raise ConfigError(
            "--mdot is for a time-varying per-axis inertia, not --inertia-matrix",
            hint="drop --mdot: a constant inertia matrix does not change",
        )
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


def _warn_implausible(m: FloatArray, b: FloatArray, x0: FloatArray, inputs: dict[str, Any]) -> None:
    """Warn (in ``inputs["warnings"]``) about values whose unit looks mistaken."""
    from impplan_cli.core.planning.plausible import errors_beyond_bounds, implausible

    found = implausible("b", b) + implausible("m", m) + errors_beyond_bounds(x0, b)
    if found:
        inputs.setdefault("warnings", []).extend(found)


def _six(value: PerAxis, name: str) -> FloatArray:
    """Six values in axis order, from an array-like or a mapping axis -> value (as the JSON
    outputs key them)."""
    from impplan_cli.files.plan_inputs import six_numbers
    from impplan_cli.naming import check_six

    if isinstance(value, Mapping):
        return np.array(six_numbers(value, name=name, allow_inf=True))
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=np.float64)).ravel()
    except (TypeError, ValueError):
        raise ConfigError(
            f"{name} must be six numbers (or a mapping axis -> number)", value=repr(value)
        ) from None
    return np.array(check_six(arr.tolist(), name=name))


def json_of(source: Any, name: str) -> str | Path | Mapping[str, Any]:
    """A file, a JSON mapping, or a result's JSON (``to_json()``), as the loaders take them."""
    if isinstance(source, (str, Path, Mapping)):
        return source
    to_json = getattr(source, "to_json", None)
    if not callable(to_json):
        raise ConfigError(
            f"{name} must be a file, its JSON as a mapping, or a result",
            value=type(source).__name__,
        )
    out: Mapping[str, Any] = to_json()
    return out


def _disturbance(
    errors: str | Path | Mapping[str, Any] | ErrorsResult | None,
    walk_log: str | Path | None,
    x0_max: PerAxis | None,
    xdot0_max: PerAxis | None,
    opts: LogOptions,
    progress: ProgressCallback | None,
    inputs: dict[str, Any],
) -> tuple[FloatArray, FloatArray]:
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

        if isinstance(errors, (str, Path)) and _is_log(errors):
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
        _note_recovered(result.data.path, result.data.recovered, inputs, warn=False)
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
        x0, xd = _six(x0_max, "x0_max"), _six(xdot0_max, "xdot0_max")
        inputs["disturbance"] = {"values": True}
    check_positive(x0, "x0_max", strict=False)
    check_positive(xd, "xdot0_max", strict=False)
    inputs["x0_max"] = dict(zip(AXES, x0.tolist(), strict=True))
    inputs["xdot0_max"] = dict(zip(AXES, xd.tolist(), strict=True))
    return x0, xd


def _limits(limits: Limits | str | Path | None, inputs: dict[str, Any]) -> Limits:
    if limits is None:
        out = Limits()
        inputs["limits"] = {"source": "paper", **out.to_json()}
    elif isinstance(limits, Limits):
        out = limits
        inputs["limits"] = {"source": "given", **out.to_json()}
    else:
        from impplan_cli.files.plan_inputs import load_limits

        out = load_limits(limits)
        inputs["limits"] = {"source": str(limits), **out.to_json()}
    return out


def _is_log(path: str | Path) -> bool:
    p = Path(path)
    return p.is_dir() or p.suffix.lower() in LOG_SUFFIXES


def _load(
    path: str | Path,
    opts: LogOptions,
    progress: ProgressCallback | None,
    keys: tuple[str, ...] = ("inertia", "events"),
    inputs: dict[str, Any] | None = None,
) -> Any:
    from impplan_cli.signals.load import load_companions

    data = load_companions(
        path,
        keys=keys,
        profile=opts.profile,
        overrides=opts.overrides,
        distro=opts.distro,
        msg_dirs=opts.msg_dirs,
        progress=progress,
        strict=opts.strict,
    )
    if inputs is not None:
        _note_recovered(data.path, data.recovered, inputs)
    return data


def _note_recovered(
    path: Path, recovered: Sequence[Any], inputs: dict[str, Any], *, warn: bool = True
) -> None:
    """Keep what was read of a log that is not whole in ``inputs["recovered"]``, and (unless
    the log's own warnings say it already) its notes in ``inputs["warnings"]``."""
    from impplan_cli.signals.load import recovered_json

    for entry in recovered_json(path, recovered):
        if entry not in inputs.setdefault("recovered", []):
            inputs["recovered"].append(entry)
            if warn:
                inputs.setdefault("warnings", []).append(f"{path.name}: {entry['note']}")


def _grid(n: int, ts: float, start: float = 0.0) -> FloatArray:
    return start + ts * np.arange(n, dtype=np.float64)


MIN_ZETA, MAX_ZETA = 0.01, 100.0
"""The damping ratios planned for: below, a response that rings for a hundred periods (and a
stiffness ``d^2 / (4 zeta^2 m)`` that overflows); above, a creep no schedule needs, whose peak
formula loses all precision."""
BYTES_PER_SAMPLE = 1024
"""Memory a schedule takes per sample while it is planned (its arrays and their
intermediates), bytes: an estimate on the safe side."""
MAX_PLAN_BYTES = 4 << 30
"""The most memory a plan may take (bytes): a longer schedule is refused before any is used."""


def _samples(duration: float, ts: float) -> int:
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


def _note_short(duration: float, ts: float, n: int, inputs: dict[str, Any]) -> None:
    """A warning when --duration is not a whole number of steps (the grid stops short of it)."""
    end = (n - 1) * ts
    if duration - end > 1e-9 * max(duration, 1.0):
        inputs.setdefault("warnings", []).append(
            f"--duration {duration:g} s is not a multiple of ts = {ts:g} s: the schedule has "
            f"{n} sample(s) and ends at {end:g} s"
        )


def _inertia(
    inertia_log: str | Path | None,
    inertia: PerAxis | None,
    ts: float,
    duration: float | None,
    bounds: str | Path | None,
    opts: LogOptions,
    progress: ProgressCallback | None,
    inputs: dict[str, Any],
) -> tuple[FloatArray, FloatArray, int | None, tuple[Any, ...], FloatArray | None]:
    """``(t, m, t0_ns, events, Lambda)``: the time grid and inertia on it, with the log's
    events; ``Lambda`` (N, 6, 6) when the log's inertia signal holds matrices (a profile's
    ``layout: full`` or ``upper``), else None."""
    if inertia_log is not None and inertia is not None:
        raise ConfigError("give the inertia once", value="--inertia-log and --inertia")
    if inertia_log is None:
        if inertia is None:
            raise ConfigError(
                "no inertia given", hint="give --inertia-log LOG or --inertia m_x,...,m_yaw"
            )
        m = check_positive(_six(inertia, "inertia"), "m")
        inputs["inertia"] = {"constant": m.tolist()}
        if duration is None:
            if bounds is not None:
                raise ConfigError(
                    "nothing sets the schedule's length",
                    hint="with a constant --inertia and a bounds table, give --duration S",
                )
            return np.zeros(1), m[None, :], None, (), None
        n = _samples(duration, ts)
        inputs["duration"] = duration
        _note_short(duration, ts, n, inputs)
        return _grid(n, ts), m[None, :], None, (), None  # one row: constant over the grid

    data = _load(inertia_log, opts, progress, inputs=inputs)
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
        return _inertia_matrices(series, values, layout, ts, duration, inertia_log, data, inputs)
    if values.ndim != 2 or values.shape[1] != len(AXES):
        raise SignalError(
            f"the inertia signal needs {len(AXES)} values per message",
            value=f"{values.shape[-1]} values",
            path=inertia_log,
            hint="it is the diagonal in axis order x y z roll pitch yaw",
        )
    if not (np.isfinite(values).all() and (values > 0).all()):
        raise SignalError("the inertia signal has values <= 0 or not finite", path=inertia_log)
    t_first, t_last = float(series.t[0]), float(series.t[-1])
    span = t_last - t_first
    n = _samples(span, ts)
    if duration is not None:
        if duration > span * (1 + 1e-9) + 1e-9:
            raise ConfigError(
                "the schedule would be longer than the inertia log",
                value=f"--duration {duration:g} s > {span:.6g} s",
                path=inertia_log,
                hint="shorten --duration or give a longer log",
            )
        n = _samples(duration, ts)
        inputs["duration"] = duration
        _note_short(duration, ts, n, inputs)
    t = _grid(n, ts, t_first)
    if len(series.t) == 1:
        m = np.broadcast_to(values[0], (n, len(AXES)))
    else:
        m = np.column_stack([np.interp(t, series.t, values[:, j]) for j in range(len(AXES))])
    inputs["inertia"] = {
        "log": str(inertia_log),
        "source": data.source.get("inertia"),
        "messages": len(series.t),
    }
    return t, m, int(data.t0_ns), tuple(data.events), None


def _log_grid(
    t_first: float,
    t_last: float,
    ts: float,
    duration: float | None,
    inertia_log: str | Path,
    inputs: dict[str, Any],
) -> FloatArray:
    """The grid over an inertia log's span at ``ts`` (shortened to ``duration``)."""
    span = t_last - t_first
    n = _samples(span, ts)
    if duration is not None:
        if duration > span * (1 + 1e-9) + 1e-9:
            raise ConfigError(
                "the schedule would be longer than the inertia log",
                value=f"--duration {duration:g} s > {span:.6g} s",
                path=inertia_log,
                hint="shorten --duration or give a longer log",
            )
        n = _samples(duration, ts)
        inputs["duration"] = duration
        _note_short(duration, ts, n, inputs)
    return _grid(n, ts, t_first)


def _inertia_matrices(
    series: Any,
    values: FloatArray,
    layout: str,
    ts: float,
    duration: float | None,
    inertia_log: str | Path,
    data: Any,
    inputs: dict[str, Any],
) -> tuple[FloatArray, FloatArray, int | None, tuple[Any, ...], FloatArray]:
    """:func:`_inertia` for a log whose inertia messages are 6x6 matrices: each checked
    (symmetric positive definite, named by message), resampled entry by entry at ``ts``
    (a convex combination of two such matrices is one too)."""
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
        rows = np.arange(1, len(matrices) + 1)  # messages counted from 1
        lam_msgs = check_stack(matrices, "the inertia signal's matrix", rows=rows)
    except ConfigError as err:
        raise SignalError(
            err.what, value=str(err.value).replace("sample", "message"), path=inertia_log
        ) from None
    t = _log_grid(float(series.t[0]), float(series.t[-1]), ts, duration, inertia_log, inputs)
    if len(series.t) == 1:
        lam = np.broadcast_to(lam_msgs[0], (len(t), 6, 6))
    else:
        flat = lam_msgs.reshape(len(lam_msgs), -1)
        cols = [np.interp(t, series.t, flat[:, j]) for j in range(flat.shape[1])]
        lam = np.stack(cols, axis=1).reshape(len(t), 6, 6)
    inputs["inertia"] = {
        "log": str(inertia_log),
        "source": data.source.get("inertia"),
        "messages": len(series.t),
    }
    m = np.ascontiguousarray(np.diagonal(lam, axis1=1, axis2=2))
    return t, m, int(data.t0_ns), tuple(data.events), lam


def _bounds(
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
    """(N, 6) or (6,) bounds on the grid ``t``."""
    from impplan_cli.files.plan_inputs import bounds_from_events, load_bounds

    if bounds is not None and b is not None:
        raise ConfigError("give the bounds once", value="--bounds and --b")
    if b is not None:
        values = check_positive(_six(b, "b"), "b")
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
    elif _is_log(bounds):
        data = _load(bounds, opts, progress, keys=("events",), inputs=inputs)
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
    if (late := table.t[table.t > t[-1]]).size:
        inputs.setdefault("warnings", []).append(
            f"{late.size} row(s) of the bounds table start after the schedule's end "
            f"(t = {late[0]:g} s > {t[-1]:g} s) and are not used"
        )
    return table.at(t)
