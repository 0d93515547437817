"""What a replay figure shows, without matplotlib: each axis's series already decimated to
their min and max per pixel column, its spans, texts and events (:func:`axis_figure`).

An :class:`AxisFigure` is small (a few thousand points whatever the log's length) and made of
numpy arrays, numbers and strings, so it pickles: the figures can be drawn in another
process (:mod:`.figure_worker`) while this one holds the replay.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.naming import AXES, unit
from impplan_cli.report.figure import envelope

if TYPE_CHECKING:
    from impplan_cli.api.replay import ReplayResult

FloatArray = NDArray[np.float64]

COLORS = {"logged": "0.45", "schedule": "tab:blue", "low": "tab:green", "high": "tab:red"}

FIGSIZE = (10.0, 8.0)
"""Figure size, in (100 dpi for the PNG)."""

DPI = 100

PLOT_LEFT, PLOT_RIGHT = 0.08, 0.98

MAX_EVENTS = 40
"""Events marked on a figure, at most (the first ones in the window)."""


def display_points(fraction: float = 1.0) -> int:
    """Points a line keeps: its min and max per pixel column of a panel ``fraction`` of the
    figure's plotting width wide (every peak is drawn; the figure looks the same)."""
    columns = FIGSIZE[0] * DPI * (PLOT_RIGHT - PLOT_LEFT) * fraction
    return 2 * int(columns)


@dataclass(frozen=True)
class Line:
    """A drawn series: ``ax.plot(t, y, **style)`` (t in s)."""

    t: FloatArray
    y: FloatArray
    style: dict[str, Any]


@dataclass(frozen=True)
class ErrorPanel:
    """The error against ±b: the band's edge ``b`` (m or rad) at ``t_b`` and the lines
    (the logged error first, the schedule's replay last)."""

    t_b: FloatArray
    b: FloatArray
    lines: tuple[Line, ...]


@dataclass(frozen=True)
class AxisFigure:
    """One axis's figure, ready to draw: times in s, errors in m or rad, gains in SI."""

    axis: str
    error: ErrorPanel
    zoom: ErrorPanel
    zoom_xlim: tuple[float, float] | None
    t_worst: float
    beyond_b: tuple[tuple[float, float], ...]
    """Spans where the schedule's replay leaves ±b, ``(t0, t1)``."""
    infeasible: tuple[tuple[float, float], ...]
    """Spans the plan marked infeasible on this axis."""
    d: tuple[Line, ...]
    k: tuple[Line, ...]
    m: Line
    title: str
    card: str
    """The verdict in words (monospace lines)."""
    events: tuple[tuple[float, str, float], ...]
    """``(t, label, duration s, 0 for an instant)`` of the log's events in the window."""
    runs: int


def _spans(t: Any, bad: Any, most: int = 200) -> tuple[tuple[float, float], ...]:
    """Runs of ``bad`` as ``(t0, t1)``; at most ``most`` (the closest merged)."""
    from impplan_cli.core.planning.spans import false_spans

    spans = [(float(a), float(b)) for a, b in false_spans(t, ~np.asarray(bad, bool))]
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
    return tuple(spans)


def axis_figure(result: ReplayResult, axis: str) -> AxisFigure:
    """What the figure of ``axis`` shows (see :func:`.replay_figures.replay_figure`).

    Raises:
        ValueError: ``axis`` is not one of :data:`impplan_cli.naming.AXES`.
    """
    j = AXES.index(axis)
    t = result.t
    points = display_points(0.73)
    runs = [*result.compare, result.schedule_run]  # the schedule last: on top
    b = result.b[:, j]
    bounds = result.schedule_run.bounds
    t_worst = float(bounds.t_worst[j])
    zoom = (t >= t_worst - 0.5) & (t <= t_worst + 0.5)

    def errors(sel: Any, n: int) -> ErrorPanel:
        tt = t[sel]
        t_b, b_line = envelope(tt, -b[sel], n)  # -b, both levels kept where b changes
        lines = [
            Line(
                *envelope(tt, result.data.x[sel, j], n),
                {"color": COLORS["logged"], "lw": 0.6, "label": "logged", "zorder": 2},
            )
        ]
        for i, run in enumerate(runs):
            mine = run is result.schedule_run
            style = {
                "color": COLORS.get(run.name, f"C{i + 3}"),
                "lw": 1.1 if mine else 0.7,
                "alpha": 1.0 if mine else 0.75,
                "zorder": 5 if mine else 3,
                "label": f"replay: {run.name}",
            }
            lines.append(Line(*envelope(tt, run.x[sel, j], n), style))
        return ErrorPanel(t_b, b_line, tuple(lines))

    d_lines, k_lines = [], []
    for i, run in enumerate(runs):
        mine = run is result.schedule_run
        color = COLORS.get(run.name, f"C{i + 3}")
        style = {"color": color, "lw": 1.1 if mine else 0.8, "zorder": 5 if mine else 3}
        d_lines.append(
            Line(*envelope(t, np.asarray(run.d[:, j]), points), {"label": run.name, **style})
        )
        k_lines.append(Line(*envelope(t, np.asarray(run.k[:, j]), points), style))
    verdict = result.axis_verdict(j)
    margin = float(bounds.worst_margin[j])
    b_there = float(b[int(np.clip(np.searchsorted(t, t_worst), 0, len(t) - 1))])
    u = unit("b", axis)
    card = "\n".join(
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
    )
    infeasible: tuple[tuple[float, float], ...] = ()
    if result.feasible is not None and not result.feasible[:, j].all():
        infeasible = _spans(t, ~result.feasible[:, j])
    shown = [e for e in result.data.events if t[0] <= e.t <= t[-1]][:MAX_EVENTS]
    return AxisFigure(
        axis=axis,
        error=errors(slice(None), points),
        zoom=errors(zoom, display_points(0.25)),
        zoom_xlim=(float(t[zoom][0]), float(t[zoom][-1])) if zoom.any() else None,
        t_worst=t_worst,
        beyond_b=_spans(t, np.abs(result.schedule_run.x[:, j]) > b),
        infeasible=infeasible,
        d=tuple(d_lines),
        k=tuple(k_lines),
        m=Line(
            *envelope(t, np.asarray(result.m[:, j]), points), {"color": "tab:purple", "lw": 0.9}
        ),
        title=f"{axis}: replayed error ({verdict.verdict})",
        card=card,
        events=tuple((float(e.t), str(e.label), float(e.span_s)) for e in shown),
        runs=len(runs),
    )
