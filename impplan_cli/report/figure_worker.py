"""The replay figures drawn by forked processes, beside the replay.

``impplan replay -o`` starts a :class:`FigureWorker` before it replays: a forked process that
imports matplotlib and makes the report's figure (:class:`.replay_figures.FigureDrawer`) on
the second core while the replay computes on the first. Sent the figures (each
:class:`.replay_figure_data.AxisFigure` is a few thousand points, whatever the log's length),
it forks once more and the two processes draw half the axes each into the report's
temporary folder, saying which axis each file pair is written for.

The worker costs CPU time (0.3 to 1 s more for the demo's replays: a second process's first
figure and text measurements, copy-on-write page faults), so it pays only when the cores are
not all taken: by default (``IMPPLAN_FIGURE_PROCESSES`` unset) it is started while the load
average over the last minute is below twice the cores (:func:`cores_free`; on two cores at a
load of 2.5 it made ``replay -o`` 1.5 s faster on two sample logs of three, at 8 it made it
0.2 to 1 s slower); ``IMPPLAN_FIGURE_PROCESSES=1`` always forks, ``0`` never.
Where ``os.fork`` is missing or on one core there is no worker; any
figure a worker did not write is drawn by the caller (which then raises the error, if it was
one).
"""

from __future__ import annotations

import contextlib
import os
import pickle
import select
import signal
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from impplan_cli.report.replay_figure_data import AxisFigure
    from impplan_cli.signals.series import ProgressCallback

ENV = "IMPPLAN_FIGURE_PROCESSES"
"""``1``: always draw the figures by forked processes where possible; ``0``: in the command's
own process; unset: by forked processes unless the cores are all taken."""


def _cores() -> int:
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def available() -> bool:
    """Whether figures can be drawn by forked processes here: ``os.fork`` (not on Windows;
    not used on macOS, where forking a process that has loaded system frameworks is unsafe),
    two cores or more, and ``IMPPLAN_FIGURE_PROCESSES`` not ``0``."""
    if os.environ.get(ENV, "").strip() == "0" or not hasattr(os, "fork"):
        return False
    return sys.platform != "darwin" and _cores() >= 2


def cores_free() -> bool:
    """Whether the load average over the last minute is below twice the cores: the worker's
    process gets its share of a core, and more than its extra CPU time back."""
    try:
        load = os.getloadavg()[0]
    except OSError:
        return True
    return load < 2.0 * _cores()


def wanted() -> bool:
    """Whether ``replay -o`` draws by forked processes: :func:`available`, and
    ``IMPPLAN_FIGURE_PROCESSES=1`` or the cores not all taken (:func:`cores_free`)."""
    if not available():
        return False
    return os.environ.get(ENV, "").strip() == "1" or cores_free()


class FigureWorker:
    """A forked process that has matplotlib imported and the report's figure made, waiting
    for the figures to draw (:meth:`send`, once; :meth:`collect`)."""

    def __init__(self) -> None:
        jobs_r, jobs_w = os.pipe()
        replies_r, replies_w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the worker: never returns into the caller's code
            code = 1
            try:
                # the command's handlers are not the worker's: a signal just ends it (the
                # command, told too, removes its outputs being written)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                os.setpgid(0, 0)  # its own group, with its helper: ended together
                os.close(jobs_w)
                os.close(replies_r)
                code = _serve(jobs_r, replies_w)
            except BaseException:  # the caller draws what is missing
                pass
            finally:
                os._exit(code)
        os.close(jobs_r)
        os.close(replies_w)
        with contextlib.suppress(OSError):  # as the worker does: whichever runs first
            os.setpgid(pid, pid)
        self.pid: int | None = pid
        self._finished = False
        self._jobs: int | None = jobs_w
        self._replies: int | None = replies_r
        self._total = 0

    def send(self, figures: list[AxisFigure], folder: Path) -> None:
        """Have ``figures`` drawn into ``folder`` (PNG and SVG each), while the caller goes
        on; :meth:`collect` waits for them. Once."""
        self._total = len(figures)
        if self._jobs is None:
            return
        try:
            payload = memoryview(pickle.dumps((str(folder), figures), pickle.HIGHEST_PROTOCOL))
            while payload:
                payload = payload[os.write(self._jobs, payload) :]
        except OSError:  # the worker is gone: nothing will come back
            pass
        finally:
            os.close(self._jobs)
            self._jobs = None

    def collect(self, progress: ProgressCallback | None = None) -> set[str]:
        """Wait for the figures :meth:`send` gave; the axes whose files were written (all of
        them, unless a process failed). ``progress(done, total)`` as they are."""
        done: set[str] = set()
        pending = b""
        while self._replies is not None and (chunk := os.read(self._replies, 4096)):
            pending += chunk
            *lines, pending = pending.split(b"\n")
            for line in lines:
                word, _, axis = line.decode().partition(" ")
                if word == "ok":
                    done.add(axis)
                    if progress is not None:
                        progress(len(done), self._total)
        self._finished = True
        self.close()
        return done

    def close(self) -> None:
        """End the worker and its helper (at once, unless they have answered for every
        figure) and reap it."""
        if self._jobs is not None:
            os.close(self._jobs)
            self._jobs = None
        if self.pid is not None and not self._finished:
            try:
                os.killpg(self.pid, signal.SIGKILL)
            except OSError:
                with contextlib.suppress(OSError):
                    os.kill(self.pid, signal.SIGKILL)
        if self._replies is not None:
            os.close(self._replies)
            self._replies = None
        if self.pid is not None:
            with contextlib.suppress(ChildProcessError):
                os.waitpid(self.pid, 0)
            self.pid = None


@contextlib.contextmanager
def figure_worker(enabled: bool = True) -> Iterator[FigureWorker | None]:
    """A :class:`FigureWorker` for the block (``None`` when not ``enabled`` or not
    :func:`wanted`), ended and reaped when the block ends, however it ends."""
    worker = FigureWorker() if enabled and wanted() else None
    try:
        yield worker
    finally:
        if worker is not None:
            worker.close()


def _read_all(fd: int) -> bytes:
    chunks = []
    while chunk := os.read(fd, 1 << 16):
        chunks.append(chunk)
    os.close(fd)
    return b"".join(chunks)


def _serve(jobs: int, replies: int) -> int:
    """The worker's work: make the figure, wait for the figures, draw half of them and have
    a forked helper draw the other half. Exit status 0 once all are answered."""
    from impplan_cli.report.replay_figures import FigureDrawer

    drawer = FigureDrawer()
    drawer.warm_up()
    if not select.select([jobs], [], [], 0)[0]:  # the replay not done: use the wait
        drawer.rehearse()
    data = _read_all(jobs)
    if not data:  # the caller ended without figures to draw
        return 0
    folder, figures = pickle.loads(data)  # from the process that forked this one
    half = (len(figures) + 1) // 2
    try:
        helper: int | None = os.fork()
    except OSError:
        helper = None
    mine = figures if helper is None else figures[half:] if helper == 0 else figures[:half]
    for figure in mine:
        try:
            drawer.write(figure, Path(folder))
            os.write(replies, f"ok {figure.axis}\n".encode())
        except Exception:  # the caller draws it again, and raises
            os.write(replies, f"failed {figure.axis}\n".encode())
    if helper:
        with contextlib.suppress(ChildProcessError):
            os.waitpid(helper, 0)
    return 0
