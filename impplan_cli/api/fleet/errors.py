"""``impplan errors`` over many logs: :func:`compute_errors_many`, the fleet's envelope.

Each log's worst-case errors are :func:`impplan_cli.api.errors.compute_errors`'s, computed where
the work runs (:mod:`.engine`); the envelope is, per axis, the largest over the logs (and the
log it comes from), or with a percentile P the P-th percentile of every log's samples pooled.

The pooled percentile is exact without the samples travelling: each log sends the largest
``(100 - P) %`` of its |error| samples per axis (with a margin, :func:`tail_rows`), which hold
the pooled percentile unless one log holds far more than its share of the pool's largest;
that is checked, and those logs are read again for as many as the pool needs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.api.fleet.cache import Cache, file_digests, options_digest
from impplan_cli.api.fleet.engine import WorkerDied, estimate_s, open_pool
from impplan_cli.api.fleet.jobs import Job, Outcome, run_job
from impplan_cli.core.tracking.errors import ErrorFrame
from impplan_cli.errors import ConfigError, InputError
from impplan_cli.naming import AXES
from impplan_cli.report.jsonout import json_object
from impplan_cli.signals.profile import Profile, SignalSpec

FloatArray = NDArray[np.float64]
ProgressCallback = Callable[[int, int], None]
"""``callback(logs done, logs in all)``."""

KEYS = ("x0_max", "xdot0_max")


@dataclass(frozen=True)
class ErrorsOptions:
    """How each log's errors are taken (:func:`impplan_cli.api.errors.compute_errors`'s
    options, the same for every log)."""

    profile: Profile | str | Path | None = None
    overrides: tuple[tuple[str, SignalSpec], ...] = ()
    start_s: float | None = None
    end_s: float | None = None
    percentile: float | None = None
    frame: ErrorFrame = "world"
    distro: str = "humble"
    msg_dirs: tuple[str | Path, ...] = ()
    tail: int | None = None  # rows of the pooled percentile's tail, None: tail_rows
    """Rows of the largest samples each log sends for a pooled percentile (None: by
    :func:`tail_rows`)."""
    strict: bool = False
    """Refuse a log that is not whole instead of reading what is there."""

    def cache_key(self) -> str:
        """The digest of these options for the cache (files by their content)."""
        from impplan_cli import __version__

        profile: Any = self.profile
        if isinstance(profile, (str, Path)):
            profile = {"file": file_digests([profile])[0]}
        elif profile is not None:
            profile = repr(profile)
        options = {
            "profile": profile,
            "overrides": repr(list(self.overrides)),
            "window": [self.start_s, self.end_s],
            "percentile": self.percentile,
            "frame": self.frame,
            "distro": self.distro,
            "msg_dirs": file_digests(list(self.msg_dirs)),
            "tail": self.tail,
            "strict": self.strict,
        }
        return options_digest("errors", options, __version__)


def tail_rows(samples: int, percentile: float) -> int:
    """Rows of the largest samples a log of ``samples`` sends for the pooled ``percentile``:
    twice its share of the pool's ``(100 - P) %`` largest, and 16 more."""
    share = math.ceil(samples * (100.0 - percentile) / 100.0)
    return min(samples, 2 * share + 16)


def errors_work(
    log: str, path: str, options: ErrorsOptions
) -> tuple[dict[str, Any], dict[str, bytes]]:
    """One log's result JSON (and, for a pooled percentile, its tail), on a worker."""
    from impplan_cli.api.errors import compute_errors

    result = compute_errors(
        path,
        profile=options.profile,
        overrides=options.overrides,
        start_s=options.start_s,
        end_s=options.end_s,
        percentile=options.percentile,
        frame=options.frame,
        distro=options.distro,
        msg_dirs=options.msg_dirs,
        strict=options.strict,
    )
    js = result.to_json()
    js["log"] = log  # a URL's, not its temporary copy's
    out = {"errors": js}
    if options.percentile is not None:
        data = result.data
        valid = np.asarray(data.valid, bool)
        t = data.t[valid]
        rows = options.tail or tail_rows(len(t), options.percentile)
        tails = {}
        for key, series in zip(KEYS, (data.errors.x, data.errors.xdot), strict=True):
            absolute = np.abs(series[valid])
            top = np.argpartition(-absolute, rows - 1, axis=0)[:rows] if rows < len(t) else None
            columns = []
            for j in range(absolute.shape[1]):
                idx = np.arange(len(t)) if top is None else top[:, j]
                columns.append({"values": absolute[idx, j].tolist(), "t": t[idx].tolist()})
            tails[key] = columns
        out["tail"] = {"samples": len(t), "rows": rows, **tails}
    return out, {}


