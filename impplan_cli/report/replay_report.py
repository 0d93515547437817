"""The replay report: figures (PNG and SVG) and one self-contained ``report.html``.

``report.html`` embeds its figures as data URIs and loads nothing from the network, so it
reads offline and can be attached to a CI run. :func:`render_html` works from
``summary.json`` and the PNG files beside it, which is what ``impplan report`` re-renders.
"""

from __future__ import annotations

import base64
import html
import json
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from impplan_cli.naming import AXES, unit
from impplan_cli.outputs import note_input
from impplan_cli.report.figure import envelope, new_figure

if TYPE_CHECKING:
    from impplan_cli.api.replay import ReplayResult
    from impplan_cli.signals.series import ProgressCallback

CSS = """
body { font-family: sans-serif; margin: 1em auto; max-width: 72em; padding: 0 1em; color: #222; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
td:nth-child(3):last-child { text-align: left; }
tr.pass th { background: #e6f4e6; } tr.fail th { background: #f8e0e0; }
tr.inconclusive th { background: #fbefd5; }
.verdict { font-size: 1.6em; font-weight: bold; margin-bottom: 0; }
.v-pass { color: #1a7f1a; } .v-fail { color: #b00; } .v-inconclusive { color: #a66a00; }
figure { margin: 1em 0; } img { max-width: 100%; height: auto; }
pre { background: #f6f6f6; padding: 1em; overflow-x: auto; font-size: 0.8em; }
p, li, code { overflow-wrap: anywhere; }
"""

COLORS = {"logged": "0.45", "schedule": "tab:blue", "low": "tab:green", "high": "tab:red"}


def figure_names(axis: str) -> tuple[str, str]:
    """File names of an axis's figure (PNG, SVG)."""
    return f"replay_{axis}.png", f"replay_{axis}.svg"


FIGSIZE = (10.0, 8.0)
"""Figure size, in (100 dpi for the PNG)."""

DPI = 100

PLOT_LEFT, PLOT_RIGHT = 0.08, 0.98


def display_points(fraction: float = 1.0) -> int:
    """Points a line keeps: its min and max per pixel column of a panel ``fraction`` of the
    figure's plotting width wide (every peak is drawn; the figure looks the same)."""
    columns = FIGSIZE[0] * DPI * (PLOT_RIGHT - PLOT_LEFT) * fraction
    return 2 * int(columns)


def write_figures(
    result: ReplayResult, folder: Path, progress: ProgressCallback | None = None
) -> list[Path]:
    """:func:`replay_figure` of every axis as PNG and SVG in ``folder`` (each figure drawn
    once, both files from it). Returns the files written; ``progress(done, total)`` after each
    axis's figure."""
    from matplotlib import rc_context

    written = []
    for j, axis in enumerate(AXES):
        fig = replay_figure(result, axis)
        png, svg = figure_names(axis)
        fig.savefig(folder / png, dpi=DPI)
        with rc_context({"svg.fonttype": "none"}):  # text as text: a third smaller, faster
            fig.savefig(folder / svg)
        written += [folder / png, folder / svg]
        if progress is not None:
            progress(j + 1, len(AXES))
    return written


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
    j = AXES.index(axis)
    t = result.t
    points = display_points(0.73)

    def line(y: Any, n: int = points) -> tuple[Any, Any]:  # min and max per column
        return envelope(t, np.asarray(y), n)

    runs = [*result.compare, result.schedule_run]  # the schedule last: on top
    # Fixed margins (the figure's size and contents do not change): constrained layout
    # would measure every tick label again for each file, most of the figure's time.
    fig = new_figure(figsize=FIGSIZE)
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
    ax_e = fig.add_subplot(grid[0, 0])
    ax_z = fig.add_subplot(grid[0, 1])
    ax_d = fig.add_subplot(grid[1, 0], sharex=ax_e)
    ax_k = fig.add_subplot(grid[2, 0], sharex=ax_e)
    ax_m = fig.add_subplot(grid[3, 0], sharex=ax_e)
    card = fig.add_subplot(grid[1:, 1])  # the verdict and the worst sample, in words
    card.axis("off")
    time_axes = (ax_e, ax_d, ax_k, ax_m)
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
    ax_e.set_title(f"{axis}: replayed error ({verdict.verdict})", loc="left", fontsize=10)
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
    ax_z.set_title(f"worst sample, t = {t_worst:.3f} s", fontsize=8)
    ax_z.axvline(t_worst, color="crimson", lw=0.6, ls=":")
    ax_z.tick_params(labelsize=7)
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
            for ax in time_axes:
                ax.axvspan(a, c, color="tab:orange", alpha=0.12, lw=0)
        ax_e.plot([], [], color="tab:orange", alpha=0.3, lw=6, label="plan infeasible")
        ax_e.legend(loc="upper right", fontsize=7, ncol=3)
    shown = [e for e in result.data.events if t[0] <= e.t <= t[-1]][:40]
    for event in shown:
        for ax in time_axes:
            ax.axvline(event.t, color="0.3", lw=0.6, ls="--", zorder=1)
            if span := event.span_s:
                ax.axvspan(event.t, event.t + span, color="0.5", alpha=0.06, lw=0)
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
    for ax in (ax_e, ax_d, ax_k):
        ax.tick_params(labelbottom=False)
    return fig


