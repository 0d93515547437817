"""The replay figures drawn by forked processes: the same files as drawn here, matplotlib
never imported by the command itself, a failed or unused worker ended and reaped, and the
figures drawn here when there is no worker."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.replay import ReplayResult, replay_log
from impplan_cli.api.simulate import simulate
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.naming import AXES
from impplan_cli.report import figure_worker as fw
from impplan_cli.report.replay_figure_data import axis_figure
from impplan_cli.report.replay_report import replay_figure, write_figures, write_report

M = np.array([30.0, 30.0, 30.0, 0.6, 1.6, 1.8])
needs_fork = pytest.mark.skipif(not fw.available(), reason="no fork, or one core")


def _schedule(n: int) -> Schedule:
    return Schedule(
        ts=0.0025,
        t=np.arange(n) * 0.0025,
        m=np.tile(M, (n, 1)),
        b=np.full((n, 6), 0.04),
        d=np.tile([230.0, 230, 230, 19, 36, 38], (n, 1)),
        k=np.tile([440.0, 440, 440, 200, 200, 200], (n, 1)),
    )


@pytest.fixture(autouse=True)
def _always_fork(monkeypatch: pytest.MonkeyPatch) -> None:
    """A worker however busy the machine is (the tests below that ask otherwise say so)."""
    monkeypatch.setenv(fw.ENV, "1")


@pytest.fixture(scope="module")
def push(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("worker")
    log = folder / "push.mcap"
    simulate("push", log, duration_s=16.0)
    schedule = folder / "schedule.json"
    from impplan_cli.files.schedule_write import write_schedule

    write_schedule(_schedule(6401), schedule, force=False)
    return log, schedule


@pytest.fixture(scope="module")
def result(push: tuple[Path, Path]) -> ReplayResult:
    return replay_log(push[0], _schedule(6401), compare=["low"])


def _pixels(path: Path) -> np.ndarray:
    from matplotlib.image import imread

    return np.asarray(imread(path))


def _pid(worker: fw.FigureWorker | None) -> int:
    assert worker is not None
    assert worker.pid is not None
    return worker.pid


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@needs_fork
def test_the_workers_files_are_the_ones_drawn_here(result: ReplayResult, tmp_path: Path) -> None:
    calls: list[tuple[int, int]] = []
    with fw.figure_worker() as worker:
        pid = _pid(worker)
        write_report(
            result, tmp_path / "r", force=False, worker=worker, progress=lambda *c: calls.append(c)
        )
    assert _gone(pid)
    assert sorted(calls) == [(i, 6) for i in range(1, 7)]
    here = tmp_path / "here"
    here.mkdir()
    write_figures(result, here)
    for axis in AXES:
        png = f"replay_{axis}.png"
        np.testing.assert_array_equal(_pixels(tmp_path / "r" / png), _pixels(here / png))
        svg = (tmp_path / "r" / f"replay_{axis}.svg").read_text()
        assert svg.count("<text") == (here / f"replay_{axis}.svg").read_text().count("<text")


def test_a_rehearsed_drawer_writes_the_figures_a_new_one_writes(
    result: ReplayResult, tmp_path: Path
) -> None:
    """The worker rehearses on a made-up figure while it waits: every PNG after it is the
    one a drawer that never rehearsed writes, pixel for pixel, and so is its SVG's text."""
    from impplan_cli.report.replay_figures import FigureDrawer

    rehearsed, plain = FigureDrawer(), FigureDrawer()
    rehearsed.warm_up()
    rehearsed.rehearse()
    for name, drawer in (("rehearsed", rehearsed), ("plain", plain)):
        (tmp_path / name).mkdir()
        for axis in ("x", "y"):
            drawer.write(axis_figure(result, axis), tmp_path / name)
    for axis in ("x", "y"):
        a, b = tmp_path / "rehearsed" / f"replay_{axis}", tmp_path / "plain" / f"replay_{axis}"
        np.testing.assert_array_equal(
            _pixels(a.with_suffix(".png")), _pixels(b.with_suffix(".png"))
        )
        texts = [p.with_suffix(".svg").read_text().count("<text") for p in (a, b)]
        assert texts[0] == texts[1] > 20


@needs_fork
def test_a_dead_worker_leaves_the_figures_to_the_caller(
    result: ReplayResult, tmp_path: Path
) -> None:
    with fw.figure_worker() as worker:
        os.kill(_pid(worker), signal.SIGKILL)
        write_report(result, tmp_path / "r", force=False, worker=worker)
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == sorted(
        ["report.html", "summary.json"]
        + [f"replay_{a}.{ext}" for a in AXES for ext in ("png", "svg")]
    )


