"""``impplan replay`` over many logs against one schedule: :func:`replay_many`.

Each log is :func:`impplan_cli.api.replay.replay_log`'s, run where the work runs
(:mod:`.engine`); what comes back is its ``summary.json`` and, for a report, its own page (the
single-log report: ``report.html``, figures, ``summary.json``), which the client writes into the
report folder as it arrives and then forgets. The verdict is the logs': a fleet passes when
every log does.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impplan_cli.api.fleet.cache import Cache, file_digests, options_digest
from impplan_cli.api.fleet.engine import WorkerDied, estimate_s, open_pool
from impplan_cli.api.fleet.jobs import Job, Outcome, run_job
from impplan_cli.api.replay_inputs import Contact
from impplan_cli.core.planning.planner import Limits
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.errors import ConfigError, InputError
from impplan_cli.naming import AXES
from impplan_cli.report.jsonout import json_object
from impplan_cli.signals.profile import Profile, SignalSpec

ProgressCallback = Callable[[int, int], None]
"""``callback(logs done, logs in all)``."""

PAGES = "logs"
"""The report's folder of per-log pages."""


@dataclass(frozen=True)
class ReplayOptions:
    """:func:`impplan_cli.api.replay.replay_log`'s options, the same for every log; the
    schedule as a file (each worker reads it once) or as a :class:`Schedule`."""

    schedule: Schedule | str
    schedule_path: str | None = None
    schedule_digest: str | None = None
    profile: Profile | str | Path | None = None
    overrides: tuple[tuple[str, SignalSpec], ...] = ()
    d_intrinsic: tuple[float, ...] | None = None
    logged_gains: str | None = None
    compare: tuple[str, ...] = ()
    contacts: tuple[Contact, ...] = ()
    limits: Limits | None = None
    reconstruction: str = "savgol"
    window: int = 21
    min_fit: float | None = None
    start_s: float | None = None
    end_s: float | None = None
    distro: str = "humble"
    msg_dirs: tuple[str | Path, ...] = ()
    report: bool = False
    strict: bool = False

    def cache_key(self) -> str:
        """The digest of these options for the cache (files by their content)."""
        from impplan_cli import __version__

        profile: Any = self.profile
        if isinstance(profile, (str, Path)):
            profile = {"file": file_digests([profile])[0]}
        elif profile is not None:
            profile = repr(profile)
        schedule: Any = self.schedule_digest
        if isinstance(self.schedule, Schedule):
            schedule = _schedule_digest(self.schedule)
        options = {
            "schedule": schedule,
            "schedule_path": self.schedule_path,
            "profile": profile,
            "overrides": repr(list(self.overrides)),
            "d_intrinsic": self.d_intrinsic,
            "logged_gains": self.logged_gains,
            "compare": list(self.compare),
            "contacts": repr(list(self.contacts)),
            "limits": None if self.limits is None else self.limits.to_json(),
            "reconstruction": self.reconstruction,
            "window": self.window,
            "min_fit": self.min_fit,
            "span": [self.start_s, self.end_s],
            "distro": self.distro,
            "msg_dirs": file_digests(list(self.msg_dirs)),
            "report": self.report,
            "strict": self.strict,
        }
        return options_digest("replay", options, __version__)


def _schedule_digest(schedule: Schedule) -> str:
    """SHA-256 of a schedule in memory: its samples and its inputs."""
    import hashlib
    import json

    digest = hashlib.sha256(json.dumps(schedule.inputs, sort_keys=True, default=str).encode())
    for array in (schedule.t, schedule.m, schedule.b, schedule.d, schedule.k, schedule.d_total):
        digest.update(b"-" if array is None else np.ascontiguousarray(array).tobytes())
    digest.update(repr((schedule.ts, schedule.d_intrinsic, schedule.constraint)).encode())
    return digest.hexdigest()


@functools.lru_cache(maxsize=4)
def _read_schedule(path: str, digest: str | None) -> Schedule:
    """A schedule file, read once per worker process (``digest`` tells versions apart)."""
    from impplan_cli.files.schedule_read import read_schedule

    del digest
    return read_schedule(path)


