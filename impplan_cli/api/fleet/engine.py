"""The one way many logs are worked on at once: Dask's ``distributed``, or this process.

:func:`open_pool` gives a :class:`Pool` with one method, :meth:`Pool.run`: ``func`` over items,
results as they finish. Behind it, one of:

- this process, one item after the other: one job (``jobs=1``), or a single item; nothing of
  Dask is imported;
- a ``distributed.LocalCluster`` of ``jobs`` worker processes (one thread each: the readers
  and the math hold the GIL in part), started and shut down with the run, its dashboard off.
  Where the platform has it, the workers are forked from a ``forkserver`` that has imported
  Dask, numpy and the modules the command's work needs once (:func:`_start_method`): a
  worker is up in a fraction of the second an interpreter of its own takes to start and
  import them. The cluster starts in the background (:class:`StartingPool`): until its
  workers are up, the items run in this process, so that the start's second or two is not
  lost;
- a running Dask scheduler at ``scheduler`` (``tcp://host:8786``), whatever started it:
  ``dask scheduler`` and ``dask worker``, dask-jobqueue (SLURM, PBS), dask-kubernetes.

The last two are the same code: a ``Client`` and ``submit``. Items go to the workers in small
batches (:func:`batch_size`), so that a fleet of short logs does not pay the scheduler's
per-task cost for each log. A worker that dies has its batches run again elsewhere (Dask's
own retries); a batch whose workers keep dying is reported as failed with
:class:`WorkerDied` in place of its results.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import uuid
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from impplan_cli.errors import ConfigError, InputError

CONNECT_TIMEOUT_S = 10.0
"""How long a scheduler is tried before it counts as unreachable, s."""

WORKERS_TIMEOUT_S = 60.0
"""How long a scheduler without workers is waited on for its first, s."""

PARALLEL_MIN_S = 15.0
"""Without ``--jobs``, local processes are started only for work estimated to take at least
this long in this process, s. The cluster is up in about 0.4 s (its workers forked from a
preloaded server, the items meanwhile run here), but its processes spend about 2 s of CPU
starting, joining and shutting down, and the reader here already keeps a second core busy
part of the time: on two cores, ``--jobs 2`` loses on 4 s of work (1.2x ``--jobs 1``) and wins
from about 15 s (0.93x on 19 s; ``make bench``, docs/fleet.md)."""

WORK_S = {"errors": (0.01, 0.005), "identify": (0.1, 0.015), "replay": (0.4, 0.05)}
"""Work in this process by command, s: per log and per MB of log (measured warm on two cores:
``errors`` reads 10 MCAP logs of 600 s, 70 MB each, in 0.35 s a log and 1 000 logs of 0.5 s
in 9 ms a log; ``identify`` the paper's design in 0.66 s as a 38 MB MCAP and 0.45 s as a 232
MB bag; ``replay`` with two comparisons 0.4-1.1 s for the sample logs): what
:func:`estimate_s` sums. A bag, uncompressed, reads faster per MB than an MCAP: the estimate
is an MCAP's."""

MAX_BATCH = 16
"""Items per task at most."""

TASKS_PER_WORKER = 8
"""Batches are made small enough that each worker gets about this many (load balance)."""


def _dask() -> Any:
    """The ``distributed`` package (imported when a run needs it; it has no type hints)."""
    import distributed

    return distributed


