"""What :func:`~impplan_cli.api.replay.replay_log` returns: the model's runs under each set of
gains (:class:`Run`), their verdicts (:class:`Verdict`) and the whole replay
(:class:`ReplayResult`), whose :meth:`~ReplayResult.to_json` is ``summary.json``."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.api.replay_inputs import (
    Contact,
    six_text,
)
from impplan_cli.core.replay import model as rp
from impplan_cli.core.replay.validity import Validity
from impplan_cli.naming import AXES, unit
from impplan_cli.report.jsonout import to_jsonable
from impplan_cli.signals.load import (
    TrackingData,
    recovered_json,
    source_notes,
)

if TYPE_CHECKING:
    pass

FloatArray = NDArray[np.float64]

LIMIT_TOLERANCE = 1e-9
"""Relative slack allowed when checking gains against limits (rounding in files)."""

VERDICTS = ("pass", "fail", "inconclusive")
"""A replay's verdicts: every check held; a bound, limit or stability check broke; or the
replay cannot vouch for the robot (the model does not reproduce the log, or the plan could not
guarantee the bound there)."""


@dataclass(frozen=True)
class Verdict:
    """One verdict (:data:`VERDICTS`) and its reason in one line."""

    verdict: str
    reason: str

    def to_json(self) -> dict[str, str]:
        return {"verdict": self.verdict, "reason": self.reason}


@dataclass(frozen=True)
class Run:
    """The model's response under one set of gains.

    Attributes:
        name: ``schedule``, ``logged``, a preset name or the comparison's text.
        d, k: (N, 6) controller gains on the replay's time base.
        figures: Its bound check and impedance-force figures (valid samples only).
        max_abs_all: (6,) max |x| over every sample, valid or not.
        states: Computes ``(x, xdot)``; :attr:`x` and :attr:`xdot` call it once, when first
            read (the figures come from a pass that keeps no states).
    """

    name: str
    d: FloatArray
    k: FloatArray
    figures: rp.RunFigures
    max_abs_all: FloatArray
    states: Callable[[], tuple[FloatArray, FloatArray]] = field(repr=False)

    @cached_property
    def _states(self) -> tuple[FloatArray, FloatArray]:
        return self.states()

    @property
    def x(self) -> FloatArray:
        """(N, 6) replayed error, m (rad)."""
        return self._states[0]

    @property
    def xdot(self) -> FloatArray:
        """(N, 6) replayed error rate, m/s (rad/s)."""
        return self._states[1]

    @property
    def bounds(self) -> rp.BoundCheck:
        """The check of ``x`` against the schedule's bounds."""
        return self.figures.bounds

    @property
    def force(self) -> FloatArray:
        """(N, 6) impedance force ``k x + d x'``, N (N m) (computed on each access)."""
        return rp.impedance_force(self.x, self.xdot, self.d, self.k)

    def axis_json(self, j: int, b: FloatArray, t: FloatArray) -> dict[str, Any]:
        """Figures of axis ``j``; ``b`` (N, 6) and ``t`` (N,) give the bound at the worst
        sample."""
        b_worst = _at(b[:, j], t, float(self.bounds.t_worst[j]))
        return {
            "max_abs_error": float(self.bounds.max_abs_error[j]),
            "worst_margin": float(self.bounds.worst_margin[j]),
            "t_worst": float(self.bounds.t_worst[j]),
            "b_at_worst": b_worst,
            "abs_error_at_worst": b_worst - float(self.bounds.worst_margin[j]),
            "violations": int(self.bounds.violations[j]),
            "peak_force": float(self.figures.peak_force[j]),
            "rms_force": float(self.figures.rms_force[j]),
        }


def _at(values: FloatArray, t: FloatArray, when: float) -> float:
    """``values`` at the sample of time ``when`` (NaN for no such time)."""
    if not (len(t) and np.isfinite(when)):
        return math.nan
    return float(values[int(np.clip(np.searchsorted(t, when), 0, len(t) - 1))])


def _limit(value: Any) -> float:
    """A schedule's x0_max or xdot0_max for one axis; no limit where it gives no number."""
    number = isinstance(value, int | float) and not isinstance(value, bool)
    return float(value) if number else math.inf


