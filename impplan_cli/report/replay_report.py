"""The replay report: figures (PNG and SVG) and one self-contained ``report.html``.

``report.html`` embeds its figures as data URIs and loads nothing from the network, so it
reads offline and can be attached to a CI run. :func:`render_html` works from
``summary.json`` and the PNG files beside it, which is what ``impplan report`` re-renders.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from impplan_cli.naming import AXES, unit
from impplan_cli.outputs import note_input
from impplan_cli.report.figure import envelope, new_figure

if TYPE_CHECKING:
    from impplan_cli.api.replay import ReplayResult
    from impplan_cli.signals.series import ProgressCallback

MAX_POINTS = 20_000
"""Samples drawn per line at most (longer series are decimated for the figures only)."""

CSS = """
body { font-family: sans-serif; margin: 2em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
tr.ok th { background: #e6f4e6; } tr.bad th { background: #f8e0e0; }
.verdict { font-size: 1.6em; font-weight: bold; }
figure { margin: 1em 0; } img { max-width: 100%; }
pre { background: #f6f6f6; padding: 1em; overflow-x: auto; font-size: 0.8em; }
"""

COLORS = {"logged": "0.45", "schedule": "tab:blue", "low": "tab:green", "high": "tab:red"}


def figure_names(axis: str) -> tuple[str, str]:
    """File names of an axis's figure (PNG, SVG)."""
    return f"replay_{axis}.png", f"replay_{axis}.svg"


def write_figures(
    result: ReplayResult, folder: Path, progress: ProgressCallback | None = None
) -> list[Path]:
    """:func:`replay_figure` of every axis as PNG and SVG in ``folder``. Returns the files
    written; ``progress(done, total)`` after each axis's figure."""
    written = []
    for j, axis in enumerate(AXES):
        fig = replay_figure(result, axis)
        png, svg = figure_names(axis)
        fig.savefig(folder / png, dpi=100)
        fig.savefig(folder / svg)
        written += [folder / png, folder / svg]
        if progress is not None:
            progress(j + 1, len(AXES))
    return written


def replay_figure(result: ReplayResult, axis: str) -> Any:
    """One axis: its error against ±b (logged, and replayed under the schedule and the
    comparisons), the gains, and the inertia, as a ``matplotlib.figure.Figure`` (a notebook
    shows it inline; nothing is written).

    Raises:
        ValueError: ``axis`` is not one of :data:`impplan_cli.naming.AXES`.
    """
    j = AXES.index(axis)
    t = result.t

    def line(y: Any) -> tuple[Any, Any]:  # min and max per bucket: every peak shows
        return envelope(t, np.asarray(y), MAX_POINTS)

    runs = [result.schedule_run, *result.compare]
    # Fixed margins (the figure's size and contents do not change): constrained layout
    # would measure every tick label again for each file, most of the figure's time.
    fig = new_figure(figsize=(10, 7.5))
    fig.subplots_adjust(left=0.085, right=0.9, top=0.955, bottom=0.07, hspace=0.12)
    ax_e, ax_g, ax_m = fig.subplots(3, 1, sharex=True, height_ratios=[2.2, 1.2, 0.8])
    b = result.b[:, j]
    t_b, b_line = envelope(t, -b, MAX_POINTS)  # -b, both levels kept where b changes
    ax_e.fill_between(t_b, b_line, -b_line, color="tab:blue", alpha=0.08, label="±b")
    ax_e.plot(t_b, -b_line, color="tab:blue", lw=0.6, alpha=0.5)
    ax_e.plot(t_b, b_line, color="tab:blue", lw=0.6, alpha=0.5)
    ax_e.plot(*line(result.data.x[:, j]), color=COLORS["logged"], lw=0.7, label="logged")
    for i, run in enumerate(runs):
        color = COLORS.get(run.name, f"C{i + 3}")
        ax_e.plot(*line(run.x[:, j]), color=color, lw=0.8, label=f"replay: {run.name}")
    over = np.abs(result.schedule_run.x[:, j]) > b
    if over.any():
        ax_e.plot(
            t[over], result.schedule_run.x[over, j], "x", color="crimson", ms=3, label="violation"
        )
    ax_e.set_ylabel(f"{axis} error [{unit('b', axis)}]")
    ax_e.legend(loc="upper right", fontsize=7, ncol=3)
    ax_e.set_title(f"{axis}: replayed error under the schedule and the comparisons")
    for i, run in enumerate(runs):
        color = COLORS.get(run.name, f"C{i + 3}")
        ax_g.plot(*line(run.d[:, j]), color=color, lw=0.9, label=f"d {run.name}")
    ax_g.set_ylabel(f"d [{unit('d', axis)}]")
    ax_k = ax_g.twinx()
    for i, run in enumerate(runs):
        color = COLORS.get(run.name, f"C{i + 3}")
        ax_k.plot(*line(run.k[:, j]), color=color, lw=0.9, ls="--")
    ax_k.set_ylabel(f"k [{unit('k', axis)}] (dashed)")
    ax_g.legend(loc="upper right", fontsize=7, ncol=3)
    ax_m.plot(*line(result.m[:, j]), color="tab:purple", lw=0.9)
    ax_m.set_ylabel(f"m [{unit('m', axis)}]")
    ax_m.set_xlabel("t [s]")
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


def render_html(summary: dict[str, Any], folder: Path) -> str:
    """The report page for ``summary`` (a ``summary.json``) with the PNGs found in ``folder``
    (the ones not found are listed on the page; :func:`missing_figures` names them).

    Raises:
        KeyError, TypeError, ValueError: ``summary`` lacks what a replay writes.
    """
    verdict = "PASS" if summary["pass"] else "FAIL"
    rows = []
    cols = [
        ("max_abs_error", "peak |x| (m, rad)"),
        ("bound_min", "min b (m, rad)"),
        ("worst_margin", "worst margin (m, rad)"),
        ("violations", "violations"),
        ("stability_ok", "stable (eq. 24)"),
        ("limits_ok", "within limits"),
        ("peak_force", "peak force (N, N m)"),
        ("rms_force", "RMS force (N, N m)"),
        ("reconstruction_fit_percent", "fit %"),
        ("pass", "pass"),
    ]
    least = summary.get("inputs", {}).get("min_fit_percent")
    if least is not None:  # --min-fit: the fit is one of the checks
        cols.insert(-1, ("fit_ok", f"fit &ge; {_fmt(float(least))} %"))
    for axis in AXES:
        row = summary["axes"][axis]
        cells = "".join(f"<td>{_fmt(row.get(key))}</td>" for key, _ in cols)
        cls = "ok" if row.get("pass") else "bad"
        rows.append(f"<tr class='{cls}'><th>{axis}</th>{cells}</tr>")
    head = "".join(f"<th>{label}</th>" for _, label in cols)
    compare_rows = []
    for name, run in [("schedule", {"axes": summary["axes"]}), *summary.get("compare", {}).items()]:
        cells = "".join(
            f"<td>{_fmt(run['axes'][a]['max_abs_error'])} / {_fmt(run['axes'][a]['peak_force'])}"
            f" / {_fmt(run['axes'][a]['violations'])}</td>"
            for a in AXES
        )
        compare_rows.append(f"<tr><th>{html.escape(name)}</th>{cells}</tr>")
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
                f"<figcaption>{axis} (also <code>{svg}</code>)</figcaption></figure>"
            )
    if missing := missing_figures(folder):
        figures.append(
            f"<p>Not found in the report's folder: {html.escape(', '.join(missing))}.</p>"
        )
    notes = "".join(f"<li>{html.escape(str(w))}</li>" for w in summary.get("warnings") or [])
    warnings = f"<h2>Warnings</h2><ul>{notes}</ul>" if notes else ""
    inputs = summary.get("inputs", {})
    color = "#1a7f1a" if summary["pass"] else "#b00"
    t0, t1 = (_fmt(v) for v in summary["window"])
    log = html.escape(str(inputs.get("log", "")))
    schedule = html.escape(str(inputs.get("schedule", "")))
    axis_heads = "".join(f"<th>{a}</th>" for a in AXES)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>impplan replay: {verdict}</title>
<style>{CSS} .verdict {{ color: {color}; }}</style></head><body>
<h1>impplan replay</h1>
<p class="verdict">{verdict}</p>
<p>{summary.get("samples", 0)} samples, t = {t0} .. {t1} s of <code>{log}</code>
under <code>{schedule}</code>.</p>
{warnings}
<h2>Checks per axis (schedule)</h2>
<table><tr><th>axis</th>{head}</tr>{"".join(rows)}</table>
<p>Forces are the impedance force k x + d x' (N, N m). "fit %" says how well the logged
gains, replayed with the reconstructed disturbance, reproduce the logged error: the
replay's own validity.</p>
<h2>Comparison: peak |x| / peak force / violations</h2>
<table><tr><th>gains</th>{axis_heads}</tr>{"".join(compare_rows)}</table>
<h2>Figures</h2>
{"".join(figures)}
<h2>Inputs</h2>
<pre>{html.escape(json.dumps(inputs, indent=2))}</pre>
</body></html>
"""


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
