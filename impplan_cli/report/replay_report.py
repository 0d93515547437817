"""The replay report: ``summary.json``, the figures (PNG and SVG, :mod:`.replay_figures`) and
one self-contained ``report.html``.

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

from impplan_cli.naming import AXES
from impplan_cli.outputs import note_input
from impplan_cli.report.replay_figures import (
    DPI,
    FIGSIZE,
    display_points,
    figure_names,
    replay_figure,
    write_figures,
)

if TYPE_CHECKING:
    from impplan_cli.api.replay import ReplayResult
    from impplan_cli.report.figure_worker import FigureWorker
    from impplan_cli.signals.series import ProgressCallback

__all__ = [  # the figures' names too, from here as before
    "CSS",
    "DPI",
    "FIGSIZE",
    "comparison_section",
    "display_points",
    "events_section",
    "figure_names",
    "figure_section",
    "missing_figures",
    "render_html",
    "replay_figure",
    "verdict_section",
    "write_figures",
    "write_report",
]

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
    summary: dict[str, Any] | None = None,
    worker: FigureWorker | None = None,
) -> Path:
    """Write ``summary.json``, the figures and ``report.html`` into ``folder``, atomically;
    ``progress(done, total)`` while the figures are drawn (a second or two).

    ``summary`` is ``result.to_json()`` if the caller has it already (it takes a while on a
    long log with ``--compare``: the comparisons' worst cases); otherwise it is made here.
    With ``worker`` (:func:`.figure_worker.figure_worker`, started before the replay), the
    figures are drawn by its processes while the summary is made, and here only those it did
    not write.
    """
    from impplan_cli.outputs import atomic_output
    from impplan_cli.report.jsonout import dumps
    from impplan_cli.report.replay_figure_data import axis_figure

    folder = Path(folder)
    with atomic_output(folder, force=force, directory=True) as tmp:
        tmp.mkdir()
        figures = [axis_figure(result, axis) for axis in AXES]
        if worker is not None:  # drawn while the summary is made
            worker.send(figures, tmp)
        if summary is None:
            summary = result.to_json()
        (tmp / "summary.json").write_text(dumps(summary) + "\n", encoding="utf-8")
        done = worker.collect(progress) if worker is not None else set()
        if rest := [f for f in figures if f.axis not in done]:
            write_figures(rest, tmp, progress)
        (tmp / "report.html").write_text(render_html(summary, tmp), encoding="utf-8")
    return folder / "report.html"
