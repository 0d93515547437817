"""The chain's report: one self-contained ``report.html`` of the errors found, the
identification, the plan and the replays, from the commands' own outputs.

Built from the pieces of :mod:`.replay_report` (its style, tables and verdict sections);
figures are embedded as data URIs, so the page reads offline and can be attached alone.
The files are read by :mod:`impplan_cli.files.report_inputs`; this module only renders.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES, unit
from impplan_cli.outputs import note_input
from impplan_cli.report.replay_report import (
    CSS,
    _fmt,
    _table,
    _verdict,
    comparison_section,
    figure_names,
    verdict_section,
)

if TYPE_CHECKING:
    from impplan_cli.core.planning.schedule import Schedule
    from impplan_cli.files.report_inputs import ReportInput

RENDER_ERRORS = (KeyError, TypeError, ValueError, IndexError, AttributeError)


def _code(value: Any) -> str:
    return f"<code>{html.escape(str(value))}</code>"


def _range(values: Any) -> str:
    lo, hi = float(np.min(values)), float(np.max(values))
    return _fmt(lo) if lo == hi else f"{_fmt(lo)} - {_fmt(hi)}"


def _interval(value: Any) -> str:
    if not isinstance(value, list) or len(value) != 2:
        return "-"
    return f"[{_fmt(value[0])}, {_fmt(value[1])}]"


def _items(notes: Sequence[Any]) -> str:
    return "<ul>" + "".join(f"<li>{html.escape(str(n))}</li>" for n in notes) + "</ul>"


def errors_section(part: ReportInput) -> str:
    """Per axis ``x0_max`` and ``xdot0_max``, the time (and with several logs, the log) of
    the sample that sets each, and how they were taken."""
    data = part.data
    t_peak = data.get("t_peak") or {}
    worst = data.get("worst_log") or {}
    rows = []
    for axis in AXES:
        cells = [axis]
        for key in ("x0_max", "xdot0_max"):
            cells += [
                f"{_fmt(float(data[key][axis]))} {unit(key, axis)}",
                _fmt((t_peak.get(key) or {}).get(axis)),
            ]
            if worst:
                cells.append(_code((worst.get(key) or {}).get(axis, "-")))
        rows.append(("", cells))
    head = ["axis", "x0_max", "at t (s)", "xdot0_max", "at t (s)"]
    if worst:
        head = ["axis", "x0_max", "at t (s)", "in log", "xdot0_max", "at t (s)", "in log"]
    window = data.get("window") or [None, None]
    pct = data.get("percentile")
    frame = (data.get("signals") or {}).get("frame", "world")
    how = "the largest absolute error" if pct is None else f"the {_fmt(pct)} th percentile"
    gaps = data.get("gaps") or []
    out = [
        "<h2 id='errors'>Errors found</h2>",
        f"<p>From {_code(part.path)}: {how} over {_fmt(data.get('samples'))} valid samples, "
        f"t = {_fmt(window[0])} .. {_fmt(window[1])} s of {_code(data.get('log', ''))}, in the "
        f"{html.escape(str(frame))} frame. These are the worst-case initial errors the plan "
        "keeps within the bounds.</p>",
        _table(head, rows),
    ]
    if gaps:
        out.append(f"<p>{len(gaps)} gaps in the signals (their samples left out).</p>")
    if warnings := data.get("warnings"):
        out.append("<p>Warnings:</p>" + _items(warnings))
    return "".join(out)


def identify_section(part: ReportInput) -> str:
    """Per identified axis the mass and the intrinsic damping with their 95 % intervals, the
    fit, and the trials by protocol; each log's trials; the axes not identified."""
    data = part.data
    rows = []
    for axis, r in data["axes"].items():
        protocols = r.get("protocols") or {}
        rows.append(
            (
                "",
                [
                    html.escape(axis),
                    f"{_fmt(r.get('m'))}{' (given)' if r.get('m_fixed') else ''}",
                    _interval(r.get("m_ci95")),
                    _fmt(r["d_intrinsic"]),
                    _interval(r.get("d_intrinsic_ci95")),
                    _fmt(r.get("fit_percent")),
                    _fmt(r.get("cv_fit_percent")),
                    _fmt(r.get("trials_used")),
                    _fmt(len(r.get("trials_rejected") or [])),
                    html.escape(", ".join(f"{k} {v}" for k, v in protocols.items()) or "-"),
                ],
            )
        )
    head = ["axis", "m", "m 95 %", "d_intrinsic", "d_intrinsic 95 %", "fit %", "CV fit %"]
    head += ["trials", "rejected", "protocols"]
    sources = [
        (
            "",
            [
                _code(s.get("log", "")),
                html.escape(str(s.get("trials_from", "-"))),
                _fmt(s.get("trials_found")),
                _fmt(s.get("trials_accepted")),
                html.escape(", ".join(f"{k} {v}" for k, v in (s.get("protocols") or {}).items()))
                or "-",
            ],
        )
        for s in data.get("source") or []
    ]
    out = [
        "<h2 id='identification'>Identification</h2>",
        f"<p>From {_code(part.path)}. m in kg (x y z), kg m^2 (roll pitch yaw); d_intrinsic in "
        "N s/m, N m s/rad; the fit is the NRMSE fit of the fitted free responses to the "
        "trials, the CV fit that of each stiffness predicted from the others.</p>",
        _table(head, rows),
        _table(["log", "trials from", "found", "accepted", "protocols"], sources),
    ]
    if skipped := data.get("skipped"):
        out.append("<p>Not identified:</p>" + _items([f"{a}: {why}" for a, why in skipped.items()]))
    if warnings := data.get("warnings"):
        out.append("<p>Warnings:</p>" + _items(warnings))
    return "".join(out)


