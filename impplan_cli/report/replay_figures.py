"""The replay figures: one per axis, its error against ±b, a zoom on the worst sample, the
gains and the inertia (:func:`replay_figure`), and the six of a report written as PNG and SVG
(:func:`write_figures`).

What each figure shows is worked out first, without matplotlib (:mod:`.replay_figure_data`),
then drawn. The report's six figures are drawn on one figure whose panels, ticks and Agg
canvas are made once and refilled for each axis (:class:`FigureDrawer`): building the panels
and their ticks is a good part of a figure's time, and one canvas keeps its renderer and the
text measured on it (the tick labels and the legends repeat from axis to axis). Each file is
the same as from a figure of its own (tested pixel for pixel).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from impplan_cli.naming import AXES, unit
from impplan_cli.report.figure import new_figure
from impplan_cli.report.replay_figure_data import (
    COLORS,
    DPI,
    FIGSIZE,
    PLOT_LEFT,
    PLOT_RIGHT,
    AxisFigure,
    ErrorPanel,
    Line,
    axis_figure,
    display_points,
)

if TYPE_CHECKING:
    from impplan_cli.api.replay import ReplayResult
    from impplan_cli.signals.series import ProgressCallback

__all__ = [
    "COLORS",
    "DPI",
    "FIGSIZE",
    "FigureDrawer",
    "display_points",
    "figure_names",
    "replay_figure",
    "write_figures",
]


def figure_names(axis: str) -> tuple[str, str]:
    """File names of an axis's figure (PNG, SVG)."""
    return f"replay_{axis}.png", f"replay_{axis}.svg"


PNG_OPTIONS = {"compress_level": 3}
"""The PNGs' zlib level: 8 % larger than the default 6, and written in 60 % of its time."""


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

    @property
    def tick_axes(self) -> tuple[Any, ...]:
        """The axes whose ticks are drawn, each ticker once: the time panels share the error
        panel's x axis (its locator and formatter)."""
        return (
            self.error.xaxis,
            self.zoom.xaxis,
            *(ax.yaxis for ax in (self.error, self.zoom, self.d, self.k, self.m)),
        )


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


@contextmanager
def _frozen_ticks(panels: _Panels) -> Iterator[None]:
    """Within the block, every axis's ticks are the ones its locator and formatter give now,
    fixed (``FixedLocator``, ``FixedFormatter`` with the same offset text); then the automatic
    ones again. The same ticks and labels: the panels are filled, their limits are final.
    Matplotlib would otherwise work them out three or four times a drawing (the ticks, the
    label's and the offset text's places, the spine's extent), for the PNG and again for the
    SVG."""
    from matplotlib.ticker import FixedFormatter, FixedLocator

    auto = [
        (axis, axis.get_major_locator(), axis.get_major_formatter()) for axis in panels.tick_axes
    ]
    for axis, locator, formatter in auto:
        locs = locator()
        fixed = FixedFormatter(formatter.format_ticks(locs))
        fixed.set_offset_string(formatter.get_offset())
        axis.set_major_locator(FixedLocator(locs))
        axis.set_major_formatter(fixed)
    try:
        yield
    finally:
        for axis, locator, formatter in auto:
            axis.set_major_locator(locator)
            axis.set_major_formatter(formatter)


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
    figure = axis_figure(result, axis)
    panels = _panels(new_figure(figsize=FIGSIZE))
    _draw(panels, figure)
    return panels.fig


