"""What a replay's report says beside the checks: the log's events, where a contact model
would change the verdict, and how the schedule compares with the fixed gains.

:meth:`impplan_cli.api.replay.ReplayResult.to_json` puts these in ``summary.json``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.naming import AXES, unit

if TYPE_CHECKING:
    from impplan_cli.api.replay import ReplayResult
    from impplan_cli.signals.load import Event

FloatArray = NDArray[np.float64]

CONTACT_KINDS = ("obstacle", "contact")
"""Event kinds (``kind``, ``name`` or ``event``) that mean the robot touched something: the
force there depends on the motion, which a replay of the logged force does not capture."""

DEFAULT_CONTACT_STIFFNESS = 20000.0
"""The contact stiffness suggested when the log does not show one (N/m, N m/rad)."""


def event_label(event: Event) -> str:
    """A short label of ``event`` (:attr:`impplan_cli.signals.load.Event.label`)."""
    return event.label


def event_span(event: Event) -> float:
    """How long ``event`` lasts, s (:attr:`impplan_cli.signals.load.Event.span_s`)."""
    return event.span_s


def events_json(events: Sequence[Event], t: FloatArray) -> list[dict[str, Any]]:
    """The events within the replayed window (or that last into it), in time order."""
    if not len(t):
        return []
    out = []
    for event in events:
        end = event.t + event_span(event)
        if end < t[0] or event.t > t[-1]:
            continue
        data = event.data or {}
        row: dict[str, Any] = {"t": event.t, "label": event_label(event)}
        if span := event_span(event):
            row["duration_s"] = span
        if isinstance(data.get("axis"), str):
            row["axis"] = data["axis"]
        out.append(row)
    return out


def _is_contact(event: Event) -> bool:
    data = event.data or {}
    names = [str(data.get(k, "")).lower() for k in ("kind", "name", "event")]
    return any(kind in name for name in names for kind in CONTACT_KINDS)


def contact_hints(result: ReplayResult) -> list[dict[str, Any]]:
    """Per axis that broke its bound where the force depends on the motion (its worst sample
    within an obstacle or contact event on that axis, or z below the reference: towards the
    ground), a ``--contact`` to try, with the surface and stiffness estimated from the log."""
    out: list[dict[str, Any]] = []
    if result.contacts:
        return out
    run = result.schedule_run
    for j, axis in enumerate(AXES):
        if not run.bounds.violations[j]:
            continue
        t_w = float(run.bounds.t_worst[j])
        inside = [
            e
            for e in result.data.events
            if _is_contact(e)
            and (e.data or {}).get("axis", axis) == axis
            and e.t <= t_w <= e.t + max(event_span(e), 0.5)
        ]
        k = int(np.clip(np.searchsorted(result.t, t_w), 0, len(result.t) - 1))
        towards_ground = axis == "z" and run.x[k, j] < 0
        if not inside and not towards_ground:
            continue
        if inside:
            lo, hi = inside[0].t, inside[0].t + max(event_span(inside[0]), 0.5)
            why = (
                f"its worst sample (t = {t_w:.3f} s) lies within the {event_label(inside[0])} event"
            )
        else:
            lo, hi = float(result.t[0]), float(result.t[-1])
            why = f"its worst sample (t = {t_w:.3f} s) is below the reference, towards the ground"
        position, stiffness = estimate_contact(result, j, lo, hi, side=float(np.sign(run.x[k, j])))
        option = f"{axis},{position:.3g},{stiffness:.3g}"
        out.append(
            {
                "axis": axis,
                "option": f"--contact {option}",
                "position": position,
                "stiffness": stiffness,
                "reason": f"{axis} breaks b where the force depends on the motion: {why}; a "
                "replay holds the logged force fixed, so a softer schedule goes through the "
                f"obstacle. Try --contact {option} (surface and stiffness from the log)",
            }
        )
    return out


def estimate_contact(
    result: ReplayResult, j: int, t0: float, t1: float, *, side: float
) -> tuple[float, float]:
    """Surface (m, rad) and stiffness (N/m, N m/rad) of a contact on axis ``j`` within
    ``[t0, t1]`` s: where the reconstructed input grows against the logged error.

    Inside a contact the input holds ``-stiffness (x - surface)``: over the deeper half of the
    logged error in the span (the side of ``side``), a straight line through ``(x, u)`` gives
    the stiffness (minus its slope) and the surface (where it crosses zero). A slope of the
    wrong sign (no contact shows) gives :data:`DEFAULT_CONTACT_STIFFNESS` at the logged
    error's median over the span.
    """
    t = result.t
    use = (t[:-1] >= t0) & (t[:-1] <= t1) & result.data.valid[:-1]
    x, u = result.data.x[:-1, j][use], result.u[:, j][use]
    side = side or -1.0
    if len(x) < 10:
        return float(np.median(result.data.x[:, j])), DEFAULT_CONTACT_STIFFNESS
    middle = float(np.median(x))
    deep = side * (x - middle) > 0
    if deep.sum() >= 10:
        slope, intercept = np.polyfit(x[deep], u[deep], 1)
        stiffness = -float(slope)
        if stiffness > 0 and np.isfinite(stiffness):
            surface = float(intercept) / stiffness
            if side * (surface - middle) < 0 or not np.isfinite(surface):
                surface = middle
            return surface, stiffness
    return middle, DEFAULT_CONTACT_STIFFNESS


def comparison_notes(result: ReplayResult) -> list[str]:
    """Per ``--compare`` set that kept the bounds with less peak force than the schedule on
    some axes, a plain note of it and of why the schedule still differs."""
    sched = result.schedule_run
    out = []
    for run in result.compare:
        better = [
            j
            for j in range(len(AXES))
            if run.bounds.violations[j] == 0
            and sched.bounds.violations[j] == 0
            and run.figures.peak_force[j] < sched.figures.peak_force[j] * (1 - 1e-3)
        ]
        if not better:
            continue
        figures = ", ".join(
            f"{AXES[j]} {run.figures.peak_force[j]:.3g} against {sched.figures.peak_force[j]:.3g} "
            f"{unit('force', AXES[j])}"
            for j in better
        )
        out.append(
            f"the fixed gains {run.name} kept the bounds on this log with less peak force than "
            f"the schedule on {', '.join(AXES[j] for j in better)} ({figures}). The schedule is "
            "the softest that keeps b for the worst case of the error box it was planned for "
            "(x0_max, xdot0_max: any initial error within it), not for this log's disturbance: "
            "a fixed set that happens to suffice here carries no such guarantee"
        )
    return out