def _png(fig: Any) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return base64.b64encode(buffer.getvalue()).decode()


def _bounds_text(inputs: dict[str, Any]) -> str:
    bounds = inputs.get("bounds") or {}
    if table := bounds.get("table"):
        source = bounds.get("file") or bounds.get("events") or "a table"
        rows = "; ".join(
            f"from {_fmt(row['t'])} s: " + " ".join(_fmt(v) for v in row["b"]) for row in table
        )
        return f"bounds from {_code(source)} ({html.escape(rows)})"
    if "constant" in bounds:
        return "constant bounds " + html.escape(" ".join(_fmt(v) for v in bounds["constant"]))
    return "bounds as the schedule gives them"


def schedule_section(part: ReportInput) -> str:
    """A schedule's figure (that of ``impplan plan --plot``), what it was planned from, and
    per axis the ranges of m, b, d and k, the limits that set d and where b is not
    guaranteed."""
    from impplan_cli.core.planning.schedule import LIMIT_NAMES
    from impplan_cli.core.planning.spans import false_spans, spans_text
    from impplan_cli.report.plan_figure import schedule_figure

    s: Schedule = part.data
    inputs = s.inputs if isinstance(s.inputs, dict) else {}
    rows = []
    for j, axis in enumerate(AXES):
        limits = "-"
        if s.limit is not None:
            counts = np.bincount(s.limit[:, j].astype(np.intp), minlength=len(LIMIT_NAMES))
            limits = ", ".join(
                f"{name} {100.0 * c / len(s):.3g} %"
                for name, c in zip(LIMIT_NAMES, counts, strict=True)
                if c
            )
        where = "-"
        if s.feasible is not None and not s.feasible[:, j].all():
            bad = int(np.count_nonzero(~s.feasible[:, j]))
            where = f"{bad} samples: {spans_text(false_spans(s.t, s.feasible[:, j]))}"
        peak_b = "-" if s.peak is None else _fmt(float(np.max(s.peak[:, j] / s.b[:, j])))
        rows.append(
            (
                "fail" if where != "-" else "",
                [
                    axis,
                    _range(s.m[:, j]),
                    _range(s.b[:, j]),
                    _range(s.d[:, j]),
                    "-" if s.d_total is None else _range(s.d_total[:, j]),
                    _range(s.k[:, j]),
                    html.escape(limits),
                    html.escape(where),
                    peak_b,
                ],
            )
        )
    head = ["axis", "m", "b", "d", "d_total", "k", "d set by", "b not guaranteed", "peak / b"]
    inertia = inputs.get("inertia") or {}
    if "log" in inertia:
        inertia_text = f"the inertia of {_code(inertia['log'])}"
    elif "constant" in inertia:
        inertia_text = "constant inertia " + html.escape(
            " ".join(_fmt(v) for v in inertia["constant"])
        )
    else:
        inertia_text = "the schedule's inertia"
    disturbance = inputs.get("disturbance") or {}
    errors = disturbance.get("errors") or disturbance.get("walk_log") or "given values"
    identified = (inputs.get("identified") or {}).get("file")
    kind = "constant gains" if s.is_constant() else "time-varying gains"
    span = f"t = {_fmt(float(s.t[0]))} .. {_fmt(float(s.t[-1]))} s"
    fig = schedule_figure(s)
    return "".join(
        [
            f"<h3>{_code(part.path.name)}: {kind}</h3>",
            f"<p>{_code(part.path)}: {len(s)} samples at ts = {_fmt(s.ts)} s, {span}, "
            f"{html.escape(str(s.constraint or 'hand-written'))} constraint, zeta = "
            f"{_fmt(s.zeta)}. Planned over {inertia_text}, {_bounds_text(inputs)}, for the "
            f"errors of {_code(errors)}"
            + (f", the intrinsic damping of {_code(identified)}" if identified else "")
            + ".</p>",
            _table(head, rows),
            "<p>m in kg, kg m^2; b in m, rad; d, d_total (d + d_intrinsic, what the limits "
            "bound) in N s/m, N m s/rad; k in N/m, N m/rad. Peak / b: the largest guaranteed "
            "worst-case peak over b, above 1 only where b is not guaranteed.</p>",
            f"<figure><img alt='the schedule {html.escape(part.path.name)}' "
            f"src='data:image/png;base64,{_png(fig)}'><figcaption>{_code(part.path.name)}: "
            "inertia, damping, stiffness and bounds over time (as impplan plan --plot)"
            "</figcaption></figure>",
        ]
    )