class FigureDrawer:
    """The report's figure, its panels and one Agg canvas (one renderer) made once, then
    refilled for each axis and written as PNG and SVG (:meth:`write`)."""

    def __init__(self) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.panels = _panels(new_figure(figsize=FIGSIZE))
        FigureCanvasAgg(self.panels.fig)
        self._filled = False

    def warm_up(self) -> None:
        """Make the renderer, load the fonts the figures use and make the ticks they draw
        (as many as the sample logs' figures draw, a few more), without drawing (drawing the
        empty panels would cost more than it saves the first figure). A tick is about 0.6 ms
        to make (its lines and labels): some 90 made here, while the replay runs
        (:mod:`.figure_worker`), are most of what the first figure took more than the next."""
        from matplotlib.font_manager import FontProperties

        renderer = self.panels.fig.canvas.get_renderer()
        for family in ("sans-serif", "monospace"):
            renderer.get_text_width_height_descent("0.1", FontProperties(family=[family]), False)
        p = self.panels
        for ax in p.time_axes:
            ax.xaxis.get_major_ticks(10)
        p.zoom.xaxis.get_major_ticks(8)
        for ax in (p.error, p.zoom):
            ax.yaxis.get_major_ticks(12)
        for ax in (p.d, p.k, p.m):
            ax.yaxis.get_major_ticks(7)

    def rehearse(self) -> None:
        """Draw a made-up figure (:func:`_rehearsal`) on the Agg canvas, written nowhere: what
        a first drawing does once (text measured at each size, the lines', spans' and
        legends' first drawing) is done then, 0.05 s of the first figure for 0.2 s here. The
        figure worker rehearses while it waits for the replay (:mod:`.figure_worker`)."""
        self._fill(_rehearsal())
        with _frozen_ticks(self.panels):
            self.panels.fig.canvas.draw()

    def _fill(self, figure: AxisFigure) -> None:
        if self._filled:
            _empty(self.panels)
        self._filled = True
        _draw(self.panels, figure)

    def write(self, figure: AxisFigure, folder: Path) -> list[Path]:
        """Draw ``figure`` and write it into ``folder`` as PNG (:data:`DPI`) and SVG (text as
        text); returns the two files."""
        from matplotlib import rc_context

        self._fill(figure)
        png, svg = figure_names(figure.axis)
        with _frozen_ticks(self.panels):
            self.panels.fig.savefig(folder / png, dpi=DPI, pil_kwargs=PNG_OPTIONS)
            with rc_context({"svg.fonttype": "none"}):  # text as text: a third smaller, faster
                self.panels.fig.savefig(folder / svg)
        return [folder / png, folder / svg]


def _rehearsal() -> AxisFigure:
    """A made-up figure with every kind of thing a replay figure draws: three runs, a band,
    spans, events and a card (its numbers mean nothing)."""
    import numpy as np

    t = np.linspace(0.0, 10.0, display_points(0.73))
    wave = 0.01 * np.sin(t)
    runs = [("low", 0.7), ("high", 0.7), ("schedule", 1.1)]
    error = ErrorPanel(
        t,
        np.full_like(t, -0.04),
        (
            Line(t, wave, {"color": COLORS["logged"], "lw": 0.6, "label": "logged"}),
            *(
                Line(t, wave, {"color": COLORS[n], "lw": w, "label": f"replay: {n}"})
                for n, w in runs
            ),
        ),
    )
    gains = tuple(Line(t, 100.0 + wave, {"color": COLORS[n], "lw": w, "label": n}) for n, w in runs)
    return AxisFigure(
        axis="x",
        error=error,
        zoom=error,
        zoom_xlim=(4.5, 5.5),
        t_worst=5.0,
        beyond_b=((1.0, 1.5),),
        infeasible=((2.0, 2.5),),
        d=gains,
        k=gains,
        m=Line(t, 10.0 + wave, {"color": "tab:purple", "lw": 0.9}),
        title="x: replayed error (pass)",
        card="verdict: pass\npeak |x| 0.0123 m\n\nwithin b (least margin 0.0277 m)",
        events=((3.0, "step_force (x)", 0.0), (6.0, "low_impedance", 1.0)),
        runs=len(runs),
    )


def write_figures(
    result: ReplayResult | list[AxisFigure],
    folder: Path,
    progress: ProgressCallback | None = None,
) -> list[Path]:
    """:func:`replay_figure` of every axis (or the given figures) as PNG (:data:`DPI`) and SVG
    (text as text) in ``folder``, each drawn once, both files from it. Returns the files
    written; ``progress(done, total)`` after each axis's figure."""
    figures = result if isinstance(result, list) else [axis_figure(result, a) for a in AXES]
    drawer = FigureDrawer()
    written = []
    for j, figure in enumerate(figures):
        written += drawer.write(figure, folder)
        if progress is not None:
            progress(j + 1, len(figures))
    return written


