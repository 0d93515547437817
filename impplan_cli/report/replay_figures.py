"""The replay figures: one per axis, its error against ±b, a zoom on the worst sample, the
gains and the inertia (:func:`replay_figure`), and the six of a report written as PNG and SVG
(:func:`write_figures`).

The report's six figures are drawn on one figure whose panels, ticks and Agg canvas are made
once and refilled for each axis: building the panels and their ticks is a good part of a
figure's time, and one canvas keeps its renderer and the text measured on it (the tick labels
and the legends repeat from axis to axis). Each file is the same as from a figure of its own
(tested pixel for pixel).
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from impplan_cli.naming import AXES, unit
from impplan_cli.report.figure import envelope, new_figure

if TYPE_CHECKING:
    from impplan_cli.api.replay import ReplayResult
    from impplan_cli.signals.series import ProgressCallback

COLORS = {"logged": "0.45", "schedule": "tab:blue", "low": "tab:green", "high": "tab:red"}


def figure_names(axis: str) -> tuple[str, str]:
    """File names of an axis's figure (PNG, SVG)."""
    return f"replay_{axis}.png", f"replay_{axis}.svg"


FIGSIZE = (10.0, 8.0)
"""Figure size, in (100 dpi for the PNG)."""

DPI = 100

PLOT_LEFT, PLOT_RIGHT = 0.08, 0.98


PNG_OPTIONS = {"compress_level": 3}
"""The PNGs' zlib level: 8 % larger than the default 6, and written in 60 % of its time."""


def display_points(fraction: float = 1.0) -> int:
    """Points a line keeps: its min and max per pixel column of a panel ``fraction`` of the
    figure's plotting width wide (every peak is drawn; the figure looks the same)."""
    columns = FIGSIZE[0] * DPI * (PLOT_RIGHT - PLOT_LEFT) * fraction
    return 2 * int(columns)


@dataclass(frozen=True)
class _Panels:
    """The panels of a replay figure: the error, its zoom, d, k, the inertia and the card
    (the verdict in words)."""

    fig: Any
    error: Any
    zoom: Any
    d: Any
    k: Any
    m: Any
    card: Any

    @property
    def time_axes(self) -> tuple[Any, ...]:
        return (self.error, self.d, self.k, self.m)

    @property
    def plots(self) -> tuple[Any, ...]:
        return (self.error, self.zoom, self.d, self.k, self.m, self.card)


TITLE_Y = 1.0
"""Where the titles sit (axes fraction): given, matplotlib does not measure the panel's ticks
again to lift a title over an offset text, which the titled panels never show."""


def _panels(fig: Any) -> _Panels:
    """The empty panels on ``fig``, with fixed margins (the figure's size and contents do not
    change: constrained layout would measure every tick label again for each file, most of
    the figure's time)."""
    grid = fig.add_gridspec(
        4,
        2,
        width_ratios=[3, 1],
        height_ratios=[2.2, 1, 1, 0.8],
        hspace=0.15,
        wspace=0.12,
        left=PLOT_LEFT,
        right=PLOT_RIGHT,
        top=0.95,
        bottom=0.065,
    )
    error = fig.add_subplot(grid[0, 0])
    panels = _Panels(
        fig=fig,
        error=error,
        zoom=fig.add_subplot(grid[0, 1]),
        d=fig.add_subplot(grid[1, 0], sharex=error),
        k=fig.add_subplot(grid[2, 0], sharex=error),
        m=fig.add_subplot(grid[3, 0], sharex=error),
        card=fig.add_subplot(grid[1:, 1]),
    )
    panels.card.axis("off")
    panels.zoom.tick_params(labelsize=7)
    for ax in (panels.error, panels.zoom):  # no offset text under the titles (TITLE_Y)
        ax.ticklabel_format(axis="y", style="plain", useOffset=False)
    for ax in (panels.error, panels.d, panels.k):
        ax.tick_params(labelbottom=False)
    return panels


def _empty(panels: _Panels) -> None:
    """Take every axis's drawing off ``panels``: lines, spans, texts, legends and titles, and
    the data limits they set (the next drawing scales the panels anew)."""
    for ax in panels.plots:
        for artist in [*ax.lines, *ax.patches, *ax.collections, *ax.texts]:
            artist.remove()
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        ax.set_title("", y=TITLE_Y)
        ax.set_title("", loc="left", y=TITLE_Y)
        ax.ignore_existing_data_limits = True
        ax.set_autoscale_on(True)


