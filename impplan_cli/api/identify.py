"""``impplan identify`` as a library function: :func:`identify` returns an :class:`IdentifyResult`.

Reads one or more logs, finds the identification trials in each (a trials table, else
``trial_start``/``trial_end`` events, else spans of damping gain 0 in the logged gains),
rejects the unusable ones, and fits one ``m`` and one ``d_intrinsic`` per axis over all
accepted trials of that axis, from every log (docs/identify.md).

Example:
    >>> from impplan_cli.api.identify import identify
    >>> result = identify(["identify.mcap"])                    # doctest: +SKIP
    >>> result.axes["x"].best.d_intrinsic                         # doctest: +SKIP
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from impplan_cli.core.identification.fit import (
    AxisIdentification,
    Estimate,
    distinct_k,
    fit_percent,
    identify_axis,
    same_k,
)
from impplan_cli.core.identification.trials import (
    Detection,
    Rejection,
    Trial,
    TrialCriteria,
    TrialSpan,
    extract_trials,
    spans_from_events,
    spans_from_gains,
)
from impplan_cli.errors import ConfigError, InputError
from impplan_cli.files.trials_table import TableRow, read_trials_table, rows_for_logs
from impplan_cli.logs.reader import log_root
from impplan_cli.logs.recover import Recovery
from impplan_cli.naming import AXES, ROTATIONAL, TRANSLATIONAL, parse_axes, unit
from impplan_cli.outputs import same_file
from impplan_cli.report.jsonout import json_object
from impplan_cli.signals.load import TrackingData, load_tracking, recovered_json, source_notes
from impplan_cli.signals.profile import Profile, SignalSpec
from impplan_cli.signals.series import ProgressCallback

CORRELATED_RESIDUALS = 0.5
"""Lag-1 autocorrelation of the residuals above which their intervals are warned about (white
noise gives about 0; an AR(1) noise of this correlation makes a mean's interval 1.7x too narrow)."""

METHOD = (
    "joint least squares over all trials of an axis (one m and one d_intrinsic, per-trial "
    "initial conditions) of m x'' + d_intrinsic x' + k x = 0 with k known: an integrated-ODE "
    "linear estimate (no initial guess) refined by output error on the closed-form free "
    "responses (Levenberg-Marquardt); m, d_intrinsic and the fits are the "
    "output-error estimate, both estimates are under 'linear' and 'output_error'"
)


@dataclass(frozen=True)
class LogTrials:
    """What one log contributed.

    Attributes:
        path: The log.
        origin: Where its trials came from: ``table``, ``events``, ``gains`` or ``none``.
        detection: Its accepted and rejected trials.
        duration_s: Its time axis, 0 .. this, s.
        signals: The topics that served each signal.
        notes: Remarks on events that could not be used.
        recovered: What was read of the log where it is not whole.
    """

    path: Path
    origin: str
    detection: Detection
    duration_s: float
    signals: dict[str, Any]
    notes: tuple[str, ...] = ()
    recovered: tuple[Recovery, ...] = ()


@dataclass(frozen=True)
class AxisResult:
    """One axis's identification.

    Attributes:
        axis: The axis.
        fit: Both estimates on the accepted trials.
        rejected: The axis's rejected trials.
        mass: The fixed mass, when given.
    """

    axis: str
    fit: AxisIdentification
    rejected: tuple[Rejection, ...]
    mass: float | None = None

    @property
    def best(self) -> Estimate:
        """The recommended estimate: the output-error refinement."""
        return self.fit.output_error

    @property
    def trials(self) -> tuple[Trial, ...]:
        """The accepted trials, in fit order."""
        return tuple(t for t in self.fit.trials if isinstance(t, Trial))

    @cached_property
    def residual_lag1(self) -> float:
        """Lag-1 autocorrelation of the output-error residuals, pooled over the trials (each
        trial's own neighbours only): about 0 for white sensor noise, which the intervals
        assume; NaN without residuals."""
        best = self.best
        num = den = 0.0
        for i, tr in enumerate(self.fit.trials):
            r = np.asarray(tr.x, np.float64) - best.fitted[i]
            num += float(np.dot(r[1:], r[:-1]))
            den += float(np.dot(r, r))
        return num / den if den > 0 else math.nan

    def to_json(self, sources: Sequence[Path]) -> dict[str, Any]:
        """The axis entry of the result JSON."""
        best = self.best
        axis = self.axis
        out: dict[str, Any] = {
            "m": best.m,
            "m_ci95": list(best.m_ci95),
            "d_intrinsic": best.d_intrinsic,
            "d_intrinsic_ci95": list(best.d_intrinsic_ci95),
            "fit_percent": best.fit_percent,
            "cv_fit_percent": None if best.cv is None else best.cv.fit_percent,
            "trials_used": len(self.fit.trials),
            "trials_rejected": [_rejection_json(r, sources) for r in self.rejected],
            "m_fixed": best.m_fixed,
            "residual_rms": best.sigma,
            "residual_lag1": self.residual_lag1,
            "k_values": list(self.fit.k_values),
            "d_c_values": self.d_c_values,
            **self._d_total(),
            "by_d_c": self._by_d_c(),
            "protocols": self.protocols,
            "linear": _estimate_json(self.fit.linear),
            "output_error": _estimate_json(best),
            "by_k": self._by_k(),
            "trials": self._trials_json(sources),
            "units": {
                "m": unit("m", axis),
                "d_intrinsic": unit("d", axis),
                "k": unit("k", axis),
                "x": "m" if axis in TRANSLATIONAL else "rad",
                "omega_n": "rad/s",
            },
        }
        return out

    @property
    def d_c_values(self) -> list[float]:
        """The distinct controller damping gains of the accepted trials, ascending."""
        return sorted({float(getattr(tr, "d_c", 0.0)) for tr in self.fit.trials})

    @property
    def protocols(self) -> dict[str, int]:
        """Accepted trials per protocol that found them."""
        return dict(Counter(getattr(tr, "protocol", "hold") for tr in self.fit.trials))

    def d_total(self, d_c: float) -> tuple[float, tuple[float, float]]:
        """The total damping ``d_intrinsic + d_c`` and its 95 % interval (d_c is known)."""
        best = self.best
        lo, hi = best.d_intrinsic_ci95
        return best.d_intrinsic + d_c, (lo + d_c, hi + d_c)

    def _d_total(self) -> dict[str, Any]:
        values = self.d_c_values
        if len(values) != 1:  # one total per d_c: see by_d_c
            return {"d_total": None, "d_total_ci95": None}
        total, ci = self.d_total(values[0])
        return {"d_total": total, "d_total_ci95": list(ci)}

    def _by_d_c(self) -> list[dict[str, Any]]:
        rows = []
        for d_c in self.d_c_values:
            total, ci = self.d_total(d_c)
            count = sum(float(getattr(tr, "d_c", 0.0)) == d_c for tr in self.fit.trials)
            rows.append({"d_c": d_c, "trials": count, "d_total": total, "d_total_ci95": list(ci)})
        return rows

    def _by_k(self) -> list[dict[str, Any]]:
        best = self.best
        rows = []
        cv = {} if best.cv is None else {k: fit for k, fit, _, _ in best.cv.by_k}
        for k in self.fit.k_values:
            idx = [i for i, tr in enumerate(self.fit.trials) if same_k(tr.k, k)]
            y = np.concatenate([self.fit.trials[i].x for i in idx])
            f = np.concatenate([best.fitted[i] for i in idx])
            implied = best.implied(k)
            rows.append(
                {
                    "k": k,
                    "trials": len(idx),
                    "zeta": implied.zeta,
                    "zeta_ci95": list(implied.zeta_ci95),
                    "omega_n": implied.omega_n,
                    "omega_n_ci95": list(implied.omega_n_ci95),
                    "fit_percent": fit_percent(y, f),
                    "cv_fit_percent": cv.get(k),
                }
            )
        return rows

    def _trials_json(self, sources: Sequence[Path]) -> list[dict[str, Any]]:
        lin, best = self.fit.linear, self.best
        rows = []
        for i, tr in enumerate(self.fit.trials):
            resid = tr.x - best.fitted[i]
            row: dict[str, Any] = {
                "k": tr.k,
                "x0": float(best.x0[i]),
                "xdot0": float(best.xdot0[i]),
                "samples": len(tr.t),
                "fit_percent": float(best.trial_fit_percent[i]),
                "fit_percent_linear": float(lin.trial_fit_percent[i]),
                "residual_rms": float(np.sqrt(np.mean(resid * resid))),
                "residual_max": float(np.max(np.abs(resid))),
            }
            if isinstance(tr, Trial):
                row.update(_span_json(tr.span, sources))
                row["release"] = tr.release_s
                row["end"] = tr.end_s
                row["protocol"] = tr.protocol
            rows.append(row)
        return rows


@dataclass(frozen=True)
class IdentifyResult:
    """The identification of every axis that had trials.

    Attributes:
        axes: Per identified axis (in axis order), its result.
        logs: What each log contributed.
        skipped: Axes asked for but not identified, and why.
        method: How the estimates were made.
    """

    axes: dict[str, AxisResult]
    logs: tuple[LogTrials, ...]
    skipped: dict[str, str] = field(default_factory=dict)
    method: str = METHOD

    def __repr__(self) -> str:
        axes = "; ".join(
            f"{axis}: m {res.best.m:.4g} {unit('m', axis)}, d_intrinsic "
            f"{res.best.d_intrinsic:.4g} {unit('d', axis)}, fit {res.best.fit_percent:.1f} %, "
            f"{len(res.fit.trials)} trials"
            for axis, res in self.axes.items()
        )
        skipped = f"; skipped {', '.join(self.skipped)}" if self.skipped else ""
        return f"IdentifyResult({axes or 'no axis'}{skipped})"

    @property
    def warnings(self) -> list[str]:
        """What limits the trust in the estimates: residuals correlated from sample to sample
        (filtered odometry, or forces the model leaves out), under which the intervals, made
        for white noise, are too narrow."""
        out = []
        for log in self.logs:
            out += [f"{log.path.name}: {r.note}" for r in log.recovered]
            out += [f"{log.path.name}: {note}" for note in source_notes(log.signals)]
        for axis, res in self.axes.items():
            if not res.best.converged:
                out.append(
                    f"the output-error fit on {axis} stopped at its cap of {res.best.nfev} "
                    "function evaluations before converging: its m and d_intrinsic are those "
                    "reached then (compare them with the linear estimate)"
                )
            rho = res.residual_lag1
            if rho > CORRELATED_RESIDUALS:
                widen = math.sqrt((1 + rho) / (1 - rho)) if rho < 1 else math.inf
                out.append(
                    f"the residuals on {axis} are correlated (lag-1 autocorrelation {rho:.2f}): "
                    "its 95 % intervals assume white position noise and may be too narrow, by "
                    f"up to about {widen:.1f}x for noise of that correlation (filtered odometry, "
                    "or forces the model leaves out)"
                )
        return out

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``impplan identify --json`` and ``-o RESULT.json`` (SI units)."""
        paths = [log.path for log in self.logs]
        return json_object(
            {
                "axes": {axis: res.to_json(paths) for axis, res in self.axes.items()},
                "method": self.method,
                "source": [
                    {
                        "log": str(log.path),
                        "trials_from": log.origin,
                        "trials_found": len(log.detection.trials) + len(log.detection.rejected),
                        "trials_accepted": len(log.detection.trials),
                        "protocols": dict(Counter(tr.protocol for tr in log.detection.trials)),
                        "duration": log.duration_s,
                        "signals": log.signals,
                        "notes": list(log.notes),
                    }
                    for log in self.logs
                ],
                "skipped": dict(self.skipped),
                "warnings": self.warnings,
                "recovered": [
                    entry for log in self.logs for entry in recovered_json(log.path, log.recovered)
                ],
            }
        )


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
        preload=("impplan_cli.api.identify",),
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
        spans = [
            TrialSpan(r.axis, r.k, r.start_s, r.end_s, "table", r.x0, r.label, index, d_c=r.d_c)
            for r in rows
            if r.axis in axes
        ]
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
            else _looked_for(sources, axes)
        )
        raise InputError(
            "no trials found", value=", ".join(log.path.name for log in logs), hint=hint
        )
    accepted = [tr for log in logs for tr in log.detection.trials]
    rejected = [r for log in logs for r in log.detection.rejected]
    if not accepted:
        raise InputError(
            f"all {len(rejected)} trials rejected ({_reasons(rejected)})",
            value=_first_rejections(rejected, logs),
            hint=_rejection_hint(rejected, logs),
        )
    results: dict[str, AxisResult] = {}
    skipped: dict[str, str] = {}
    for axis in axes:
        trials = [tr for tr in accepted if tr.axis == axis]
        bad = tuple(r for r in rejected if r.span.axis == axis)
        if not trials:
            skipped[axis] = (
                f"all {len(bad)} trials rejected ({_reasons(bad)})" if bad else "no trials"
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


def _looked_for(sources: Sequence[Mapping[str, Any]], axes: tuple[str, ...]) -> str:
    events = {str(s.get("events", {}).get("topic", "")) for s in sources} - {""}
    gains = {str(s.get("gains", {}).get("topic", "")) for s in sources} - {""}
    parts = [
        "looked for trial_start/trial_end events"
        + (f" on {', '.join(sorted(events))}" if events else " (the logs have no events topic)"),
        f"spans of constant logged gains on axes {','.join(axes)} (damping gain 0: a hold, "
        "a step, a push or motion from the span's start; a damping gain above 0: a hold or a step)"
        + (f" in {', '.join(sorted(gains))}" if gains else " (the logs have no gains topic)"),
    ]
    return "; ".join(parts) + "; or give a trials table with --trials FILE"


FIRST_SHOWN = 3
"""Rejected trials the error names one by one."""


def _first_rejections(rejected: Sequence[Rejection], logs: Sequence[LogTrials]) -> str:
    """The first few rejections, each with its log, time, axis, reason and what was seen."""
    parts = []
    for rej in rejected[:FIRST_SHOWN]:
        span = rej.span
        name = logs[span.source].path.name if span.source < len(logs) else "?"
        label = f" trial {span.label}" if span.label else ""
        parts.append(
            f"{name}{label} {span.axis} at t = {span.start_s:.3f} s ({span.origin}): "
            f"{rej.reason}, {rej.detail}"
        )
    more = len(rejected) - FIRST_SHOWN
    return "; ".join(parts) + (f"; and {more} more" if more > 0 else "")


def _rejection_hint(rejected: Sequence[Rejection], logs: Sequence[LogTrials]) -> str:
    """What to try when every trial was rejected."""
    origins = {r.span.origin for r in rejected}
    tips = []
    if "gains" in origins:
        tips.append(
            "the spans come from the logged gains: if the log's events mark the trials in "
            "words of their own, map them with a profile's event_patterns (start/end "
            "regular expressions with named groups axis, k, x0, trial)"
        )
    if origins - {"table"}:
        tips.append("or give the spans yourself with --trials FILE (axis, start, end, k)")
    tips.append("docs/identify.md says what each reason means and how trials are found")
    return "; ".join(tips)


def _reasons(rejected: Sequence[Rejection]) -> str:
    counts = Counter(r.reason for r in rejected)
    return ", ".join(f"{n} {reason}" for reason, n in counts.most_common())


def _span_json(span: TrialSpan, sources: Sequence[Path]) -> dict[str, Any]:
    return {
        "axis": span.axis,
        "trial": span.label,
        "log": str(sources[span.source]) if span.source < len(sources) else None,
        "origin": span.origin,
        "start": span.start_s,
        "k": span.k,
        "d_c": span.d_c,
        "x0_nominal": span.x0,
    }


def _rejection_json(rej: Rejection, sources: Sequence[Path]) -> dict[str, Any]:
    out = _span_json(rej.span, sources)
    out.update({"end": rej.span.end_s, "reason": rej.reason, "detail": rej.detail})
    return out


def _estimate_json(est: Estimate) -> dict[str, Any]:
    return {
        "m": est.m,
        "m_ci95": list(est.m_ci95),
        "d_intrinsic": est.d_intrinsic,
        "d_intrinsic_ci95": list(est.d_intrinsic_ci95),
        "m_fixed": est.m_fixed,
        "fit_percent": est.fit_percent,
        "cv_fit_percent": None if est.cv is None else est.cv.fit_percent,
        "cv_by_k": []
        if est.cv is None
        else [
            {"k": k, "fit_percent": fit, "m": m, "d_intrinsic": d} for k, fit, m, d in est.cv.by_k
        ],
        "residual_rms": est.sigma,
        "dof": est.dof,
        "function_evaluations": est.nfev,
        "converged": est.converged,
    }
