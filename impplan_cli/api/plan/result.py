"""The result of a plan: its schedule, what it says (feasibility, the remedies of an
infeasible axis, per-axis ranges), its JSON and its file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from impplan_cli.api.plan.options import FloatArray
from impplan_cli.core.planning.schedule import LIMIT_CODES, LIMIT_NAMES, Schedule
from impplan_cli.naming import AXES, per_axis_text, unit
from impplan_cli.report.jsonout import json_object


@dataclass(frozen=True)
class PlanResult:
    """A planned schedule and what it says.

    Attributes:
        schedule: The gains at every sample (with limits, feasibility and peaks).
        d_star: Per constraint (``exact``, ``linear``), per axis ``(min, max)`` of the
            damping before the limits, N s/m / N m s/rad.
        outputs: Files written for this result (filled in by the caller).
        coupled: With the full coupled inertia, how its plan compares with the per-axis one
            (:func:`~impplan_cli.core.coupled.to_schedule.plan_coupled`), else None.
    """

    schedule: Schedule
    d_star: dict[str, tuple[FloatArray, FloatArray]]
    outputs: dict[str, str] = field(default_factory=dict)
    coupled: dict[str, Any] | None = None

    def __repr__(self) -> str:
        s = self.schedule
        span = f"{float(s.t[0]):.3f} .. {float(s.t[-1]):.3f} s" if len(s) > 1 else "constant"
        return (
            f"PlanResult({len(s)} sample(s), {span}, ts = {s.ts:g} s, {s.constraint}; "
            f"d {per_axis_text(s.d.max(axis=0), 'd')} (max); feasible: {self.feasible})"
        )

    @property
    def warnings(self) -> list[str]:
        """What to know before using the schedule: the warnings of the errors it was planned
        from (a short window, repeated stamps), then the plan's own (bounds rows after its
        end, a duration that is not a whole number of steps)."""
        inputs = self.schedule.inputs
        disturbance = inputs.get("disturbance", {})
        infeasible = [] if (text := self.infeasible_warning()) is None else [text]
        return (
            [str(w) for w in disturbance.get("warnings", [])]
            + [str(w) for w in inputs.get("warnings", [])]
            + infeasible
        )

    def infeasible_warning(self) -> str | None:
        """Per axis where b cannot be guaranteed on some samples (the paper's Remark 2): the
        share of samples, the time spans, and what would make it feasible; or None."""
        from impplan_cli.core.planning.spans import false_spans, spans_text

        s = self.schedule
        assert s.feasible is not None
        parts = []
        for j, axis in enumerate(AXES):
            bad = ~s.feasible[:, j]
            if not bad.any():
                continue
            share = 100.0 * np.count_nonzero(bad) / len(s)
            where = spans_text(false_spans(s.t, s.feasible[:, j])) if len(s) > 1 else "always"
            parts.append(f"{axis} on {share:.3g} % of the samples ({where}): {self._remedy(j)}")
        if not parts:
            return None
        return "b cannot be guaranteed within the limits (the paper's Remark 2) on " + "; ".join(
            parts
        )

    def _remedy(self, j: int) -> str:
        """What would make axis ``j`` feasible: the smallest b the limits allow, or the limit
        to raise."""
        s = self.schedule
        assert s.feasible is not None
        axis = AXES[j]
        bad = ~s.feasible[:, j]
        u = unit("b", axis)
        x0 = s.inputs.get("x0_max", {}).get(axis) if isinstance(s.inputs, dict) else None
        b_bad = s.b[bad, j]
        if isinstance(x0, int | float) and np.any(b_bad <= x0):
            return (
                f"b ({b_bad.min():.4g} {u}) is at or below x0_max ({x0:.4g} {u}): raise b above it"
            )
        text = []
        if s.peak is not None:
            peak = s.peak[bad, j]
            finite = peak[np.isfinite(peak)]
            if finite.size:
                text.append(f"b of at least {finite.max():.4g} {u} is guaranteed there")
        if s.limit is not None and s.constraint in self.d_star:
            codes = {LIMIT_NAMES[c] for c in np.unique(s.limit[bad, j])}
            need = float(self.d_star[s.constraint][1][j])  # the most the constraint asks for
            total = "" if s.d_intrinsic is None else " (closed-loop damping)"
            if "u_d" in codes and math.isfinite(need):
                text.append(f"or raise u_d to {need:.4g} {unit('d', axis)}{total}")
            elif others := sorted(codes & {"u_k", "l_k", "l_d"}):
                text.append(f"or relax the {', '.join(others)} limit")
        return ", ".join(text) or "relax b or the limits"

    def axis_summary(self) -> dict[str, dict[str, Any]]:
        """Per axis: ranges of d and k, share of samples at each limit, infeasible samples."""
        s = self.schedule
        assert s.limit is not None
        assert s.feasible is not None
        assert s.peak is not None
        out: dict[str, dict[str, Any]] = {}
        n = len(s)
        for j, axis in enumerate(AXES):
            codes = np.bincount(s.limit[:, j].astype(np.intp), minlength=len(LIMIT_NAMES))
            entry: dict[str, Any] = {
                "d": [float(s.d[:, j].min()), float(s.d[:, j].max())],
                "k": [float(s.k[:, j].min()), float(s.k[:, j].max())],
                "d_star": {
                    name: [float(lo[j]), float(hi[j])] for name, (lo, hi) in self.d_star.items()
                },
                "at_limit": float(1.0 - codes[LIMIT_CODES["none"]] / n),
                "limits": {
                    name: float(codes[i] / n) for i, name in enumerate(LIMIT_NAMES) if codes[i]
                },
                "infeasible": int(n - np.count_nonzero(s.feasible[:, j])),
                "peak_max": float(s.peak[:, j].max()),
                "peak_over_b_max": float((s.peak[:, j] / s.b[:, j]).max()),
            }
            if s.d_total is not None:
                entry["d_total"] = [float(s.d_total[:, j].min()), float(s.d_total[:, j].max())]
            out[axis] = entry
        return out

    @property
    def feasible(self) -> bool:
        """Whether every sample of every axis is guaranteed within its bound and limits."""
        return bool(self.schedule.feasible is not None and self.schedule.feasible.all())

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``impplan plan --json``: the summary, inputs and outputs (no series)."""
        s = self.schedule
        return json_object(
            {
                "constraint": s.constraint,
                "zeta": s.zeta,
                "ts": s.ts,
                "samples": len(s),
                "t": [float(s.t[0]), float(s.t[-1])],
                "constant": s.is_constant(),
                "feasible": self.feasible,
                "axes": self.axis_summary(),
                "inputs": s.inputs,
                "warnings": self.warnings,
                "outputs": dict(self.outputs),
                **({} if self.coupled is None else {"coupled": self.coupled}),
            }
        )

    def write(self, path: str | Path, *, force: bool = False) -> Path:
        """Write the schedule as JSON, CSV or MCAP (from the suffix)."""
        from impplan_cli.files.schedule_write import write_schedule

        written = write_schedule(self.schedule, path, force=force)
        self.outputs["schedule"] = str(written)
        return written
