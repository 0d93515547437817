"""The replay figures: decimation that keeps every extreme, events marked, the worst sample
zoomed, the schedule on top, one quantity per panel, small files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.replay import replay_log
from impplan_cli.api.simulate import simulate
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.naming import AXES
from impplan_cli.report.figure import envelope
from impplan_cli.report.replay_report import DPI, display_points, replay_figure, write_figures

M = np.array([30.0, 30.0, 30.0, 0.6, 1.6, 1.8])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_decimation_keeps_the_exact_extremes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 100_003
    t = np.cumsum(rng.uniform(0.001, 0.004, n))
    y = np.cumsum(rng.normal(size=n))
    y[rng.integers(n)] = 1e3  # a spike of one sample
    t_out, y_out = envelope(t, y, 1600)
    assert len(t_out) <= 1600 + 2 * (n // 800)
    assert y_out.max() == y.max()
    assert y_out.min() == y.min()
    assert t_out[np.argmax(y_out)] == t[np.argmax(y)]
    assert np.all(np.diff(t_out) >= 0)  # in time order
    # Every kept point is a sample, and every bucket's extremes are kept.
    index = np.searchsorted(t, t_out)
    np.testing.assert_array_equal(y[index], y_out)
    size = int(np.ceil(n / 800))
    for start in range(0, (n // size) * size, size * 97):
        bucket = y[start : start + size]
        assert bucket.max() in y_out
        assert bucket.min() in y_out


@pytest.fixture(scope="module")
def push(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("push") / "push.mcap"
    simulate("push", path, duration_s=16.0)
    return path


def test_the_figure_marks_events_zooms_on_the_worst_sample_and_shades_infeasible_spans(
    push: Path, tmp_path: Path
) -> None:
    n = 6401
    feasible = np.ones((n, 6), bool)
    feasible[1000:1400, 1] = False  # 2.5-3.5 s on y
    sched = Schedule(
        ts=0.0025,
        t=np.arange(n) * 0.0025,
        m=np.tile(M, (n, 1)),
        b=np.full((n, 6), 0.04),
        d=np.tile([230.0, 230, 230, 19, 36, 38], (n, 1)),
        k=np.tile([440.0, 440, 440, 200, 200, 200], (n, 1)),
        feasible=feasible,
    )
    result = replay_log(push, sched, compare=["low", "high"])
    assert result.data.events
    fig = replay_figure(result, "y")
    ax_e, ax_zoom, ax_d, ax_k, ax_m, card = fig.axes
    labels = {text.get_text() for text in ax_e.texts}
    assert {"step_force (y)", "obstacle (z)", "low_impedance"} <= labels
    # the zoom spans the worst sample +-0.5 s
    t_worst = float(result.schedule_run.bounds.t_worst[1])
    lo, hi = ax_zoom.get_xlim()
    assert lo == pytest.approx(t_worst - 0.5, abs=0.01)
    assert hi == pytest.approx(t_worst + 0.5, abs=0.01)
    # the schedule is drawn on top of the comparisons, in every panel that shows runs
    for ax in (ax_e, ax_d, ax_k):
        lines = {line.get_label(): line for line in ax.get_lines()}
        top = max(line.get_zorder() for line in ax.get_lines())
        schedule = lines.get("replay: schedule", lines.get("schedule"))
        if schedule is not None:
            assert schedule.get_zorder() == top
    # one quantity per panel: no twin axes
    assert len(fig.axes) == 6
    assert card.texts[0].get_text().startswith(f"verdict: {result.axis_verdict(1).verdict}")
    assert ax_d.get_ylabel().startswith("d [")
    assert ax_k.get_ylabel().startswith("k [")
    # infeasible spans shaded on every time panel (an orange span from 2.5 to 3.5 s)
    for ax in (ax_e, ax_d, ax_k, ax_m):
        orange = (1.0, 0.498, 0.055)
        shaded = [
            c.get_paths()[0].get_extents().intervalx
            for c in ax.collections
            if len(c.get_facecolor())
            and c.get_facecolor()[0][:3] == pytest.approx(orange, abs=0.01)
        ]
        assert len(shaded) == 1, ax.get_ylabel()
        assert shaded[0] == pytest.approx([2.5, 3.5], abs=0.01)
    # each line keeps at most its min and max per pixel column
    for line in ax_e.get_lines():
        assert len(line.get_xdata()) <= display_points(0.73) + 16
    written = write_figures(result, tmp_path)
    assert len(written) == 12
    assert all(p.stat().st_size < 300_000 for p in written if p.suffix == ".svg")
    assert {p.name for p in written} >= {f"replay_{a}.png" for a in AXES}
    # The six are drawn on one figure refilled axis by axis: each file is the one a figure of
    # its own gives, pixel for pixel; z follows y, whose infeasible span must not stay.
    for axis in ("y", "z"):
        alone = tmp_path / f"alone_{axis}.png"
        replay_figure(result, axis).savefig(alone, dpi=DPI)
        np.testing.assert_array_equal(_pixels(tmp_path / f"replay_{axis}.png"), _pixels(alone))


def _pixels(path: Path) -> np.ndarray:
    from matplotlib.image import imread

    return np.asarray(imread(path))


def test_the_ticks_held_fixed_while_the_files_are_written_are_matplotlibs_own(
    tmp_path: Path,
) -> None:
    """The report's files are written with each axis's ticks fixed from the automatic ones,
    offset texts included (small damping, a large inertia): the PNG is pixel for pixel a
    figure drawn with the automatic ticks, and the automatic ones are back afterwards."""
    import dataclasses

    from matplotlib.ticker import AutoLocator

    from impplan_cli.report import replay_figures as rf
    from impplan_cli.report.figure import new_figure
    from impplan_cli.report.replay_figure_data import Line

    made_up = rf._rehearsal()
    t = made_up.m.t
    figure = dataclasses.replace(
        made_up,
        m=Line(t, 1000.0 + 1e-3 * np.sin(t), made_up.m.style),
        d=tuple(Line(d.t, 5e-6 * (1 + np.sin(d.t)), d.style) for d in made_up.d),
    )
    drawer = rf.FigureDrawer()
    drawer.write(figure, tmp_path)
    with rf._frozen_ticks(drawer.panels):
        offsets = [axis.get_major_formatter().get_offset() for axis in drawer.panels.tick_axes]
    assert offsets[-3]  # d's ticks have an offset text
    assert offsets[-1]  # and m's
    assert all(isinstance(a.get_major_locator(), AutoLocator) for a in drawer.panels.tick_axes)
    panels = rf._panels(new_figure(figsize=rf.FIGSIZE))
    rf._draw(panels, figure)
    panels.fig.savefig(tmp_path / "alone.png", dpi=DPI)
    np.testing.assert_array_equal(
        _pixels(tmp_path / "replay_x.png"), _pixels(tmp_path / "alone.png")
    )


def test_spans_are_the_pixels_axvspan_draws_and_leave_the_limits_alone(tmp_path: Path) -> None:
    """The shaded spans (one collection a panel and colour) look as one ``axvspan`` each
    would, overlaps included; a span past the data's end is cut there, not widening the
    panel."""
    from impplan_cli.report import replay_figures as rf
    from impplan_cli.report.figure import new_figure

    spans = [(1.0, 2.5), (2.0, 4.0), (6.25, 6.3)]
    t = np.linspace(0.0, 8.0, 200)
    files = []
    for name in ("collection", "axvspan"):
        fig = new_figure(figsize=(4.0, 3.0))
        ax = fig.add_subplot()
        ax.plot(t, np.sin(t))
        if name == "collection":
            rf._spans(ax, spans, color="tab:orange", alpha=0.12)
        else:
            for a, c in spans:
                ax.axvspan(a, c, color="tab:orange", alpha=0.12, lw=0)
        files.append(tmp_path / f"{name}.png")
        fig.savefig(files[-1], dpi=DPI)
    np.testing.assert_array_equal(_pixels(files[0]), _pixels(files[1]))
    fig = new_figure()
    ax = fig.add_subplot()
    ax.plot(t, np.sin(t))
    before = ax.get_xlim()
    rf._spans(ax, [(7.0, 12.0)], color="0.5", alpha=0.06)
    ax.autoscale_view()
    assert ax.get_xlim() == before