def default_jobs() -> int:
    """The cores this process may run on (``--jobs``'s default)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def estimate_s(logs: Sequence[str | os.PathLike[str]], kind: str) -> float:
    """How long ``kind`` (a key of :data:`WORK_S`) would take over ``logs`` in this process,
    s, from their number and sizes (a bag folder's files summed); inf when a log is not a
    local file (a URL) or cannot be sized, so that such work goes to the workers."""
    per_log, per_mb = WORK_S[kind]
    total = 0
    for log in logs:
        path = os.fspath(log)
        try:
            if os.path.isdir(path):
                total += sum(e.stat().st_size for e in os.scandir(path) if e.is_file())
            else:
                total += os.stat(path).st_size
        except OSError:
            return math.inf
    return len(logs) * per_log + total / 1e6 * per_mb


def batch_size(items: int, workers: int) -> int:
    """Items per task: about :data:`TASKS_PER_WORKER` tasks per worker, 1 to :data:`MAX_BATCH`."""
    return max(1, min(MAX_BATCH, math.ceil(items / (max(1, workers) * TASKS_PER_WORKER))))


@dataclass(frozen=True)
class WorkerDied:
    """What an item gives when the workers that ran it kept dying (a crash of the reader, the
    memory limit). ``message`` is its one line."""

    message: str


class Pool:
    """Runs a function over items in this process; the Dask pools run it on workers."""

    where = "in this process"
    """Where the work runs, for messages."""

    workers = 1
    """Workers working (1 in this process)."""

    def run(self, func: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """``(index, func(items[index]))`` for every item, in the order they finish.

        ``func`` must be a module-level function and the items and results picklable (they
        travel to and from the workers); ``func`` handles its own expected errors.
        """
        for i, item in enumerate(items):
            yield i, func(item)


def run_batch(func: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    """``func`` over ``items``, on a worker: one task's work (the worker's memory set as the
    command line's first, :func:`impplan_cli.memory.prefer_base_pages`)."""
    _prepare_worker()
    return [func(item) for item in items]


_PREPARED: list[bool] = []


def _prepare_worker() -> None:
    """Once per worker process: the memory settings of the command line, whose absence (and
    Dask's own eager trimming of the heap) costs a worker several times the reading time on
    VMs that report free pages."""
    if not _PREPARED:
        from impplan_cli.memory import prefer_base_pages

        prefer_base_pages()
        _PREPARED.append(True)


def worker_version() -> str:
    """The impplan version a worker imports (checked against the client's)."""
    from impplan_cli import __version__

    return __version__


class DaskPool(Pool):
    """A ``distributed.Client``: of a LocalCluster it started, or of a running scheduler."""

    def __init__(self, client: Any, where: str) -> None:
        self.client = client
        self.where = where
        self.workers = max(1, len(client.scheduler_info().get("workers", {})))

    def run(self, func: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        size = batch_size(len(items), self.workers)
        run_id = uuid.uuid4().hex[:12]
        futures = {}
        for start in range(0, len(items), size):
            future = self.client.submit(
                run_batch,
                func,
                list(items[start : start + size]),
                key=f"impplan-{getattr(func, '__name__', 'task')}-{run_id}-{start}",
                pure=False,
            )
            futures[future] = start
        try:
            for future in _dask().as_completed(list(futures), loop=self.client.loop):
                start = futures.pop(future)
                results = _batch_results(future, min(size, len(items) - start))
                future.release()
                for offset, result in enumerate(results):
                    yield start + offset, result
        finally:
            if futures:  # stopped early (Ctrl-C, an error): nothing left running
                self.client.cancel(list(futures))


def _batch_results(future: Any, count: int) -> list[Any]:
    """A finished task's results, or :class:`WorkerDied` for each of its items."""
    try:
        results = future.result()
    except _dask().KilledWorker as err:
        died = WorkerDied(
            f"the worker processes running it died {err.allowed_failures} times (a crash of "
            "the reader, or the workers' memory limit)"
        )
        return [died] * count
    assert isinstance(results, list)
    assert len(results) == count
    return results


@contextmanager
def quiet_dask() -> Iterator[None]:
    """Dask's own log lines stay off the terminal (a worker restarting, a slow event loop):
    what a run shows is one line per bad log."""
    loggers = [logging.getLogger(name) for name in ("distributed", "tornado", "asyncio")]
    levels = [log.level for log in loggers]
    for log in loggers:
        log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for log, level in zip(loggers, levels, strict=True):
            log.setLevel(level)


@contextmanager
def open_pool(
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    items: int = 2,
    work_s: float = math.inf,
    preload: Sequence[str] = (),
) -> Iterator[Pool]:
    """The pool that runs ``items`` items with ``jobs`` local processes or on ``scheduler``.

    Args:
        jobs: Local worker processes (default: :func:`default_jobs`, or this process for
            work shorter than :data:`PARALLEL_MIN_S`); 1 runs in this process.
        scheduler: Address of a running Dask scheduler (``tcp://host:8786``); ``jobs`` is then
            not used: the scheduler's workers are the jobs.
        items: How many items will be run: a single one runs in this process (no cluster is
            worth starting for it) unless a scheduler is given.
        work_s: The work's estimated time in this process (:func:`estimate_s`), s; it decides
            only when ``jobs`` is not given.
        preload: Modules the work imports, imported once before local workers are forked
            (the first local cluster of this process decides them).

    Raises:
        ConfigError: ``jobs`` < 1. InputError: a scheduler that cannot be reached, has no
            workers, or whose workers run another impplan.
    """
    if jobs is not None and jobs < 1:
        raise ConfigError("--jobs must be at least 1", value=jobs)
    if scheduler is not None:
        with quiet_dask(), _remote(scheduler) as pool:
            yield pool
        return
    if jobs is None:
        jobs = default_jobs() if work_s >= PARALLEL_MIN_S else 1
    if jobs == 1 or items <= 1:
        yield Pool()
        return
    with quiet_dask(), _local(min(jobs, items), preload) as pool:
        yield pool


PRELOAD = ("impplan_cli.api.fleet.engine", "impplan_cli.api.fleet.jobs")
"""Modules every local worker imports before its first task."""


def _start_method(preload: Sequence[str]) -> str:
    """How local workers are started: ``forkserver`` where the platform has it, the server
    importing Dask, :data:`PRELOAD` and ``preload`` once (the first call of this process
    decides: a running server keeps its modules), else ``spawn`` (Dask's default: a new
    interpreter per worker)."""
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return "spawn"
    if not _PRELOAD_SET:
        import dask

        utils = _dask().utils  # imported first: its defaults are not to be undone on exit
        with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}):
            context = utils.get_mp_context()  # sets Dask's preloads, once
        context.set_forkserver_preload(["distributed", *PRELOAD, *preload])  # ours instead
        _PRELOAD_SET.append(True)
    return "forkserver"