@dataclass(frozen=True)
class ReplayResult:
    """What a replay found; :meth:`to_json` is ``summary.json``.

    Attributes:
        data: The log's tracking data (the logged error ``data.x``, (N, 6), m / rad).
        t: (N,) sample times, s from the log's first message.
        m: (N, 6) inertia at each sample, kg / kg m^2.
        b: (N, 6) the schedule's bounds at each sample, m / rad.
        u: (N - 1, 6) reconstructed input ``-F_ext`` held over each step, N / N m.
        logged: The model under the logged gains (its agreement with the log is the validity).
        schedule_run: The model under the schedule's gains.
        compare: The model under each ``compare`` gain set.
        reconstruction_fit: (6,) NRMSE fit of ``logged`` to the log, %, NaN where the logged
            error does not move.
        stability_min_slack: (6,) least slack of the schedule's eq. 24 over its steps (> 0:
            stable), N s/m / N m s/rad.
        limit_violations: (6,) samples whose closed-loop gains leave the limits.
        validity: The replay's residual against the log's noise, per axis.
        feasible: (N, 6) the samples the plan guarantees b for, or None (a hand-written
            schedule says nothing of it).
        contacts: The contact springs modelled.
        schedule_limit: (N, 6) what limited the schedule's damping at each replayed sample
            (codes into :data:`impplan_cli.core.planning.schedule.LIMIT_NAMES`), or None (a
            hand-written schedule says nothing of it).
        inputs: What was replayed with what (files, hashes, options), as in ``summary.json``.
    """

    data: TrackingData
    t: FloatArray
    m: FloatArray
    b: FloatArray
    u: FloatArray
    logged: Run
    schedule_run: Run
    compare: tuple[Run, ...]
    reconstruction_fit: FloatArray
    stability_min_slack: FloatArray
    limit_violations: NDArray[np.int64]
    validity: Validity
    feasible: NDArray[np.bool_] | None = None
    contacts: tuple[Contact, ...] = ()
    schedule_limit: NDArray[np.int8] | None = None
    inputs: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        fit = ", ".join(
            f"{a} {f:.0f} %" for a, f in zip(AXES, self.reconstruction_fit, strict=True)
        )
        return (
            f"ReplayResult({self.data.path.name}: {len(self.t)} samples; "
            f"{self.verdict.verdict}: {self.verdict.reason}; fit {fit}; "
            f"{len(self.warnings)} warning(s))"
        )[:380]

    @property
    def stability_ok(self) -> NDArray[np.bool_]:
        """(6,) eq. 24 holds at every step of the schedule."""
        return np.asarray(self.stability_min_slack > 0)

    @property
    def fit_ok(self) -> NDArray[np.bool_]:
        """(6,) the replay reproduces the log well enough to vouch for the rest: a fit of at
        least ``min_fit`` or a residual within the log's noise (:attr:`validity`)."""
        return self.validity.trusted

    @property
    def infeasible(self) -> NDArray[np.int64]:
        """(6,) replayed samples the plan marked infeasible (0 without that information)."""
        if self.feasible is None:
            return np.zeros(len(AXES), np.int64)
        return np.asarray(np.count_nonzero(~self.feasible, axis=0), np.int64)

    def axis_verdict(self, j: int) -> Verdict:
        """The verdict of axis ``j`` and why."""
        bounds = self.schedule_run.bounds
        axis = AXES[j]
        fails = []
        if n := int(bounds.violations[j]):
            t_w = float(bounds.t_worst[j])
            b_w = _at(self.b[:, j], self.t, t_w)
            fails.append(
                f"{n} samples beyond b (|x| {b_w - float(bounds.worst_margin[j]):.4g} "
                f"{unit('b', axis)} at t = {t_w:.3f} s, b there {b_w:.4g})"
            )
        if not self.stability_ok[j]:
            fails.append(self._stability_failure(j))
        if n := int(self.limit_violations[j]):
            fails.append(f"{n} samples outside the gain limits")
        if fails:
            return Verdict("fail", "; ".join(fails))
        if not self.validity.trusted[j]:
            return Verdict("inconclusive", self.validity.reason(j))
        if n := int(self.infeasible[j]):
            return Verdict(
                "inconclusive",
                f"the plan cannot guarantee b on {n} of {len(self.t)} samples "
                f"({100 * n / max(len(self.t), 1):.0f} %) of this window (the paper's Remark 2)",
            )
        return Verdict(
            "pass",
            f"within b (least margin {float(bounds.worst_margin[j]):.4g} {unit('b', axis)} "
            f"at t = {float(bounds.t_worst[j]):.3f} s), stable, within the limits; "
            + self.validity.reason(j),
        )

    def _stability_failure(self, j: int) -> str:
        """Why the stability check failed on axis ``j``."""
        about = self.inputs.get("stability") or {}
        if about.get("check") != "lyapunov":
            return f"eq. 24 violated (least slack {self.stability_min_slack[j]:.3g})"
        worst = about.get("max_decrease")
        grows = "without bound" if worst is None else f"by up to {worst:.3g} of itself"
        return (
            f"the plan's Lyapunov condition fails on {about.get('violated_steps')} step(s) "
            f"from t = {about.get('first_violated_t'):.3f} s (V grows {grows} in a step)"
        )

    @property
    def axis_verdicts(self) -> tuple[Verdict, ...]:
        """:meth:`axis_verdict` of every axis, in axis order."""
        return tuple(self.axis_verdict(j) for j in range(len(AXES)))

    @property
    def verdict(self) -> Verdict:
        """The overall verdict: ``fail`` if an axis failed, else ``inconclusive`` if one is,
        else ``pass``; the reason names the axes."""
        verdicts = self.axis_verdicts
        for kind in ("fail", "inconclusive"):
            axes = [a for a, v in zip(AXES, verdicts, strict=True) if v.verdict == kind]
            if axes:
                what = "a check failed on" if kind == "fail" else "the replay cannot vouch for"
                return Verdict(kind, f"{what} {', '.join(axes)}")
        return Verdict("pass", "every axis within its bound, stable and within the limits")

    @property
    def axis_pass(self) -> NDArray[np.bool_]:
        """(6,) the axis's verdict is ``pass``."""
        return np.array([v.verdict == "pass" for v in self.axis_verdicts])

    @property
    def passed(self) -> bool:
        """The overall verdict is ``pass``."""
        return self.verdict.verdict == "pass"

    @property
    def warnings(self) -> list[str]:
        """What limits the trust in the checks: samples the plan could not guarantee b for,
        and a start from errors larger than the schedule's bounds are guaranteed for."""
        out = []
        stability = self.inputs.get("stability") or {}
        if stability.get("note"):
            out.append(str(stability["note"]))
        infeasible = self.inputs.get("schedule_infeasible") or {}
        if bad := {a: n for a, n in infeasible.items() if n}:
            out.append(
                "the schedule cannot guarantee b for "
                + ", ".join(f"{n} samples on {a}" for a, n in bad.items())
                + " of this window (the plan marked them infeasible: b <= x0_max, or no d within "
                "the limits)"
            )
        if (ignored := self.inputs.get("logged_gains_ignored")) is not None:
            out.append(
                f"the log has its own gains signal, which was used: --logged-gains {ignored} "
                "was not (it is for logs without one)"
            )
        if (planned := self.inputs.get("schedule_d_intrinsic")) is not None:
            given = self.inputs.get("d_intrinsic")
            out.append(
                f"the intrinsic damping given ({six_text(given)}) differs from the one the "
                f"schedule was planned with ({six_text(planned)}): the replayed closed loop is "
                "not the one the plan assumed"
            )
        x0_max, xdot0_max = (
            self.inputs.get("schedule_x0_max"),
            self.inputs.get("schedule_xdot0_max"),
        )
        if isinstance(x0_max, dict) and isinstance(xdot0_max, dict) and len(self.t):
            x0, xd0 = np.abs(self.data.x[0]), np.abs(self.data.xdot[0])
            above = [
                a
                for j, a in enumerate(AXES)
                if x0[j] > _limit(x0_max.get(a)) or xd0[j] > _limit(xdot0_max.get(a))
            ]
            if above:
                out.append(
                    f"the replay starts at t = {self.t[0]:.3f} s from errors above the schedule's "
                    f"x0_max or xdot0_max on {', '.join(above)}: its bound b is guaranteed only "
                    "from initial errors within them (start the window elsewhere)"
                )
        if held := self.inputs.get("schedule_held"):
            where = " and ".join(
                f"{held[k]:.3g} s {side} it"
                for k, side in (("before_s", "before"), ("after_s", "after"))
                if k in held
            )
            out.append(
                f"the log runs {where} (its stamps and the schedule's are on clocks a latency "
                "apart, say): the schedule's first or last gains are held there"
            )
        if (frame := self.inputs.get("schedule_frame")) is not None:
            out.append(
                f"the schedule was planned from x0_max and xdot0_max in the {frame} frame, but "
                "the replay checks the errors in the world frame"
            )
        return [r.note for r in self.data.recovered] + out + source_notes(self.data.source)

    def to_json(self) -> dict[str, Any]:
        """The ``summary.json`` of the report (made once: a copy each call)."""
        return copy.deepcopy(self._summary)

    @cached_property
    def _summary(self) -> dict[str, Any]:
        from impplan_cli.api.replay_compare import comparison_notes, comparison_reasons
        from impplan_cli.api.replay_notes import contact_hints, events_json

        axes = {}
        valid = np.asarray(self.data.valid, bool)  # as impplan errors takes its x0_max
        measured = np.max(np.abs(self.data.x[valid]), axis=0) if valid.any() else np.zeros(6)
        v = self.validity
        for j, axis in enumerate(AXES):
            verdict = self.axis_verdict(j)
            row = self.schedule_run.axis_json(j, self.b, self.t)
            row.update(
                {
                    "bound_min": float(self.schedule_run.bounds.bound_min[j]),
                    "stability_ok": bool(self.stability_ok[j]),
                    "stability_min_slack": float(self.stability_min_slack[j]),
                    "limits_ok": bool(self.limit_violations[j] == 0),
                    "limit_violations": int(self.limit_violations[j]),
                    "reconstruction_fit_percent": float(self.reconstruction_fit[j]),
                    "residual_rms": float(v.residual_rms[j]),
                    "noise_rms": float(v.noise_rms[j]),
                    "residual_to_noise": float(v.noise_ratio[j]),
                    "fit_ok": bool(v.trusted[j]),
                    "infeasible_samples": int(self.infeasible[j]),
                    "logged_max_abs_error": float(self.logged.max_abs_all[j]),
                    "measured_max_abs_error": float(measured[j]),
                    "pass": verdict.verdict == "pass",
                    **verdict.to_json(),
                }
            )
            axes[axis] = row
        compare = {
            run.name: {
                "axes": {axis: run.axis_json(j, self.b, self.t) for j, axis in enumerate(AXES)}
            }
            for run in self.compare
        }
        reasons = comparison_reasons(self)  # the worst cases of the fixed gains, once
        summary: dict[str, Any] = to_jsonable(
            {
                "pass": self.passed,
                **self.verdict.to_json(),
                "axes": axes,
                "compare": compare,
                "comparison_notes": comparison_notes(self, reasons),
                "comparison_reasons": reasons,
                "logged": {
                    "axes": {
                        axis: self.logged.axis_json(j, self.b, self.t)
                        for j, axis in enumerate(AXES)
                    }
                },
                "inputs": self.inputs,
                "contacts": [c.__dict__ for c in self.contacts],
                "events": events_json(self.data.events, self.t),
                "contact_hints": contact_hints(self),
                "infeasible_spans": infeasible_spans(self.t, self.feasible),
                "samples": len(self.t),
                "window": [float(self.t[0]), float(self.t[-1])],
                "warnings": self.warnings,
                "recovered": recovered_json(self.data.path, self.data.recovered),
            }
        )
        return summary


def infeasible_spans(
    t: FloatArray, feasible: NDArray[np.bool_] | None
) -> dict[str, list[list[float]]]:
    """Per axis, the ``[t0, t1]`` spans (s) of samples the plan marked infeasible."""
    from impplan_cli.core.planning.spans import false_spans

    if feasible is None:
        return {}
    return {
        a: false_spans(t, feasible[:, j]) for j, a in enumerate(AXES) if not feasible[:, j].all()
    }