def _spans(t: Any, bad: Any, most: int = 200) -> list[tuple[float, float]]:
    """Runs of ``bad`` as ``(t0, t1)``; at most ``most`` (the closest merged)."""
    from impplan_cli.core.planning.spans import false_spans

    spans = [(a, b) for a, b in false_spans(t, ~np.asarray(bad, bool))]
    while len(spans) > most:  # merge the pairs with the smallest gaps between them
        gaps = np.array([spans[i + 1][0] - spans[i][1] for i in range(len(spans) - 1)])
        keep = gaps > np.partition(gaps, len(spans) - most)[len(spans) - most]
        merged = [spans[0]]
        for i, span in enumerate(spans[1:]):
            if keep[i]:
                merged.append(span)
            else:
                merged[-1] = (merged[-1][0], span[1])
        if len(merged) == len(spans):
            break
        spans = merged
    return spans


def replay_figure(result: ReplayResult, axis: str) -> Any:
    """One axis: its error against ±b (logged, and replayed under the comparisons and, drawn
    on top, the schedule), a zoom on the worst sample (±0.5 s), then the damping, the
    stiffness and the inertia, one quantity per panel; the plan's infeasible spans shaded,
    violations shaded red and the log's events marked. Long series are drawn as their min and
    max per pixel column (every peak shows). A ``matplotlib.figure.Figure`` (a notebook shows
    it inline; nothing is written).

    Raises:
        ValueError: ``axis`` is not one of :data:`impplan_cli.naming.AXES`.
    """
    AXES.index(axis)
    panels = _panels(new_figure(figsize=FIGSIZE))
    _draw(panels, result, axis)
    return panels.fig


def write_figures(
    result: ReplayResult, folder: Path, progress: ProgressCallback | None = None
) -> list[Path]:
    """:func:`replay_figure` of every axis as PNG (:data:`DPI`) and SVG (text as text) in
    ``folder``, each drawn once, both files from it. Returns the files written;
    ``progress(done, total)`` after each axis's figure."""
    from matplotlib import rc_context
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    panels = _panels(new_figure(figsize=FIGSIZE))
    FigureCanvasAgg(panels.fig)  # one canvas, one renderer, for the six
    written = []
    for j, axis in enumerate(AXES):
        if j:
            _empty(panels)
        _draw(panels, result, axis)
        png, svg = figure_names(axis)
        panels.fig.savefig(folder / png, dpi=DPI, pil_kwargs=PNG_OPTIONS)
        with rc_context({"svg.fonttype": "none"}):  # text as text: a third smaller, faster
            panels.fig.savefig(folder / svg)
        written += [folder / png, folder / svg]
        if progress is not None:
            progress(j + 1, len(AXES))
    return written