@dataclass(frozen=True)
class FleetErrors:
    """The envelope of many logs' worst-case errors.

    Attributes:
        inputs: The logs and folders as given.
        logs: Each log's own result (``impplan errors LOG --json``), in the order found.
        failed: ``(log, one-line error)`` of each log that gave none.
        internal: Logs whose failure is impplan's own (a bug), among ``failed``.
        x0_max, xdot0_max: (6,) the envelope: per-axis maxima over the logs (or the pooled
            percentile), m / rad and m/s / rad/s.
        t_peak: ``{"x0_max": (6,), "xdot0_max": (6,)}`` time of each in its log, s.
        worst_log: ``{"x0_max": [6 logs], "xdot0_max": [6 logs]}``: where each comes from.
        percentile: The percentile, or None for maxima.
        frame: The frame of the errors.
        cache: ``{"folder", "hits", "computed"}`` with a cache, else None.
        where: Where the work ran.
    """

    inputs: tuple[str, ...]
    logs: tuple[dict[str, Any], ...]
    failed: tuple[tuple[str, str], ...]
    x0_max: FloatArray
    xdot0_max: FloatArray
    t_peak: dict[str, FloatArray]
    worst_log: dict[str, list[str]]
    percentile: float | None
    frame: str
    internal: tuple[str, ...] = ()
    cache: dict[str, Any] | None = None
    where: str = "in this process"

    def __repr__(self) -> str:
        return (
            f"FleetErrors({len(self.logs)} logs, {len(self.failed)} failed; x0_max "
            + ", ".join(f"{a} {v:.4g}" for a, v in zip(AXES, self.x0_max, strict=True))
            + ")"
        )

    @property
    def samples(self) -> int:
        """Samples over every log."""
        return sum(int(js["samples"]) for js in self.logs)

    @property
    def warnings(self) -> list[str]:
        """Every log's warnings, each led by its log."""
        return [f"{js['log']}: {w}" for js in self.logs for w in js.get("warnings", [])]

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``impplan errors LOG... --json``: the keys of one log's, for the
        envelope, and ``worst_log``, ``logs``, ``failed``, ``cache``."""
        windows = [js["window"] for js in self.logs]
        return json_object(
            {
                "log": ", ".join(self.inputs),
                "axes": list(AXES),
                "x0_max": dict(zip(AXES, self.x0_max.tolist(), strict=True)),
                "xdot0_max": dict(zip(AXES, self.xdot0_max.tolist(), strict=True)),
                "t_peak": {
                    key: dict(zip(AXES, self.t_peak[key].tolist(), strict=True)) for key in KEYS
                },
                "window": [min(w[0] for w in windows), max(w[1] for w in windows)],
                "samples": self.samples,
                "percentile": self.percentile,
                "signals": {"frame": self.frame},
                "gaps": [dict(g, log=js["log"]) for js in self.logs for g in js["gaps"]],
                "units": {
                    "x0_max": ["m"] * 3 + ["rad"] * 3,
                    "xdot0_max": ["m/s"] * 3 + ["rad/s"] * 3,
                },
                "warnings": self.warnings,
                "worst_log": {
                    key: dict(zip(AXES, self.worst_log[key], strict=True)) for key in KEYS
                },
                "logs": list(self.logs),
                "failed": [{"log": log, "error": error} for log, error in self.failed],
                "cache": self.cache,
            }
        )


def compute_errors_many(
    logs: Sequence[str | Path],
    *,
    profile: Profile | str | Path | None = None,
    overrides: Sequence[tuple[str, SignalSpec]] = (),
    start_s: float | None = None,
    end_s: float | None = None,
    percentile: float | None = None,
    frame: ErrorFrame = "world",
    distro: str = "humble",
    msg_dirs: Sequence[str | Path] = (),
    jobs: int | None = None,
    scheduler: str | None = None,
    cache: str | Path | None = None,
    progress: ProgressCallback | None = None,
    on_failed: Callable[[str, str], None] | None = None,
    strict: bool = False,
) -> FleetErrors:
    """The envelope of the worst-case tracking errors over ``logs``.

    Args:
        logs: Logs, folders to search (:func:`impplan_cli.logs.discover.find_logs`) or URLs.
        profile, overrides, start_s, end_s, percentile, frame, distro, msg_dirs, strict: As
            :func:`impplan_cli.api.errors.compute_errors`, for every log.
        jobs: Local worker processes (default: the cores here; 1: in this process).
        scheduler: Address of a running Dask scheduler to run on instead.
        cache: A folder of per-log results (:mod:`.cache`): logs read before with the same
            options are not read again.
        progress: ``callback(logs done, logs in all)``.
        on_failed: ``callback(log, error)`` for each log as it fails.

    A log that fails gives its line in :attr:`FleetErrors.failed`; the others go on.

    Raises:
        InputError: No logs found, or none gave a result; ConfigError: a bad option, an
            unusable cache folder; InputError: an unreachable scheduler.
    """
    from impplan_cli.logs.discover import find_logs

    if percentile is not None and not 0.0 < percentile <= 100.0:
        raise ConfigError("--percentile must be in (0, 100]", value=percentile)
    inputs = tuple(str(p) for p in logs)
    found = find_logs(list(inputs))
    failed = list(found.bad)
    for log, error in found.bad:
        if on_failed is not None:
            on_failed(log, error)
    if not found.logs:
        raise InputError(
            "no logs to read", value="; ".join(e for _, e in found.bad) or "none given"
        )
    options = ErrorsOptions(
        profile,
        tuple(overrides),
        start_s,
        end_s,
        percentile,
        frame,
        distro,
        tuple(msg_dirs),
        strict=strict,
    )
    store = None
    if cache is not None:
        store = Cache(cache)
        store.check()
    key = options.cache_key() if store is not None else None
    folder = None if store is None else str(store.folder.resolve())
    jobs_list = [Job(log, errors_work, options, folder, key) for log in found.logs]
    outcomes: list[Outcome | None] = [None] * len(jobs_list)
    work = estimate_s([j.log for j in jobs_list], "errors")
    with open_pool(
        jobs=jobs,
        scheduler=scheduler,
        items=len(jobs_list),
        work_s=work,
        preload=("impplan_cli.api.errors",),
    ) as pool:
        where = pool.where
        for done, (i, outcome) in enumerate(pool.run(run_job, jobs_list), start=1):
            if isinstance(outcome, WorkerDied):
                outcome = Outcome(jobs_list[i].log, error=f"{jobs_list[i].log}: {outcome.message}")
            outcomes[i] = outcome
            if not outcome.ok and on_failed is not None:
                on_failed(outcome.log, outcome.error or "")
            if progress is not None:
                progress(done, len(jobs_list))
        good = [o for o in outcomes if o is not None and o.ok]
        if percentile is not None and good:
            good = _complete_tails(good, options, pool, jobs_list)
    failed += [(o.log, o.error or "") for o in outcomes if o is not None and not o.ok]
    internal = tuple(o.log for o in outcomes if o is not None and o.internal)
    if not good:
        raise InputError(
            f"none of the {len(jobs_list)} logs gave a result",
            value="; ".join(e for _, e in failed[:3]) + (" ..." if len(failed) > 3 else ""),
        )
    results = [o.result["errors"] for o in good if o.result is not None]
    envelope = _maxima(results) if percentile is None else _pooled(good, percentile)
    x0, xd0, t_peak, worst = envelope
    hits = sum(1 for o in good if o.cached)
    return FleetErrors(
        inputs=inputs,
        logs=tuple(results),
        failed=tuple(failed),
        x0_max=x0,
        xdot0_max=xd0,
        t_peak=t_peak,
        worst_log=worst,
        percentile=percentile,
        frame=frame,
        internal=internal,
        cache=None
        if store is None
        else {"folder": str(store.folder), "hits": hits, "computed": len(good) - hits},
        where=where,
    )


Envelope = tuple[FloatArray, FloatArray, dict[str, FloatArray], dict[str, list[str]]]


def _maxima(results: list[dict[str, Any]]) -> Envelope:
    """Per axis the largest over the logs (the first log of a tie)."""
    values: dict[str, FloatArray] = {}
    t_peak: dict[str, FloatArray] = {}
    worst: dict[str, list[str]] = {}
    for key in KEYS:
        table = np.array([[js[key][a] for a in AXES] for js in results], np.float64)
        times = np.array([[js["t_peak"][key][a] for a in AXES] for js in results], np.float64)
        best = np.argmax(table, axis=0)
        cols = np.arange(len(AXES))
        values[key], t_peak[key] = table[best, cols], times[best, cols]
        worst[key] = [str(results[i]["log"]) for i in best]
    return values["x0_max"], values["xdot0_max"], t_peak, worst


def _complete_tails(
    good: list[Outcome], options: ErrorsOptions, pool: Any, jobs_list: list[Job]
) -> list[Outcome]:
    """``good`` with the logs whose tail may not hold all of their samples among the pool's
    largest read again for as many as the pool needs."""
    assert options.percentile is not None
    need = _needed(sum(int(o.result["tail"]["samples"]) for o in good if o.result), options)
    short = [i for i, o in enumerate(good) if _short(o, good, need)]
    if not short:
        return good
    again = replace(options, tail=need)
    by_log = {job.log: job for job in jobs_list}
    redo = [replace(by_log[good[i].log], params=again, options_key=None) for i in short]
    out = list(good)
    for k, outcome in pool.run(run_job, redo):
        if isinstance(outcome, Outcome) and outcome.ok:
            out[short[k]] = replace(outcome, cached=good[short[k]].cached)
    return out


def _needed(samples: int, options: ErrorsOptions) -> int:
    """The pool's largest samples its percentile depends on (numpy's linear interpolation
    between the order statistics at ``floor(h)`` and the next, ``h = (N - 1) P / 100``)."""
    assert options.percentile is not None
    return samples - math.floor(_virtual_index(samples, options.percentile))


def _virtual_index(samples: int, percentile: float) -> float:
    """Where the percentile lies among the ascending samples (numpy's ``linear`` method)."""
    return (samples - 1) * (percentile / 100.0)


def _lerp(a: float, b: float, gamma: float) -> float:
    """numpy's interpolation between two order statistics, to the same rounding."""
    diff = b - a
    return b - diff * (1 - gamma) if gamma >= 0.5 else a + diff * gamma


def _short(outcome: Outcome, good: list[Outcome], need: int) -> bool:
    """Whether ``outcome``'s tail left out samples that may be among the pool's ``need``
    largest on some axis: its smallest sent is above the pool's ``need``-th largest sent."""
    tail = outcome.result["tail"] if outcome.result else None
    if tail is None or tail["rows"] >= tail["samples"]:
        return False
    for key in KEYS:
        for j in range(len(AXES)):
            pooled = np.concatenate(
                [np.asarray(o.result["tail"][key][j]["values"]) for o in good if o.result]
            )
            if len(pooled) < need:
                return True
            threshold = np.partition(pooled, len(pooled) - need)[len(pooled) - need]
            if min(tail[key][j]["values"]) > threshold:
                return True
    return False


def _pooled(good: list[Outcome], percentile: float) -> Envelope:
    """The ``percentile`` of the pooled samples per axis from the logs' tails, its time (that
    of the smallest sample at or above it, as for one log) and its log."""
    total = sum(int(o.result["tail"]["samples"]) for o in good if o.result)
    h = _virtual_index(total, percentile)
    lo = math.floor(h)
    need = total - lo
    values: dict[str, FloatArray] = {}
    t_peak: dict[str, FloatArray] = {}
    worst: dict[str, list[str]] = {}
    for key in KEYS:
        value, when, where = np.zeros(len(AXES)), np.zeros(len(AXES)), []
        for j in range(len(AXES)):
            vals, times, owners = [], [], []
            for k, o in enumerate(good):
                assert o.result is not None
                column = o.result["tail"][key][j]
                vals.append(np.asarray(column["values"], np.float64))
                times.append(np.asarray(column["t"], np.float64))
                owners.append(np.full(len(column["values"]), k))
            v, t, owner = np.concatenate(vals), np.concatenate(times), np.concatenate(owners)
            order = np.argsort(-v, kind="stable")[:need]  # the need largest, descending
            top = v[order]
            at_lo = top[need - 1]  # ascending index lo
            at_hi = top[need - 2] if need >= 2 else at_lo  # ascending index lo + 1
            value[j] = _lerp(at_lo, at_hi, h - lo) if lo + 1 < total else at_lo
            above = np.where(v >= value[j], v, np.inf)
            pick = int(np.argmin(above))
            when[j] = t[pick]
            where.append(str(good[int(owner[pick])].result["errors"]["log"]))  # type: ignore[index]
        values[key], t_peak[key], worst[key] = value, when, where
    return values["x0_max"], values["xdot0_max"], t_peak, worst