def replay_work(
    log: str, path: str, options: ReplayOptions
) -> tuple[dict[str, Any], dict[str, bytes]]:
    """One log's ``summary.json`` and, for a report, its page's files, on a worker."""
    import tempfile

    from impplan_cli.api.replay import replay_log

    schedule = options.schedule
    if not isinstance(schedule, Schedule):
        schedule = _read_schedule(schedule, options.schedule_digest)
    result = replay_log(
        path,
        schedule,
        schedule_path=options.schedule_path,
        profile=options.profile,
        overrides=options.overrides,
        d_intrinsic=None if options.d_intrinsic is None else list(options.d_intrinsic),
        logged_gains=options.logged_gains,
        compare=options.compare,
        contacts=options.contacts,
        limits=options.limits,
        reconstruction=options.reconstruction,
        window=options.window,
        min_fit=options.min_fit,
        start_s=options.start_s,
        end_s=options.end_s,
        distro=options.distro,
        msg_dirs=options.msg_dirs,
        strict=options.strict,
    )
    summary = result.to_json()
    summary["inputs"]["log"] = log  # a URL's, not its temporary copy's
    files: dict[str, bytes] = {}
    if options.report:
        from impplan_cli.report.replay_report import write_report

        with tempfile.TemporaryDirectory(prefix="impplan-page-") as scratch:
            page = Path(scratch) / "page"
            write_report(result, page, force=True)
            files = {
                p.relative_to(page).as_posix(): p.read_bytes()
                for p in sorted(page.rglob("*"))
                if p.is_file()
            }
    return {"summary": summary}, files