_PRELOAD_SET: list[bool] = []


@contextmanager
def _local(workers: int, preload: Sequence[str] = ()) -> Iterator[Pool]:
    import dask

    _dask()
    method = _start_method(preload)
    with (
        dask.config.set({"distributed.worker.multiprocessing-method": method}),
        _local_cluster(workers) as pool,
    ):
        yield pool


@contextmanager
def _local_cluster(workers: int) -> Iterator[Pool]:
    pool = StartingPool(workers)
    try:
        yield pool
    finally:
        pool.close()


class StartingPool(Pool):
    """A local cluster started in the background: until its workers are up, :meth:`run` works
    in this process, item after item, and hands what is left to the workers when they are.

    Work shorter than the cluster's start (1-2 s here) is done by the time it would have
    begun, and longer work gains the start's time: the items are the same either way.
    """

    def __init__(self, workers: int) -> None:
        import threading

        self.workers = workers
        self.where = f"on {workers} local worker processes"
        self._cluster: Any = None
        self._client: Any = None
        self._failed: BaseException | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._start, name="impplan-cluster", daemon=True)
        self._thread.start()

    def _start(self) -> None:
        try:
            dask = _dask()
            with warnings.catch_warnings():  # the scheduler's health page on another port
                warnings.filterwarnings("ignore", message="Port .* is already in use")
                self._cluster = dask.LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    silence_logs=logging.CRITICAL,
                )
            self._client = dask.Client(self._cluster, set_as_default=False)
        except BaseException as err:  # given to the thread that waits for the workers
            self._failed = err
        finally:
            self._ready.set()

    def wait(self) -> None:
        """Wait until the workers are up: every item then goes to them.

        Raises:
            The error that stopped the cluster's start.
        """
        self._ready.wait()
        if self._failed is not None:
            raise self._failed

    def run(self, func: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        done = 0
        while done < len(items) and not self._ready.is_set():
            yield done, func(items[done])
            done += 1
        if done == len(items):
            return
        self.wait()
        rest = DaskPool(self._client, self.where)
        for i, result in rest.run(func, items[done:]):
            yield done + i, result

    def close(self) -> None:
        """Shut the cluster down (once it has started: its start is waited for)."""
        try:
            self._thread.join()
        except BaseException:  # Ctrl-C while waiting: close what did start, quietly
            _abandon_clusters()
            raise
        for part in (self._client, self._cluster):
            if part is not None:
                with contextlib.suppress(Exception):  # a worker already gone, Ctrl-C twice
                    part.close()
        if self._cluster is None and self._failed is not None:
            _abandon_clusters()


def _abandon_clusters() -> None:
    """Close the local clusters whose start was cut short, and keep Dask from closing them again
    at exit (its own attempt asserts on a worker that never started, with a traceback); their
    worker processes are daemons, ended with this process."""
    from distributed.deploy.spec import SpecCluster

    for cluster in list(SpecCluster._instances):
        with contextlib.suppress(BaseException):
            cluster.close(timeout=5)
        cluster.shutdown_on_close = False


@contextmanager
def _remote(address: str) -> Iterator[Pool]:
    try:
        # A malformed address is refused before a Client is made: one whose start failed on
        # it closes at exit, waits 20 s for a loop that never ran and prints a traceback.
        from distributed.comm.addressing import resolve_address

        resolve_address(address)
        client = _dask().Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        raise InputError(
            "cannot reach the Dask scheduler",
            value=f"{address}: {_reason(err)}",
            hint="give it as tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786"
            if isinstance(err, ValueError)
            else "start one with `dask scheduler` (and workers with `dask worker ADDRESS`), "
            "or check the address and port",
        ) from None
    try:
        try:
            client.wait_for_workers(1, timeout=WORKERS_TIMEOUT_S)
        except (OSError, TimeoutError) as err:
            raise InputError(
                "the Dask scheduler has no workers",
                value=f"{address}, none after {WORKERS_TIMEOUT_S:g} s ({_reason(err)})",
                hint="start workers with `dask worker ADDRESS`",
            ) from None
        _check_versions(client, address)
        yield DaskPool(client, f"on the workers of the Dask scheduler at {address}")
    finally:
        with contextlib.suppress(Exception):
            client.close()


def _check_versions(client: Any, address: str) -> None:
    """Every worker imports the same impplan as this process (its tasks are its functions)."""
    from impplan_cli import __version__

    try:
        versions = client.run(worker_version)
    except Exception as err:  # the workers cannot unpickle impplan's functions
        raise InputError(
            "the Dask workers cannot run impplan",
            value=f"{address}: {_reason(err)}",
            hint="install impplan on every worker (the same version as here)",
        ) from None
    other = {w: v for w, v in versions.items() if v != __version__}
    if other:
        raise InputError(
            f"Dask workers run another impplan than this one ({__version__})",
            value=", ".join(f"{w}: {v}" for w, v in sorted(other.items())),
            hint="install the same impplan version on every worker",
        )


def _reason(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__