def missing_figures(folder: Path) -> list[str]:
    """The replay figures (PNG) that are not in ``folder``."""
    return [png for axis in AXES if not (folder / (png := figure_names(axis)[0])).exists()]


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    if value is None:
        return "-"
    return html.escape(str(value))


def _table(head: list[str], rows: list[tuple[str, list[str]]]) -> str:
    """A table whose first column names the row; ``rows`` as ``(css class, cells)``, the
    cells already HTML."""
    heads = "".join(f"<th>{h}</th>" for h in head)
    body = "".join(
        f"<tr class='{cls}'><th>{cells[0]}</th>"
        + "".join(f"<td>{c}</td>" for c in cells[1:])
        + "</tr>"
        for cls, cells in rows
    )
    return f"<div class='scroll'><table><tr>{heads}</tr>{body}</table></div>"


def _verdict(word: str) -> str:
    return f"<span class='v-{html.escape(word)}'>{html.escape(word)}</span>"


def verdict_section(summary: dict[str, Any], *, level: int = 2) -> str:
    """The verdicts (overall and per axis, with reasons) and the per-axis tables of a replay
    summary, as HTML with ``<h{level}>`` headings (also used by the chain's report)."""
    axes = summary["axes"]
    verdict_rows = [
        (row["verdict"], [axis, _verdict(row["verdict"]), html.escape(row["reason"])])
        for axis, row in ((a, axes[a]) for a in AXES)
    ]
    bounds_rows = []
    for axis in AXES:
        r = axes[axis]
        bounds_rows.append(
            (
                r["verdict"],
                [
                    axis,
                    _fmt(r["max_abs_error"]),
                    f"{r['t_worst']:.3f}",
                    _fmt(r["abs_error_at_worst"]),
                    _fmt(r["b_at_worst"]),
                    _fmt(r["worst_margin"]),
                    _fmt(r["violations"]),
                ],
            )
        )
    model_rows = []
    for axis in AXES:
        r = axes[axis]
        model_rows.append(
            (
                r["verdict"],
                [
                    axis,
                    _fmt(r["peak_force"]),
                    _fmt(r["rms_force"]),
                    _fmt(r["stability_ok"]),
                    _fmt(r["limits_ok"]),
                    _fmt(r.get("infeasible_samples", 0)),
                    _fmt(r["reconstruction_fit_percent"]),
                    _fmt(r.get("residual_to_noise")),
                ],
            )
        )
    inputs = summary.get("inputs", {})
    least = inputs.get("min_fit_percent")
    ratio = inputs.get("noise_ratio_max")
    return f"""
<h{level}>Verdict per axis</h{level}>
{_table(["axis", "verdict", "reason"], verdict_rows)}
<h{level}>Bounds under the schedule</h{level}>
{
        _table(
            [
                "axis",
                "peak |x|",
                "worst sample t (s)",
                "|x| there",
                "b there",
                "margin b - |x|",
                "violations",
            ],
            bounds_rows,
        )
    }
<p>m on x y z, rad on roll pitch yaw. The worst sample is the one of least margin; with a bound
that changes over time it need not be the peak.</p>
<h{level}>Forces, stability and the model</h{level}>
{
        _table(
            [
                "axis",
                "peak force",
                "RMS force",
                "stable (eq. 24)",
                "within limits",
                "infeasible samples",
                "fit %",
                "residual / noise",
            ],
            model_rows,
        )
    }
<p>Forces are the impedance force k x + d x' (N, N m). The fit and the residual say how well the
logged gains, replayed with the reconstructed disturbance, give back the logged error: an axis
is trusted when its fit reaches {_fmt(least)} % or its residual is at most {_fmt(ratio)} times
the sensor noise estimated from the log (the rest is noise); otherwise it is inconclusive.</p>
"""