@needs_fork
def test_a_worker_sent_nothing_is_ended_when_the_command_fails() -> None:
    pids: list[int] = []

    def command() -> None:
        with fw.figure_worker() as worker:
            pids.append(_pid(worker))
            raise RuntimeError("bad input")

    with pytest.raises(RuntimeError, match="bad input"):
        command()
    assert _gone(pids[0])  # killed and reaped: no zombie left


@needs_fork
def test_a_command_failing_while_its_figures_are_drawn_ends_both_processes(
    result: ReplayResult, tmp_path: Path
) -> None:
    import time

    figures = [axis_figure(result, a) for a in AXES]
    pids: list[int] = []

    def command() -> None:
        with fw.figure_worker() as worker:
            pids.append(_pid(worker))
            assert worker is not None
            worker.send(figures, tmp_path)
            time.sleep(0.3)  # the two are drawing
            raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError, match="interrupted"):
        command()
    assert _gone(pids[0])
    written = sorted(tmp_path.iterdir())
    time.sleep(1.5)  # time for several figures: none is drawn any more
    assert sorted(tmp_path.iterdir()) == written
    assert len(written) < 12


def test_no_worker_when_turned_off(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(fw.ENV, "0")
    assert not fw.available()
    with fw.figure_worker() as worker:
        assert worker is None


@needs_fork
def test_no_worker_on_a_saturated_machine_unless_asked(monkeypatch: pytest.MonkeyPatch) -> None:
    cores = fw._cores()
    monkeypatch.delenv(fw.ENV, raising=False)
    monkeypatch.setattr(os, "getloadavg", lambda: (2.0 * cores, 0.0, 0.0))
    assert not fw.cores_free()
    with fw.figure_worker() as worker:
        assert worker is None  # the cores are taken: drawn in the command's process
    monkeypatch.setattr(os, "getloadavg", lambda: (2.0 * cores - 0.1, 0.0, 0.0))
    assert fw.wanted()
    monkeypatch.setattr(os, "getloadavg", lambda: (4.0 * cores, 0.0, 0.0))
    monkeypatch.setenv(fw.ENV, "1")
    assert fw.wanted()
    with fw.figure_worker() as worker:
        assert worker is not None


@needs_fork
@pytest.mark.slow
def test_replay_o_draws_its_figures_in_the_worker(push: tuple[Path, Path], tmp_path: Path) -> None:
    """The command never imports matplotlib: the worker draws every figure."""
    log, schedule = push
    out = tmp_path / "report"
    script = (
        "import sys\n"
        "from impplan_cli.cli import main\n"
        "try:\n"
        f"    main(['replay', {str(log)!r}, '--schedule', {str(schedule)!r}, '--compare', 'low',"
        f" '--fail-on', 'none', '-o', {str(out)!r}])\n"
        "except SystemExit as done:\n"
        "    assert done.code in (0, None), done.code\n"
        "print('matplotlib' in sys.modules)\n"
    )
    env = {**os.environ, fw.ENV: "1"}  # however busy the machine
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split()[-1] == "False"
    assert len(list(out.glob("replay_*.png"))) == 6
    assert len(list(out.glob("replay_*.svg"))) == 6


def test_a_one_sample_peak_is_drawn_at_its_value(result: ReplayResult) -> None:
    """The decimated lines keep a peak of one sample exactly, at its time."""
    j = AXES.index("z")
    x = result.data.x
    k = len(result.t) // 3 + 7
    saved = float(x[k, j])
    x[k, j] = 0.5  # far beyond anything else in the window
    try:
        figure = axis_figure(result, "z")
        ax_e = replay_figure(result, "z").axes[0]
    finally:
        x[k, j] = saved
    logged = figure.error.lines[0]
    assert logged.style["label"] == "logged"
    assert len(logged.t) < len(result.t)  # decimated
    assert float(np.max(logged.y)) == 0.5
    assert float(logged.t[np.argmax(logged.y)]) == float(result.t[k])
    drawn = next(line for line in ax_e.get_lines() if line.get_label() == "logged")
    assert float(np.max(drawn.get_ydata())) == 0.5
    assert ax_e.get_ylim()[1] >= 0.5
    for line, run in zip(
        figure.error.lines[1:], [*result.compare, result.schedule_run], strict=True
    ):
        assert float(np.max(line.y)) == float(np.max(run.x[:, j]))
        assert float(np.min(line.y)) == float(np.min(run.x[:, j]))
