"""What a replay's report says beside the checks: the log's events and where a contact model
would change the verdict (how the schedule compares with the fixed gains:
:mod:`impplan_cli.api.replay_compare`).

:meth:`impplan_cli.api.replay.ReplayResult.to_json` puts these in ``summary.json``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.naming import AXES

if TYPE_CHECKING:
    from impplan_cli.api.replay import ReplayResult
    from impplan_cli.signals.load import Event

FloatArray = NDArray[np.float64]

CONTACT_KINDS = ("obstacle", "contact")
"""Event kinds (``kind``, ``name`` or ``event``) that mean the robot touched something: the
force there depends on the motion, which a replay of the logged force does not capture."""

DEFAULT_CONTACT_STIFFNESS = 20000.0
"""The contact stiffness suggested when the log does not show one (N/m, N m/rad)."""

CONTACT_SPAN_S = 5.0
"""Without an event, a contact is looked for this long (s) on either side of the worst sample."""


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
            lo, hi = t_w - CONTACT_SPAN_S, t_w + CONTACT_SPAN_S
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
    """Surface (error coordinates, m or rad) and stiffness (N/m, N m/rad) of a contact on axis
    ``j`` within ``[t0, t1]`` s: where the reconstructed input grows against the position.

    The contact's hinge ``u = a - stiffness (p - s)`` beyond the surface ``s`` is fitted over
    short windows (:func:`impplan_cli.core.replay.contact.fit_contact`) in the measured world
    position on x y z, where a fixed obstacle's surface stays put while the reference moves
    (in the error on roll pitch yaw, or without the position); the surface is then given in
    error coordinates, where ``--contact`` takes it: ``s`` minus the reference (its median over
    the span). Where no window shows a contact, or its surface is not on
    the side of zero the error went (``side``), the logged error's median over the span and
    :data:`DEFAULT_CONTACT_STIFFNESS`.
    """
    from impplan_cli.core.replay.contact import fit_contact

    t = result.t
    use = (t[:-1] >= t0) & (t[:-1] <= t1) & result.data.valid[:-1]
    x = result.data.x[:-1, j][use]
    side = side or -1.0
    if len(x) < 10:
        return float(np.median(result.data.x[:, j])), DEFAULT_CONTACT_STIFFNESS
    middle = float(np.median(x))
    position = result.data.position
    world = position is not None and j < 3 and result.data.source.get("frame", "world") == "world"
    coordinate = position[:-1, j][use] if world and position is not None else x
    ts = float(np.median(np.diff(t))) if len(t) > 1 else 0.0025
    fit = fit_contact(coordinate, result.u[:, j][use], ts)
    if fit is None:
        return middle, DEFAULT_CONTACT_STIFFNESS
    # in error coordinates: the surface less the reference (p - x), its median over the span
    surface = fit.surface - (float(np.median(coordinate - x)) if world else 0.0)
    if side * surface <= 0 or not np.isfinite(surface):
        return middle, DEFAULT_CONTACT_STIFFNESS
    return surface, fit.stiffness