def comparison_section(summary: dict[str, Any], *, level: int = 2) -> str:
    """The schedule against each ``--compare`` set: one table per figure, rows the runs, under
    an ``<h{level}>`` heading."""
    runs = [("schedule", summary["axes"])] + [
        (name, run["axes"]) for name, run in summary.get("compare", {}).items()
    ]
    if len(runs) == 1:
        return ""
    out = [f"<h{level}>The schedule against the fixed gains (same disturbance)</h{level}>"]
    for key, label in (
        ("max_abs_error", "peak |x| (m, rad)"),
        ("violations", "samples beyond b"),
        ("peak_force", "peak force (N, N m)"),
        ("rms_force", "RMS force (N, N m)"),
    ):
        rows = [
            ("", [html.escape(name), *(_fmt(by_axis[a][key]) for a in AXES)])
            for name, by_axis in runs
        ]
        out.append(f"<h{level + 1}>{label}</h{level + 1}>" + _table(["gains", *AXES], rows))
    notes = summary.get("comparison_notes") or []
    if notes:
        out.append("<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in notes) + "</ul>")
    return "".join(out)


def events_section(summary: dict[str, Any]) -> str:
    """The log's events, the plan's infeasible spans and the contact hints."""
    out = []
    if events := summary.get("events"):
        rows = [
            ("", [f"{e['t']:.3f}", html.escape(e["label"]), _fmt(e.get("duration_s"))])
            for e in events
        ]
        out.append("<h2>Events in the log</h2>" + _table(["t (s)", "event", "lasts (s)"], rows))
    if spans := summary.get("infeasible_spans"):
        items = "".join(
            f"<li>{a}: "
            + ", ".join(f"{t0:.3f}-{t1:.3f} s" for t0, t1 in spans[a][:10])
            + (f" and {len(spans[a]) - 10} more" if len(spans[a]) > 10 else "")
            + "</li>"
            for a in AXES
            if a in spans
        )
        out.append(
            "<h2>Where the plan cannot guarantee b</h2><p>Samples the plan marked infeasible "
            f"(shaded in the figures):</p><ul>{items}</ul>"
        )
    if hints := summary.get("contact_hints"):
        items = "".join(f"<li>{html.escape(h['reason'])}</li>" for h in hints)
        out.append(f"<h2>Contacts</h2><ul>{items}</ul>")
    return "".join(out)


def render_html(summary: dict[str, Any], folder: Path) -> str:
    """The report page for ``summary`` (a ``summary.json``) with the PNGs found in ``folder``
    (the ones not found are listed on the page; :func:`missing_figures` names them).

    Raises:
        KeyError, TypeError, ValueError: ``summary`` lacks what a replay writes.
    """
    verdict = str(summary["verdict"])
    figures = figure_section(folder)
    notes = "".join(f"<li>{html.escape(str(w))}</li>" for w in summary.get("warnings") or [])
    warnings = f"<h2>Warnings</h2><ul>{notes}</ul>" if notes else ""
    inputs = summary.get("inputs", {})
    t0, t1 = (_fmt(v) for v in summary["window"])
    log = html.escape(str(inputs.get("log", "")))
    schedule = html.escape(str(inputs.get("schedule", "")))
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>impplan replay: {html.escape(verdict)}</title>
<style>{CSS}</style></head><body>
<h1>impplan replay</h1>
<p class="verdict">{_verdict(verdict)}</p>
<p>{html.escape(str(summary["reason"]))}.</p>
<p>{summary.get("samples", 0)} samples, t = {t0} .. {t1} s of <code>{log}</code>
under <code>{schedule}</code>.</p>
{warnings}
{verdict_section(summary)}
{comparison_section(summary)}
{events_section(summary)}
<h2>Figures</h2>
{figures}
<h2>Inputs</h2>
<pre>{html.escape(json.dumps(inputs, indent=2))}</pre>
</body></html>
"""


def figure_section(folder: Path, *, caption: str = "") -> str:
    """The replay figures found in ``folder``, embedded as data URIs (and a line naming the
    ones not found)."""
    figures = []
    for axis in AXES:
        png, svg = figure_names(axis)
        path = folder / png
        note_input(folder / svg)  # `impplan report -o` may not overwrite what it links
        if path.exists():
            note_input(path)  # nor what it embeds
            data = base64.b64encode(path.read_bytes()).decode()
            figures.append(
                f"<figure><img alt='replay of axis {axis}' src='data:image/png;base64,{data}'>"
                f"<figcaption>{caption}{axis} (also <code>{svg}</code>)</figcaption></figure>"
            )
    if missing := missing_figures(folder):
        figures.append(
            f"<p>Not found in the report's folder: {html.escape(', '.join(missing))}.</p>"
        )
    return "".join(figures)


def write_report(
    result: ReplayResult,
    folder: str | Path,
    *,
    force: bool,
    progress: ProgressCallback | None = None,
) -> Path:
    """Write ``summary.json``, the figures and ``report.html`` into ``folder``, atomically;
    ``progress(done, total)`` while the figures are drawn (a second or two)."""
    from impplan_cli.outputs import atomic_output
    from impplan_cli.report.jsonout import dumps

    folder = Path(folder)
    with atomic_output(folder, force=force, directory=True) as tmp:
        tmp.mkdir()
        summary = result.to_json()
        (tmp / "summary.json").write_text(dumps(summary) + "\n", encoding="utf-8")
        write_figures(result, tmp, progress)
        (tmp / "report.html").write_text(render_html(summary, tmp), encoding="utf-8")
    return folder / "report.html"
