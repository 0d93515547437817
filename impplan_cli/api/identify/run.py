"""Reading the logs (in this process or on workers), finding their trials, and fitting one
``m`` and one ``d_intrinsic`` per axis over the accepted trials of every log."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impplan_cli.api.identify.messages import first_rejections, looked_for, reasons, rejection_hint
from impplan_cli.api.identify.result import AxisResult, IdentifyResult, LogTrials
from impplan_cli.core.identification.fit import distinct_k, identify_axis
from impplan_cli.core.identification.trials import (
    TrialCriteria,
    TrialSpan,
    extract_trials,
    searched_before,
    spans_from_events,
    spans_from_gains,
)
from impplan_cli.errors import ConfigError, InputError
from impplan_cli.files.trials_table import TableRow, read_trials_table, rows_for_logs
from impplan_cli.logs.reader import log_root
from impplan_cli.naming import AXES, ROTATIONAL, TRANSLATIONAL, parse_axes, unit
from impplan_cli.outputs import same_file
from impplan_cli.signals.load import TrackingData, load_tracking
from impplan_cli.signals.not_whole import read_not_whole, tells_not_whole
from impplan_cli.signals.profile import Profile, SignalSpec
from impplan_cli.signals.series import ProgressCallback


def _axes(axes: str | Sequence[str]) -> tuple[str, ...]:
    """The axes named, in axis order; an unknown or missing name is an error."""
    names = parse_axes(axes) if isinstance(axes, str) else tuple(axes)
    unknown = [str(a) for a in names if a not in AXES]
    if unknown or not names:
        raise ConfigError(
            "unknown axis" if unknown else "no axes given",
            value=",".join(unknown) or "-",
            hint=f"name a subset of {','.join(AXES)}",
        )
    return tuple(a for a in AXES if a in names)


@tells_not_whole
def identify(
    log_paths: str | Path | Sequence[str | Path],
    *,
    profile: Profile | str | Path | None = None,
    axes: str | Sequence[str] = TRANSLATIONAL,
    trials_file: str | Path | None = None,
    mass: float | Mapping[str, float] | None = None,
    overrides: Sequence[tuple[str, SignalSpec]] = (),
    distro: str = "humble",
    msg_dirs: Sequence[str | Path] = (),
    criteria: TrialCriteria | None = None,
    progress: ProgressCallback | None = None,
    strict: bool = False,
    jobs: int | None = 1,
    scheduler: str | None = None,
) -> IdentifyResult:
    """Identify ``m`` and ``d_intrinsic`` per axis from the trials in ``log_paths``.

    Args:
        log_paths: A log, or several (any format); trials of one axis may be spread over them.
        profile: Profile, profile file, or None to detect standard types.
        axes: The axes to identify (names of :data:`impplan_cli.naming.AXES`, or a
            comma-separated string such as ``"x,y,z"`` or ``"all"``).
        trials_file: A trials table (CSV/YAML: axis, start, end, k) instead of detection.
        mass: Fix the mass (one value for every axis, or per axis) and fit d_intrinsic only.
        overrides, distro, msg_dirs: How to read the logs (see :func:`load_tracking`).
        criteria: Thresholds of the trial checks.
        progress: ``callback(done, total)`` while reading each log (in this process), or
            over the logs (on workers).
        strict: Refuse a log that is not whole instead of reading what is there.
        jobs, scheduler: Read the logs in ``jobs`` local processes (None: the cores here), or
            on a running Dask scheduler's workers (:mod:`impplan_cli.api.fleet.engine`).

    Raises:
        InputError: No logs, no trials found, all trials rejected, a single stiffness value
            on an axis without a fixed mass, NaN in the data; ConfigError: a bad table or mass,
            an unknown axis.
    """
    if isinstance(log_paths, (str, Path)):
        log_paths = [log_paths]
    axes = _axes(axes)
    if not log_paths:
        raise InputError("no logs given", hint="pass one or more logs")
    seen: dict[str, str | Path] = {}
    for path in log_paths:
        real = os.path.realpath(log_root(path)[0])
        match = next((p for r, p in seen.items() if same_file(r, real)), None)
        if match is not None:
            raise InputError(
                "a log is given twice (its trials would count twice)",
                value=f"{match} and {path}",
                path=path,
                hint="give each log once",
            )
        seen[real] = path
    masses = _masses(mass, axes)
    table = read_trials_table(trials_file) if trials_file is not None else None
    # Which rows are whose is known before reading; their times are checked against each
    # log's duration once read.
    rows_per_log = (
        rows_for_logs(
            table, logs=list(log_paths), durations=[math.inf] * len(log_paths), path=trials_file
        )
        if table is not None and trials_file is not None
        else None
    )
    reads = [
        _Read(
            path,
            i,
            profile,
            tuple(overrides),
            distro,
            tuple(msg_dirs),
            axes,
            None if rows_per_log is None else tuple(rows_per_log[i]),
            criteria,
            strict,
        )
        for i, path in enumerate(log_paths)
    ]
    logs = _read_all(reads, jobs=jobs, scheduler=scheduler, progress=progress)
    for log in logs:  # read by workers too: an error below says which were not whole
        read_not_whole(log.path, log.recovered)
    if table is not None and trials_file is not None:
        rows_for_logs(
            table,
            logs=list(log_paths),
            durations=[log.duration_s for log in logs],
            path=trials_file,
        )
    return _fit_all(logs, axes, masses, [log.signals for log in logs], trials_file)


@dataclass(frozen=True)
class _Read:
    """One log to read and find the trials of (on a worker, or here)."""

    path: str | Path
    index: int
    profile: Profile | str | Path | None
    overrides: tuple[tuple[str, SignalSpec], ...]
    distro: str
    msg_dirs: tuple[str | Path, ...]
    axes: tuple[str, ...]
    rows: tuple[TableRow, ...] | None
    criteria: TrialCriteria | None
    strict: bool = False


@tells_not_whole
def _read_one(read: _Read, progress: ProgressCallback | None = None) -> LogTrials:
    data = load_tracking(
        read.path,
        profile=read.profile,
        overrides=read.overrides,
        extras=("gains", "events"),
        optional=("gains", "events") if read.rows is not None else (),
        distro=read.distro,
        msg_dirs=read.msg_dirs,
        progress=progress,
        strict=read.strict,
    )
    rows = None if read.rows is None else list(read.rows)
    return _detect(data, read.index, read.axes, rows, read.criteria)


def _read_all(
    reads: list[_Read],
    *,
    jobs: int | None,
    scheduler: str | None,
    progress: ProgressCallback | None,
) -> list[LogTrials]:
    """Every log's trials, read in parallel (:mod:`impplan_cli.api.fleet.engine`); in this
    process ``progress`` follows the bytes read, on workers the logs read."""
    from impplan_cli.api.fleet.engine import Pool, estimate_s, open_pool

    work = estimate_s([read.path for read in reads], "identify")
    with open_pool(
        jobs=jobs,
        scheduler=scheduler,
        items=len(reads),
        work_s=work,
        preload=("impplan_cli.api.identify.run",),
    ) as pool:
        if type(pool) is Pool:
            return [_read_one(read, progress) for read in reads]
        out: list[LogTrials | None] = [None] * len(reads)
        for done, (i, logged) in enumerate(pool.run(_read_one, reads), start=1):
            out[i] = logged
            if progress is not None:
                progress(done, len(reads))
    if any(not isinstance(log, LogTrials) for log in out):
        raise InputError("the workers reading a log kept dying", value=_died(out, reads))
    return [log for log in out if isinstance(log, LogTrials)]


def _died(out: list[Any], reads: list[_Read]) -> str:
    return ", ".join(
        str(r.path) for r, log in zip(reads, out, strict=True) if not isinstance(log, LogTrials)
    )


def _detect(
    data: TrackingData,
    index: int,
    axes: tuple[str, ...],
    rows: list[TableRow] | None,
    criteria: TrialCriteria | None,
) -> LogTrials:
    t_end = float(data.t[-1])
    notes: list[str] = []
    if rows is not None:
        origin = "table"
        spans = searched_before(
            [
                TrialSpan(r.axis, r.k, r.start_s, r.end_s, "table", r.x0, r.label, index, d_c=r.d_c)
                for r in rows
                if r.axis in axes
            ]
        )
    else:
        events = [(e.t, e.data) for e in data.events]
        gains = None if data.gains is None else (data.gains.t, data.gains.values)
        spans, notes = spans_from_events(events, t_end=t_end, axes=axes, gains=gains, source=index)
        origin = "events"
        if not spans and not any(
            e.data and e.data.get("event") == "trial_start" for e in data.events
        ):
            origin = "none"
            if data.gains is not None:
                origin = "gains"
                spans = spans_from_gains(
                    data.gains.t, data.gains.values, t_end=t_end, axes=axes, source=index
                )
    detection = extract_trials(
        data.t, data.x, spans, xdot=data.xdot, valid=data.valid, criteria=criteria
    )
    return LogTrials(data.path, origin, detection, t_end, data.source, tuple(notes), data.recovered)


def _fit_all(
    logs: list[LogTrials],
    axes: tuple[str, ...],
    masses: dict[str, float],
    sources: Sequence[Mapping[str, Any]],
    trials_file: str | Path | None = None,
) -> IdentifyResult:
    found = sum(len(log.detection.trials) + len(log.detection.rejected) for log in logs)
    if found == 0:
        hint = (
            f"the trials table {trials_file} has no rows for axes {','.join(axes)} in these logs"
            if trials_file is not None
            else looked_for(sources, axes)
        )
        raise InputError(
            "no trials found", value=", ".join(log.path.name for log in logs), hint=hint
        )
    accepted = [tr for log in logs for tr in log.detection.trials]
    rejected = [r for log in logs for r in log.detection.rejected]
    if not accepted:
        raise InputError(
            f"all {len(rejected)} trials rejected ({reasons(rejected)})",
            value=first_rejections(rejected, logs),
            hint=rejection_hint(rejected, logs),
        )
    results: dict[str, AxisResult] = {}
    skipped: dict[str, str] = {}
    for axis in axes:
        trials = [tr for tr in accepted if tr.axis == axis]
        bad = tuple(r for r in rejected if r.span.axis == axis)
        if not trials:
            skipped[axis] = (
                f"all {len(bad)} trials rejected ({reasons(bad)})" if bad else "no trials"
            )
            continue
        m_fixed = masses.get(axis)
        if m_fixed is None and len(distinct_k(trials)) < 2:
            raise InputError(
                f"m and d_intrinsic are not separately identifiable on axis {axis} from a "
                "single stiffness value",
                value=f"k = {trials[0].k:g}, {len(trials)} trials",
                hint="record trials with at least two different k, or fix the mass with "
                "--mass (or leave the axis out with --axes)",
            )
        fit = identify_axis(trials, mass=m_fixed, axis=axis)
        results[axis] = AxisResult(axis, fit, bad, m_fixed)
    return IdentifyResult(results, tuple(logs), skipped)


def _masses(mass: float | Mapping[str, float] | None, axes: tuple[str, ...]) -> dict[str, float]:
    if mass is None:
        return {}
    if isinstance(mass, Mapping):
        unknown = [a for a in mass if a not in AXES]
        if unknown:
            raise ConfigError("--mass names an unknown axis", value=",".join(unknown))
        values = {str(a): float(v) for a, v in mass.items()}
    else:
        values = {a: float(mass) for a in axes}
    for axis, value in values.items():
        if not (np.isfinite(value) and value > 0):
            raise ConfigError(f"the mass of axis {axis} must be positive", value=value)
        lo, hi = MASS_RANGE["rotational" if axis in ROTATIONAL else "translational"]
        if not lo <= value <= hi:
            raise ConfigError(
                f"the mass of axis {axis} is outside a robot's range",
                value=f"{value:g} {unit('m', axis)}",
                hint=f"give {lo:g} .. {hi:g} {unit('m', axis)}",
            )
    return values


MASS_RANGE = {"translational": (1e-3, 1e6), "rotational": (1e-6, 1e6)}
"""Masses (kg) and inertias (kg m^2) a fixed --mass may have: a milligram-scale or a
thousand-tonne mass is a units mistake, and the fit's steps have no bound on such a scale."""
