"""What an error says when no trial could be used: where trials were looked for, the first
rejected ones with their time, axis and reason, and what to try."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

from impplan_cli.api.identify.result import LogTrials
from impplan_cli.core.identification.trials import Rejection


def looked_for(sources: Sequence[Mapping[str, Any]], axes: tuple[str, ...]) -> str:
    events = {str(s.get("events", {}).get("topic", "")) for s in sources} - {""}
    gains = {str(s.get("gains", {}).get("topic", "")) for s in sources} - {""}
    parts = [
        "looked for trial_start/trial_end events"
        + (f" on {', '.join(sorted(events))}" if events else " (the logs have no events topic)"),
        f"spans of constant logged gains on axes {','.join(axes)} (damping gain 0: a hold, "
        "a step, a push or motion from the span's start; a damping gain above 0: a hold or a step)"
        + (f" in {', '.join(sorted(gains))}" if gains else " (the logs have no gains topic)"),
    ]
    return "; ".join(parts) + "; or give a trials table with --trials FILE"


FIRST_SHOWN = 3
"""Rejected trials the error names one by one."""


def first_rejections(rejected: Sequence[Rejection], logs: Sequence[LogTrials]) -> str:
    """The first few rejections, each with its log, time, axis, reason and what was seen."""
    parts = []
    for rej in rejected[:FIRST_SHOWN]:
        span = rej.span
        name = logs[span.source].path.name if span.source < len(logs) else "?"
        label = f" trial {span.label}" if span.label else ""
        parts.append(
            f"{name}{label} {span.axis} at t = {span.start_s:.3f} s ({span.origin}): "
            f"{rej.reason}, {rej.detail}"
        )
    more = len(rejected) - FIRST_SHOWN
    return "; ".join(parts) + (f"; and {more} more" if more > 0 else "")


def rejection_hint(rejected: Sequence[Rejection], logs: Sequence[LogTrials]) -> str:
    """What to try when every trial was rejected."""
    origins = {r.span.origin for r in rejected}
    tips = []
    if "gains" in origins:
        tips.append(
            "the spans come from the logged gains: if the log's events mark the trials in "
            "words of their own, map them with a profile's event_patterns (start/end "
            "regular expressions with named groups axis, k, x0, trial)"
        )
    if origins - {"table"}:
        tips.append("or give the spans yourself with --trials FILE (axis, start, end, k)")
    tips.append("docs/identify.md says what each reason means and how trials are found")
    return "; ".join(tips)


def reasons(rejected: Sequence[Rejection]) -> str:
    counts = Counter(r.reason for r in rejected)
    return ", ".join(f"{n} {reason}" for reason, n in counts.most_common())