@dataclass(frozen=True)
class FleetReplay:
    """The verdicts of many logs replayed under one schedule.

    Attributes:
        schedule: The schedule's file (or ``<schedule>``).
        logs: Each log's ``summary.json`` (:meth:`impplan_cli.api.replay.ReplayResult.to_json`)
            with ``page``, its page in the report, in the order found.
        failed: ``(log, one-line error)`` of each log that gave no verdict.
        internal: Logs whose failure is impplan's own (a bug), among ``failed``.
        report: The report's ``report.html``, when one was written.
        cache: ``{"folder", "hits", "computed"}`` with a cache, else None.
        where: Where the work ran.
    """

    schedule: str
    logs: tuple[dict[str, Any], ...]
    failed: tuple[tuple[str, str], ...]
    internal: tuple[str, ...] = ()
    report: Path | None = None
    cache: dict[str, Any] | None = None
    where: str = "in this process"

    def __repr__(self) -> str:
        return (
            f"FleetReplay({len(self.logs)} logs, {self.passed_count} passed, "
            f"{len(self.failed)} failed to read; {'passed' if self.passed else 'failed'})"
        )

    @property
    def passed_count(self) -> int:
        """Logs whose every check passed."""
        return sum(1 for s in self.logs if s["pass"])

    @property
    def passed(self) -> bool:
        """Every log that gave a verdict passed (and at least one did)."""
        return bool(self.logs) and self.passed_count == len(self.logs)

    @property
    def verdict(self) -> str:
        """The fleet's verdict: ``fail`` if a log failed, else ``inconclusive`` if one was,
        else ``pass`` (each log's verdict as its single-log replay gives it)."""
        verdicts = {s.get("verdict", "pass" if s["pass"] else "fail") for s in self.logs}
        return next((v for v in ("fail", "inconclusive") if v in verdicts), "pass")

    def axes(self) -> dict[str, dict[str, Any]]:
        """Per axis over the logs: pass, the least margin and its log, the largest replayed
        error and its log, violations and failing logs."""
        out = {}
        for axis in AXES:
            rows = [(s["inputs"]["log"], s["axes"][axis]) for s in self.logs]
            margins = [(r["worst_margin"], log) for log, r in rows if r["worst_margin"] is not None]
            peaks = [(r["max_abs_error"], log) for log, r in rows if r["max_abs_error"] is not None]
            least = min(margins, key=lambda m: m[0]) if margins else (None, None)
            most = max(peaks, key=lambda m: m[0]) if peaks else (None, None)
            out[axis] = {
                "pass": all(r["pass"] for _, r in rows),
                "worst_margin": least[0],
                "worst_margin_log": least[1],
                "max_abs_error": most[0],
                "max_abs_error_log": most[1],
                "violations": sum(int(r["violations"]) for _, r in rows),
                "logs_failed": sum(1 for _, r in rows if not r["pass"]),
            }
        return out

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``impplan replay LOG... --json`` (and the report's ``summary.json``)."""
        return json_object(
            {
                "pass": self.passed,
                "verdict": self.verdict,
                "schedule": self.schedule,
                "counts": {
                    "logs": len(self.logs) + len(self.failed),
                    "passed": self.passed_count,
                    "not_passed": len(self.logs) - self.passed_count,
                    "bad": len(self.failed),
                },
                "axes": self.axes(),
                "logs": list(self.logs),
                "failed": [{"log": log, "error": error} for log, error in self.failed],
                "cache": self.cache,
            }
        )


def page_names(logs: Sequence[str]) -> list[str]:
    """A folder name per log for its page: its path below the folder all share, ``/`` as
    ``__``, other characters a file name may not hold as ``_``; unique."""
    import os

    try:
        common = os.path.commonpath(list(logs)) if len(logs) > 1 else ""
    except ValueError:
        common = ""
    names, seen = [], set()
    for log in logs:
        rel = os.path.relpath(log, common) if common else os.path.basename(log.rstrip("/"))
        name = re.sub(r"[^A-Za-z0-9._-]+", "_", rel.replace("/", "__")).strip("._") or "log"
        unique, n = name, 2
        while unique in seen:
            unique, n = f"{name}-{n}", n + 1
        seen.add(unique)
        names.append(unique)
    return names


def replay_many(
    logs: Sequence[str | Path],
    schedule: Schedule | str | Path,
    *,
    report: str | Path | None = None,
    force: bool = False,
    profile: Profile | str | Path | None = None,
    overrides: Sequence[tuple[str, SignalSpec]] = (),
    d_intrinsic: Sequence[float] | None = None,
    logged_gains: str | None = None,
    compare: Sequence[str] = (),
    contacts: Sequence[Contact] = (),
    limits: Limits | None = None,
    reconstruction: str = "savgol",
    window: int = 21,
    min_fit: float | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    distro: str = "humble",
    msg_dirs: Sequence[str | Path] = (),
    jobs: int | None = None,
    scheduler: str | None = None,
    cache: str | Path | None = None,
    progress: ProgressCallback | None = None,
    on_failed: Callable[[str, str], None] | None = None,
    strict: bool = False,
) -> FleetReplay:
    """Replay every log under ``schedule`` and check each; optionally one report of all.

    Args:
        logs: Logs, folders to search (:func:`impplan_cli.logs.discover.find_logs`) or URLs.
        schedule: The schedule file (read by each worker: it must be where they see it) or a
            :class:`Schedule` (sent with each batch of logs).
        report: A folder to write: ``report.html`` (the verdicts of all logs), ``summary.json``
            (:meth:`FleetReplay.to_json`) and ``logs/NAME/``, each log's own report.
        force: Replace an existing report folder.
        profile, overrides, d_intrinsic, logged_gains, compare, contacts, limits,
        reconstruction, window, min_fit, start_s, end_s, distro, msg_dirs, strict: As
            :func:`impplan_cli.api.replay.replay_log`, for every log.
        jobs, scheduler, cache, progress, on_failed: As
            :func:`impplan_cli.api.fleet.errors.compute_errors_many`.

    Raises:
        InputError: No logs found, or none gave a verdict; ConfigError: a bad option, cache or
            report folder; InputError: an unreachable scheduler.
    """
    from impplan_cli.api.replay_inputs import check_options, sha256_of
    from impplan_cli.logs.discover import find_logs

    check_options(reconstruction, window, logged_gains, list(compare), contacts)
    schedule_path = None
    if isinstance(schedule, (str, Path)):
        from impplan_cli.files.schedule_read import read_schedule

        read_schedule(schedule)  # a bad schedule is one error, not one per log
        schedule_path = str(schedule)
        target: Schedule | str = str(Path(schedule).resolve())
        digest = sha256_of(Path(schedule))
    elif isinstance(schedule, Schedule):
        target, digest = schedule, None
    else:
        raise ConfigError(
            "schedule must be a Schedule or a schedule file", value=type(schedule).__name__
        )
    options = ReplayOptions(
        target,
        schedule_path,
        digest,
        profile,
        tuple(overrides),
        None if d_intrinsic is None else tuple(float(v) for v in d_intrinsic),
        logged_gains,
        tuple(compare),
        tuple(contacts),
        limits,
        reconstruction,
        window,
        min_fit,
        start_s,
        end_s,
        distro,
        tuple(msg_dirs),
        report is not None,
        strict,
    )
    found = find_logs([str(p) for p in logs])
    for log, error in found.bad:
        if on_failed is not None:
            on_failed(log, error)
    if not found.logs:
        raise InputError(
            "no logs to replay", value="; ".join(e for _, e in found.bad) or "none given"
        )
    store = None
    if cache is not None:
        store = Cache(cache)
        store.check()
    key = options.cache_key() if store is not None else None
    folder = None if store is None else str(store.folder.resolve())
    jobs_list = [Job(log, replay_work, options, folder, key) for log in found.logs]
    pages = page_names(list(found.logs))
    run = _Run(jobs_list, pages, on_failed, progress)
    if report is None:
        run.all(jobs, scheduler, None)
    else:
        from impplan_cli.outputs import atomic_output

        with atomic_output(report, force=force, directory=True) as tmp:
            tmp.mkdir()
            run.all(jobs, scheduler, tmp)
            if run.good:
                _write_fleet_report(tmp, run.result(schedule_path, found.bad, store))
    result = run.result(schedule_path, found.bad, store)
    if not result.logs:
        raise InputError(
            f"none of the {len(jobs_list)} logs gave a verdict",
            value="; ".join(e for _, e in result.failed[:3])
            + (" ..." if len(result.failed) > 3 else ""),
        )
    if report is not None:
        from dataclasses import replace

        result = replace(result, report=Path(report) / "report.html")
    return result


class _Run:
    """The outcomes as they come in: the summaries kept, the pages written and let go."""

    def __init__(
        self,
        jobs: list[Job],
        pages: list[str],
        on_failed: Callable[[str, str], None] | None,
        progress: ProgressCallback | None,
    ) -> None:
        self.jobs, self.pages = jobs, pages
        self.on_failed, self.progress = on_failed, progress
        self.good: dict[int, dict[str, Any]] = {}
        self.bad: dict[int, Outcome] = {}
        self.hits = 0
        self.where = "in this process"

    def all(self, jobs: int | None, scheduler: str | None, folder: Path | None) -> None:
        work = estimate_s([j.log for j in self.jobs], "replay")
        with open_pool(
            jobs=jobs,
            scheduler=scheduler,
            items=len(self.jobs),
            work_s=work,
            preload=("impplan_cli.api.replay", "impplan_cli.api.fleet.replay"),
        ) as pool:
            self.where = pool.where
            for done, (i, outcome) in enumerate(pool.run(run_job, self.jobs), start=1):
                self.take(i, outcome, folder)
                if self.progress is not None:
                    self.progress(done, len(self.jobs))

    def take(self, i: int, outcome: Outcome | WorkerDied, folder: Path | None) -> None:
        log = self.jobs[i].log
        if isinstance(outcome, WorkerDied):
            outcome = Outcome(log, error=f"{log}: {outcome.message}")
        if not outcome.ok or outcome.result is None:
            self.bad[i] = outcome
            if self.on_failed is not None:
                self.on_failed(log, outcome.error or "")
            return
        summary = dict(outcome.result["summary"])
        summary["page"] = None
        if folder is not None and outcome.files:
            _write_page(folder / PAGES / self.pages[i], outcome.files)
            summary["page"] = f"{PAGES}/{self.pages[i]}/report.html"
        self.good[i] = summary
        self.hits += outcome.cached

    def result(
        self, schedule: str | None, found_bad: Sequence[tuple[str, str]], store: Cache | None
    ) -> FleetReplay:
        failed = list(found_bad) + [
            (o.log, o.error or "") for _, o in sorted(self.bad.items(), key=lambda kv: kv[0])
        ]
        return FleetReplay(
            schedule=schedule or "<schedule>",
            logs=tuple(self.good[i] for i in sorted(self.good)),
            failed=tuple(failed),
            internal=tuple(o.log for o in self.bad.values() if o.internal),
            cache=None
            if store is None
            else {
                "folder": str(store.folder),
                "hits": self.hits,
                "computed": len(self.good) - self.hits,
            },
            where=self.where,
        )


def _write_page(folder: Path, files: Mapping[str, bytes]) -> None:
    for name, data in files.items():
        target = folder / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)


def _write_fleet_report(folder: Path, result: FleetReplay) -> None:
    from impplan_cli.report.fleet_report import render_fleet_html
    from impplan_cli.report.jsonout import dumps

    summary = result.to_json()
    (folder / "summary.json").write_text(dumps(summary) + "\n", encoding="utf-8")
    (folder / "report.html").write_text(render_fleet_html(summary), encoding="utf-8")