def main_axis(summary: dict[str, Any]) -> str:
    """The axis a replay's main figure shows: the first that fails, else the first
    inconclusive, else the one of least margin relative to its bound."""
    axes = summary["axes"]
    for word in ("fail", "inconclusive"):
        for axis in AXES:
            if axes[axis]["verdict"] == word:
                return axis

    def share(axis: str) -> float:
        r = axes[axis]
        b = r.get("b_at_worst")
        return float(r["worst_margin"]) / float(b) if b else float("inf")

    return min(AXES, key=share)


def _figure(folder: Any, axis: str, caption: str) -> str:
    png, _ = figure_names(axis)
    path = folder / png
    if not path.exists():
        return f"<p>{html.escape(png)} is not beside the summary.</p>"
    note_input(path)  # the report may not overwrite what it embeds
    data = base64.b64encode(path.read_bytes()).decode()
    return (
        f"<figure><img alt='replay of axis {axis}' src='data:image/png;base64,{data}'>"
        f"<figcaption>{caption}</figcaption></figure>"
    )


def replay_section(part: ReportInput, index: int) -> str:
    """One replay: its verdict and reason, the verdict per axis with reasons and the tables
    of its own report, its main figure, and the other axes and the comparison folded."""
    s = part.data
    inputs = s.get("inputs") or {}
    log = inputs.get("log", "")
    if "counts" in s:  # several logs
        return _fleet_section(part, index)
    axis = main_axis(s)
    folder = part.path.parent
    others = "".join(_figure(folder, a, a) for a in AXES if a != axis)
    t0, t1 = s["window"]
    return "".join(
        [
            f"<h3 id='replay-{index}'>{_code(log)}: {_verdict(s['verdict'])}</h3>",
            f"<p>{html.escape(str(s['reason']))}. {s.get('samples', 0)} samples, t = "
            f"{_fmt(t0)} .. {_fmt(t1)} s, under {_code(inputs.get('schedule', ''))} "
            f"({_code(part.path)}).</p>",
            _items(s["warnings"]) if s.get("warnings") else "",
            verdict_section(s, level=4),
            _figure(
                folder,
                axis,
                f"{axis}, the axis of {'least margin' if s['pass'] else 'its verdict'}",
            ),
            f"<details><summary>the other axes, and the schedule against fixed gains</summary>"
            f"{others}{comparison_section(s, level=4)}</details>",
        ]
    )


