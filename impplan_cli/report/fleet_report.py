"""The report of a schedule replayed on many logs: one ``report.html`` with the verdicts.

It shows the overall verdict, the per-axis summary over the logs, a row per log (its verdict,
the least margin per axis, its fit) linking to the log's own page (``logs/NAME/report.html``,
the single-log report), and the logs that gave no verdict with their one-line error. It works
from the fleet's ``summary.json`` alone and loads nothing from the network.
"""

from __future__ import annotations

import html
from typing import Any

from impplan_cli.naming import AXES
from impplan_cli.report.replay_report import CSS


def _num(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return html.escape(str(value))


def render_fleet_html(summary: dict[str, Any]) -> str:
    """The page of a fleet's ``summary.json`` (:meth:`FleetReplay.to_json`).

    Raises:
        KeyError, TypeError: ``summary`` lacks what a fleet replay writes.
    """
    verdict = "PASS" if summary["pass"] else "FAIL"
    color = "#1a7f1a" if summary["pass"] else "#b00"
    counts = summary["counts"]
    axis_rows = []
    for axis in AXES:
        row = summary["axes"][axis]
        cls = "ok" if row["pass"] else "bad"
        axis_rows.append(
            f"<tr class='{cls}'><th>{axis}</th><td>{_num(row['pass'])}</td>"
            f"<td>{_num(row['logs_failed'])}</td><td>{_num(row['violations'])}</td>"
            f"<td>{_num(row['worst_margin'])}</td>"
            f"<td style='text-align:left'>{_num(row['worst_margin_log'])}</td>"
            f"<td>{_num(row['max_abs_error'])}</td>"
            f"<td style='text-align:left'>{_num(row['max_abs_error_log'])}</td></tr>"
        )
    log_rows = []
    for log in summary["logs"]:
        name = html.escape(str(log["inputs"]["log"]))
        link = f"<a href='{html.escape(log['page'])}'>{name}</a>" if log.get("page") else name
        cells = "".join(
            f"<td class='{'' if log['axes'][a]['pass'] else 'bad'}'>"
            f"{_num(log['axes'][a]['worst_margin'])}</td>"
            for a in AXES
        )
        fits = [log["axes"][a]["reconstruction_fit_percent"] for a in AXES]
        least_fit = min((f for f in fits if f is not None), default=None)
        cls = "ok" if log["pass"] else "bad"
        log_rows.append(
            f"<tr class='{cls}'><th style='text-align:left'>{link}</th>"
            f"<td>{'pass' if log['pass'] else 'FAIL'}</td>{cells}<td>{_num(least_fit)}</td>"
            f"<td>{len(log.get('warnings') or [])}</td></tr>"
        )
    bad = "".join(
        f"<li><code>{html.escape(str(f['log']))}</code>: {html.escape(str(f['error']))}</li>"
        for f in summary.get("failed") or []
    )
    bad_block = f"<h2>Logs without a verdict</h2><ul>{bad}</ul>" if bad else ""
    axis_heads = "".join(f"<th>{a}</th>" for a in AXES)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>impplan replay of {counts["logs"]} logs: {verdict}</title>
<style>{CSS} .verdict {{ color: {color}; }} td.bad {{ background: #f8e0e0; }}</style></head><body>
<h1>impplan replay of {counts["logs"]} logs</h1>
<p class="verdict">{verdict}</p>
<p>Schedule <code>{html.escape(str(summary["schedule"]))}</code>: {counts["passed"]} logs pass,
{counts["not_passed"]} fail a check, {counts["bad"]} could not be replayed.</p>
{bad_block}
<h2>Per axis over the logs</h2>
<table><tr><th>axis</th><th>pass</th><th>logs failing</th><th>violations</th>
<th>least margin (m, rad)</th><th>in</th><th>peak |x| (m, rad)</th><th>in</th></tr>
{"".join(axis_rows)}</table>
<h2>Per log: least margin to b per axis (m, rad)</h2>
<table><tr><th>log</th><th>verdict</th>{axis_heads}<th>least fit %</th><th>warnings</th></tr>
{"".join(log_rows)}</table>
<p>Each log's page holds its checks, figures and inputs. The margin is b - |x| at the sample
where it is least; a negative margin is a violation.</p>
</body></html>
"""