def _draw(panels: _Panels, result: ReplayResult, axis: str) -> None:
    """Draw ``axis`` of ``result`` on empty ``panels``."""
    j = AXES.index(axis)
    t = result.t
    points = display_points(0.73)

    def line(y: Any, n: int = points) -> tuple[Any, Any]:  # min and max per column
        return envelope(t, np.asarray(y), n)

    runs = [*result.compare, result.schedule_run]  # the schedule last: on top
    ax_e, ax_z, ax_d, ax_k, ax_m, card = panels.plots
    b = result.b[:, j]
    bounds = result.schedule_run.bounds
    t_worst = float(bounds.t_worst[j])
    zoom = (t >= t_worst - 0.5) & (t <= t_worst + 0.5)

    def draw_errors(ax: Any, sel: Any, n: int) -> None:
        tt = t[sel]
        t_b, b_line = envelope(tt, -b[sel], n)  # -b, both levels kept where b changes
        ax.fill_between(t_b, b_line, -b_line, color="tab:blue", alpha=0.08, label="±b")
        ax.plot(t_b, -b_line, color="tab:blue", lw=0.6, alpha=0.5)
        ax.plot(t_b, b_line, color="tab:blue", lw=0.6, alpha=0.5)
        ax.plot(
            *envelope(tt, result.data.x[sel, j], n),
            color=COLORS["logged"],
            lw=0.6,
            label="logged",
            zorder=2,
        )
        for i, run in enumerate(runs):
            mine = run is result.schedule_run
            ax.plot(
                *envelope(tt, run.x[sel, j], n),
                color=COLORS.get(run.name, f"C{i + 3}"),
                lw=1.1 if mine else 0.7,
                alpha=1.0 if mine else 0.75,
                zorder=5 if mine else 3,
                label=f"replay: {run.name}",
            )

    draw_errors(ax_e, slice(None), points)
    draw_errors(ax_z, zoom, display_points(0.25))
    over = np.abs(result.schedule_run.x[:, j]) > b
    for a, c in _spans(t, over):
        ax_e.axvspan(a, c, color="crimson", alpha=0.15, lw=0)
    if over.any():
        ax_e.plot([], [], color="crimson", alpha=0.3, lw=6, label="beyond b (schedule)")
    ax_e.set_ylabel(f"{axis} error [{unit('b', axis)}]")
    ax_e.legend(loc="upper right", fontsize=7, ncol=3)
    verdict = result.axis_verdict(j)
    title = f"{axis}: replayed error ({verdict.verdict})"
    ax_e.set_title(title, loc="left", fontsize=10, y=TITLE_Y)
    margin = float(bounds.worst_margin[j])
    b_there = float(b[int(np.clip(np.searchsorted(t, t_worst), 0, len(t) - 1))])
    u = unit("b", axis)
    card.text(
        0.02,
        0.98,
        "\n".join(
            [
                f"verdict: {verdict.verdict}",
                f"peak |x| {float(bounds.max_abs_error[j]):.4g} {u}",
                f"worst sample t = {t_worst:.3f} s:",
                f"  |x| {b_there - margin:.4g}, b {b_there:.4g} {u}",
                f"  margin {margin:.4g} {u}",
                f"violations {int(bounds.violations[j])}",
                f"peak force {float(result.schedule_run.figures.peak_force[j]):.4g} "
                f"{unit('force', axis)}",
                "",
                *textwrap.wrap(verdict.reason, 34),
            ]
        ),
        transform=card.transAxes,
        va="top",
        fontsize=7.5,
        family="monospace",
    )
    ax_z.set_title(f"worst sample, t = {t_worst:.3f} s", fontsize=8, y=TITLE_Y)
    ax_z.axvline(t_worst, color="crimson", lw=0.6, ls=":")
    if zoom.any():
        ax_z.set_xlim(float(t[zoom][0]), float(t[zoom][-1]))
    for i, run in enumerate(runs):
        color = COLORS.get(run.name, f"C{i + 3}")
        mine = run is result.schedule_run
        style = {"color": color, "lw": 1.1 if mine else 0.8, "zorder": 5 if mine else 3}
        ax_d.plot(*line(run.d[:, j]), label=run.name, **style)
        ax_k.plot(*line(run.k[:, j]), **style)
    ax_d.set_ylabel(f"d [{unit('d', axis)}]")
    ax_k.set_ylabel(f"k [{unit('k', axis)}]")
    ax_d.legend(loc="upper right", fontsize=7, ncol=len(runs))
    ax_m.plot(*line(result.m[:, j]), color="tab:purple", lw=0.9)
    ax_m.set_ylabel(f"m [{unit('m', axis)}]")
    ax_m.set_xlabel("t [s]")
    if result.feasible is not None and not result.feasible[:, j].all():
        for a, c in _spans(t, ~result.feasible[:, j]):
            for ax in panels.time_axes:
                ax.axvspan(a, c, color="tab:orange", alpha=0.12, lw=0)
        ax_e.plot([], [], color="tab:orange", alpha=0.3, lw=6, label="plan infeasible")
        ax_e.legend(loc="upper right", fontsize=7, ncol=3)
    shown = [e for e in result.data.events if t[0] <= e.t <= t[-1]][:40]
    for ax in panels.time_axes if shown else ():
        # one collection of the events' lines per panel (an axvline each would scale the
        # panel again for every line); their times are within the log's, so are its limits
        ax.vlines(
            [e.t for e in shown],
            0,
            1,
            transform=ax.get_xaxis_transform(),
            colors="0.3",
            lw=0.6,
            linestyles="--",
            zorder=1,
        )
        for event in shown:
            if span := event.span_s:
                ax.axvspan(event.t, event.t + span, color="0.5", alpha=0.06, lw=0)
    for event in shown:
        ax_e.annotate(
            event.label,
            (event.t, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(2, -2),
            textcoords="offset points",
            fontsize=6,
            va="top",
            rotation=90,
            color="0.25",
        )