def _fleet_section(part: ReportInput, index: int) -> str:
    s = part.data
    counts = s["counts"]
    rows = []
    for r in s.get("logs") or []:
        word = str(r.get("verdict", ""))
        log = (r.get("inputs") or {}).get("log", "")
        rows.append((word, [_code(log), _verdict(word), html.escape(str(r.get("reason", "")))]))
    rows += [("fail", [_code(f["log"]), "bad log", html.escape(f["error"])]) for f in s["failed"]]
    return "".join(
        [
            f"<h3 id='replay-{index}'>{counts['logs']} logs under "
            f"{_code(s.get('schedule', ''))}: {_verdict(s['verdict'])}</h3>",
            f"<p>From {_code(part.path)}: {counts['passed']} pass, {counts['not_passed']} do "
            f"not, {counts['bad']} could not be replayed. Each log's page is in that folder.</p>",
            _table(["log", "verdict", "reason"], rows),
        ]
    )


def _guarded(render: Any, part: ReportInput, *args: Any) -> str:
    """``render(part)``; a file that lacks what its command writes is a ConfigError."""
    try:
        return str(render(part, *args))
    except RENDER_ERRORS as err:
        raise ConfigError(
            "not complete",
            value=f"{type(err).__name__}: {err}",
            path=part.path,
            hint="give the file the command wrote, unedited",
        ) from None


def render_chain(
    *,
    errors: ReportInput | None = None,
    identified: ReportInput | None = None,
    schedules: Sequence[ReportInput] = (),
    replays: Sequence[ReportInput] = (),
) -> str:
    """The chain's page: the sections of the parts given (at least one), in the chain's
    order: errors, identification, plan, replays.

    Raises:
        ConfigError: A part lacks what its command writes.
    """
    verdicts = [str(r.data["verdict"]) for r in replays]
    sections, contents = [], []
    if errors is not None:
        sections.append(_guarded(errors_section, errors))
        contents.append("<a href='#errors'>errors found</a>")
    if identified is not None:
        sections.append(_guarded(identify_section, identified))
        contents.append("<a href='#identification'>identification</a>")
    if schedules:
        sections.append("<h2 id='plan'>Plan</h2>")
        sections += [_guarded(schedule_section, part) for part in schedules]
        contents.append("<a href='#plan'>plan</a>")
    if replays:
        summary = ", ".join(f"{verdicts.count(w)} {w}" for w in ("pass", "fail", "inconclusive"))
        sections.append(
            f"<h2 id='replays'>Replays</h2><p>{len(replays)} replays: {summary}. Each log's "
            "disturbance, reconstructed from its error and its logged gains, replayed under "
            "the schedule.</p>"
        )
        sections += [_guarded(replay_section, part, i) for i, part in enumerate(replays)]
        contents.append("<a href='#replays'>replays</a>")
    overall = (
        "fail"
        if "fail" in verdicts
        else "inconclusive"
        if "inconclusive" in verdicts
        else "pass"
        if verdicts
        else ""
    )
    head = f"<p class='verdict'>replays: {_verdict(overall)}</p>" if overall else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>impplan report{": " + html.escape(overall) if overall else ""}</title>
<style>{CSS}</style></head><body>
<h1>impplan: errors, identification, plan, replay</h1>
{head}
<p>{" &middot; ".join(contents)}</p>
{"".join(sections)}
</body></html>
"""
