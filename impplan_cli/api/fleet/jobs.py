"""One log's work on a worker: fetch it when it is a URL, look it up in the cache, else compute
it, and turn a bad log into its one line.

What travels back to the client is an :class:`Outcome`: the log's result as JSON (a summary,
never its series) and the few files a report needs, so that the client's memory does not grow
with the fleet's size.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from impplan_cli.api.fleet.cache import Cache, content_digest, entry_key
from impplan_cli.errors import ImpplanError

Work = Callable[[str, str, Any], tuple[dict[str, Any], dict[str, bytes]]]
"""``work(log, local_path, params) -> (result JSON, files)``: a module-level function."""


@dataclass(frozen=True)
class Job:
    """A log and what to do with it.

    Attributes:
        log: The log as given (a path or a URL).
        work: What to compute (:data:`Work`).
        params: Its options (picklable).
        cache: The cache folder, or None.
        options_key: The digest of the options (:func:`.cache.options_digest`), with a cache.
    """

    log: str
    work: Work
    params: Any
    cache: str | None = None
    options_key: str | None = None


@dataclass(frozen=True)
class Outcome:
    """What a job gives back.

    Attributes:
        log: The log as given.
        result: Its result's JSON, or None when it failed.
        files: Files of its result (a report's pages), by relative name.
        error: The one-line error of a log that failed.
        internal: The error is impplan's own (a bug, exit 3), not the log's.
        cached: The result came from the cache.
    """

    log: str
    result: dict[str, Any] | None = None
    files: Mapping[str, bytes] = field(default_factory=dict)
    error: str | None = None
    internal: bool = False
    cached: bool = False

    @property
    def ok(self) -> bool:
        """The log gave a result."""
        return self.result is not None


def run_job(job: Job) -> Outcome:
    """Do ``job`` (on a worker, or in this process); never raises for the log's sake."""
    from impplan_cli.logs.discover import local_log

    try:
        with local_log(job.log) as path:
            cache = Cache(job.cache) if job.cache is not None else None
            key = None
            if cache is not None and job.options_key is not None:
                key = entry_key(content_digest(path), job.options_key)
                if (hit := cache.get(key)) is not None:
                    result, entry = hit
                    files = {
                        str(p.relative_to(entry)): p.read_bytes()
                        for p in sorted(entry.rglob("*"))
                        if p.is_file() and p.name != "result.json"
                    }
                    return Outcome(job.log, result=result, files=files, cached=True)
            result, files = job.work(job.log, path, job.params)
            if cache is not None and key is not None:
                cache.put(key, result, files)
            return Outcome(job.log, result=result, files=files)
    except ImpplanError as err:
        return Outcome(job.log, error=named(job.log, err.message))
    except MemoryError:
        return Outcome(job.log, error=f"{job.log}: out of memory reading it")
    except Exception as err:  # a bug: reported with the log, as the boundary would
        last = traceback.extract_tb(err.__traceback__)[-1]
        where = f"{last.filename.rsplit('/', 1)[-1]}:{last.lineno}"
        return Outcome(
            job.log,
            error=f"{job.log}: internal error ({type(err).__name__}: {err}, at {where}); "
            "rerun with --debug on this log alone and report it",
            internal=True,
        )


def named(log: str, message: str) -> str:
    """``message`` led by the log's name, unless it names a file already."""
    if message.startswith(log) or ": " in message.split(" (")[0]:
        return message
    return f"{log}: {message}"