def _draw_errors(ax: Any, panel: ErrorPanel) -> None:
    ax.fill_between(panel.t_b, panel.b, -panel.b, color="tab:blue", alpha=0.08, label="±b")
    ax.plot(panel.t_b, -panel.b, color="tab:blue", lw=0.6, alpha=0.5)
    ax.plot(panel.t_b, panel.b, color="tab:blue", lw=0.6, alpha=0.5)
    for line in panel.lines:
        ax.plot(line.t, line.y, **line.style)


def _spans(ax: Any, spans: Sequence[tuple[float, float]], *, color: str, alpha: float) -> None:
    """Shade each ``(start, end)`` (s) over the panel's height: one collection of rectangles,
    drawn as ``axvspan`` draws each (the same pixels), at a fraction of its cost. They leave
    the panel's limits alone: one past the log's end (an event's) is cut there."""
    if not spans:
        return
    from matplotlib.collections import PolyCollection

    boxes = [[(a, 0.0), (c, 0.0), (c, 1.0), (a, 1.0)] for a, c in spans]
    shade = PolyCollection(
        boxes, transform=ax.get_xaxis_transform(), facecolors=color, alpha=alpha, linewidths=0
    )
    ax.add_collection(shade, autolim=False)


def _draw(panels: _Panels, figure: AxisFigure) -> None:
    """Draw ``figure`` on empty ``panels``."""
    axis = figure.axis
    ax_e, ax_z, ax_d, ax_k, ax_m, card = panels.plots
    _draw_errors(ax_e, figure.error)
    _draw_errors(ax_z, figure.zoom)
    _spans(ax_e, figure.beyond_b, color="crimson", alpha=0.15)
    if figure.beyond_b:
        ax_e.plot([], [], color="crimson", alpha=0.3, lw=6, label="beyond b (schedule)")
    ax_e.set_ylabel(f"{axis} error [{unit('b', axis)}]")
    ax_e.legend(loc="upper right", fontsize=7, ncol=3)
    ax_e.set_title(figure.title, loc="left", fontsize=10, y=TITLE_Y)
    card.text(
        0.02,
        0.98,
        figure.card,
        transform=card.transAxes,
        va="top",
        fontsize=7.5,
        family="monospace",
    )
    ax_z.set_title(f"worst sample, t = {figure.t_worst:.3f} s", fontsize=8, y=TITLE_Y)
    ax_z.axvline(figure.t_worst, color="crimson", lw=0.6, ls=":")
    if figure.zoom_xlim is not None:
        ax_z.set_xlim(*figure.zoom_xlim)
    for d, k in zip(figure.d, figure.k, strict=True):
        ax_d.plot(d.t, d.y, **d.style)
        ax_k.plot(k.t, k.y, **k.style)
    ax_d.set_ylabel(f"d [{unit('d', axis)}]")
    ax_k.set_ylabel(f"k [{unit('k', axis)}]")
    ax_d.legend(loc="upper right", fontsize=7, ncol=figure.runs)
    ax_m.plot(figure.m.t, figure.m.y, **figure.m.style)
    ax_m.set_ylabel(f"m [{unit('m', axis)}]")
    ax_m.set_xlabel("t [s]")
    if figure.infeasible:
        for ax in panels.time_axes:
            _spans(ax, figure.infeasible, color="tab:orange", alpha=0.12)
        ax_e.plot([], [], color="tab:orange", alpha=0.3, lw=6, label="plan infeasible")
        ax_e.legend(loc="upper right", fontsize=7, ncol=3)
    shown = figure.events
    for ax in panels.time_axes if shown else ():
        # one collection of the events' lines per panel (an axvline each would scale the
        # panel again for every line); their times are within the log's, so are its limits
        ax.vlines(
            [t for t, _, _ in shown],
            0,
            1,
            transform=ax.get_xaxis_transform(),
            colors="0.3",
            lw=0.6,
            linestyles="--",
            zorder=1,
        )
        _spans(ax, [(t, t + span) for t, _, span in shown if span], color="0.5", alpha=0.06)
    for t, label, _ in shown:
        ax_e.annotate(
            label,
            (t, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(2, -2),
            textcoords="offset points",
            fontsize=6,
            va="top",
            rotation=90,
            color="0.25",
        )
