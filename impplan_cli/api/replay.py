"""``impplan replay`` as a library function: :func:`replay_log`.

The logged error and the gains active while it was recorded give the input of the
closed loop (:func:`impplan_cli.core.replay.model.reconstruct_zoh`); that input drives the model
under the new schedule and under any comparison gains, and the results are checked
against the schedule's bounds, its stability condition (paper eq. 23/24) and the limits.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.api.replay_inputs import (
    PRESETS,
    Background,
    Contact,
    check_options,
    parse_contact,
    parse_gains,
    percentage,
    sha256_of,
    six_text,
    six_values,
)
from impplan_cli.core.planning.planner import Limits, estimate_mdot
from impplan_cli.core.planning.ratelimit import eq24_min_slack
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.core.replay import model as rp
from impplan_cli.core.replay.validity import Validity, validity
from impplan_cli.errors import ConfigError, SignalError
from impplan_cli.naming import AXES, unit
from impplan_cli.report.jsonout import to_jsonable
from impplan_cli.signals.load import (
    TrackingData,
    check_window,
    load_tracking,
    recovered_json,
    source_notes,
    take_rows,
)
from impplan_cli.signals.profile import Profile, SignalSpec
from impplan_cli.signals.series import ProgressCallback

if TYPE_CHECKING:
    from impplan_cli.api.identify import IdentifyResult

FloatArray = NDArray[np.float64]

__all__ = [
    "FIT_WARN_PERCENT",
    "PRESETS",
    "VERDICTS",
    "Contact",
    "ReplayResult",
    "Run",
    "parse_contact",
    "parse_gains",
    "replay_log",
]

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


FIT_WARN_PERCENT = 80.0
"""An axis whose replay fits the log below this (%) and whose residual the noise does not
explain is inconclusive (``min_fit`` sets another threshold)."""


HOLD_S = 0.5
"""A log may run this long (s) before or after a time-varying schedule: the schedule's first
or last sample is held there. Header stamps ahead of the receive times that an inertia
signal without a header (and so the schedule planned on it) is stamped with make the usual
case: the poses' time base then starts a latency before the schedule."""


def _schedule_on(
    schedule: Schedule, t: FloatArray, path: str | Path
) -> tuple[NDArray[np.intp], dict[str, float]]:
    """Indices of the schedule sample in force at each ``t``, and how long (s) the log runs
    before and after the schedule where that is held (at most :data:`HOLD_S`; more is an
    error)."""
    held: dict[str, float] = {}
    if len(schedule) > 1:
        end = schedule.t[-1] + schedule.ts
        before, after = float(schedule.t[0] - t[0]), float(t[-1] - end)
        if before > HOLD_S or after > HOLD_S:
            raise ConfigError(
                "the schedule does not cover the log",
                value=f"schedule {schedule.t[0]:g}..{end:g} s, log {t[0]:g}..{t[-1]:g} s",
                path=path,
                hint="plan over the log (--inertia-log, --duration) or replay a window (--start)",
            )
        held = {k: v for k, v in (("before_s", before), ("after_s", after)) if v > 1e-9}
    return schedule.index_at(t), held


def _check_limits(schedule: Schedule, d_total: FloatArray, limits: Limits) -> NDArray[np.int64]:
    lo_d, hi_d = np.asarray(limits.l_d), np.asarray(limits.u_d)
    lo_k, hi_k = np.asarray(limits.l_k), np.asarray(limits.u_k)
    tol = LIMIT_TOLERANCE
    bad = (
        (d_total < lo_d * (1 - tol))
        | (d_total > hi_d * (1 + tol))
        | (schedule.k < lo_k * (1 - tol))
        | (schedule.k > hi_k * (1 + tol))
    )
    return np.asarray(bad.sum(axis=0), np.int64)


def _plus_row(a: FloatArray, row: FloatArray) -> FloatArray:
    """``a + row`` for (N, 6) ``a``; a one-row view when ``a`` repeats one row (no copy)."""
    if a.ndim == 2 and len(a) and (a.strides[0] == 0 or bool(np.all(a == a[0]))):
        return np.broadcast_to(a[0] + row, a.shape)
    return np.asarray(a + row, np.float64)


def _run(
    name: str,
    t: FloatArray,
    d: FloatArray,
    k: FloatArray,
    d_int: FloatArray,
    m: FloatArray,
    u: FloatArray,
    s0: FloatArray,
    steps: FloatArray,
    b: FloatArray,
    valid: NDArray[np.bool_],
    contacts: Sequence[Contact],
    reference: FloatArray | None = None,
    coupled: tuple[FloatArray, FloatArray | None, FloatArray | None] | None = None,
) -> tuple[Run, FloatArray | None, FloatArray | None]:
    """The run under gains ``d``, ``k``; and, with a ``reference`` error, the replay's fit to
    it over the valid samples (%) and its residual's sum of squares there (m², rad²).

    ``coupled``: ``(Lambda, K, D)`` (N, 6, 6) for the full 12-state model (``K``, ``D`` None:
    the diagonal ``k``, ``d``); the figures' force is then ``K x + D x'``."""
    ref_rows = None if reference is None else (reference if valid.all() else reference[valid])
    if coupled is not None:
        from impplan_cli.api import replay_coupled as rc

        lam, K_run, D_run = coupled
        K = rc.diagonal(k) if K_run is None else K_run
        D = rc.diagonal(d) if D_run is None else D_run
        x, xdot = rc.coupled_states(lam, K, D + np.diag(d_int), u, s0, steps)
        force = rc.coupled_force(x, xdot, K, D)
        figures = rp.run_figures(t, x, force, 1.0, 0.0, b, valid)  # force in the rate's place
        fit = res2 = None
        if ref_rows is not None:
            res2 = np.square(ref_rows - x[valid]).sum(axis=0)
            fit = rp.fit_from_residual(ref_rows, res2)
        return Run(name, d, k, figures, np.abs(x).max(axis=0), lambda: (x, xdot)), fit, res2

    def states() -> tuple[FloatArray, FloatArray]:
        x, xdot = rp.replay(u, m[:-1], d[:-1], k[:-1], s0, steps[:, None], c_offset=d_int)
        c = _plus_row(d, d_int) if contacts else d
        for contact in contacts:
            j = AXES.index(contact.axis)
            x[:, j], xdot[:, j] = rp.replay_contact(
                u[:, j],
                m[:-1, j],
                c[:-1, j],
                k[:-1, j],
                s0[j],
                steps,
                position=contact.position,
                stiffness=contact.stiffness,
            )
        return x, xdot

    if contacts:  # state-dependent: the states are needed to take the figures
        x, xdot = states()
        figures = rp.run_figures(t, x, xdot, d, k, b, valid)
        fit = res2 = None
        if ref_rows is not None:
            res2 = np.square(ref_rows - x[valid]).sum(axis=0)
            fit = rp.fit_from_residual(ref_rows, res2)
        run = Run(name, d, k, figures, np.abs(x).max(axis=0), lambda: (x, xdot))
        return run, fit, res2
    summary = rp.simulate_run(
        u,
        m[:-1],
        d[:-1],
        k[:-1],
        s0,
        steps[:, None],
        t=t,
        d_force=d,
        k_force=k,
        b=b,
        valid=valid,
        c_offset=d_int,
        reference=reference,
    )
    fit = None if ref_rows is None else rp.fit_from_residual(ref_rows, summary.residual2)
    res2 = None if ref_rows is None else summary.residual2
    return Run(name, d, k, summary.figures, summary.max_abs_all, states), fit, res2


def replay_log(
    log_path: str | Path,
    schedule: Schedule | str | Path,
    *,
    schedule_path: str | Path | None = None,
    profile: Profile | str | Path | None = None,
    overrides: Sequence[tuple[str, SignalSpec]] = (),
    d_intrinsic: ArrayLike | Mapping[str, float] | None = None,
    identified: str | Path | Mapping[str, Any] | IdentifyResult | None = None,
    logged_gains: str | None = None,
    compare: str | Sequence[str] = (),
    contacts: Sequence[Contact] = (),
    limits: Limits | str | Path | None = None,
    reconstruction: str = "savgol",
    window: int = 21,
    min_fit: float | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    distro: str = "humble",
    msg_dirs: Sequence[str | Path] = (),
    progress: ProgressCallback | None = None,
    strict: bool = False,
) -> ReplayResult:
    """Replay a log's disturbance under ``schedule`` (and ``compare`` gains) and check it.

    Args:
        log_path: The log; it needs tracking signals and, unless ``logged_gains`` is given,
            a gains signal (12 values: k then d).
        schedule: The schedule to verify, or its file
            (:func:`impplan_cli.files.schedule_read.read_schedule`).
        schedule_path: Where it came from (for messages and the report's inputs); a file given
            as ``schedule`` is its own.
        profile, overrides, distro, msg_dirs: How to read the log.
        d_intrinsic: (6,) identified intrinsic damping, N s/m (or a mapping axis -> value);
            else the schedule's, else 0.
        identified: Or an ``impplan identify --json`` file, its JSON, or the
            :class:`~impplan_cli.api.identify.IdentifyResult`, for the intrinsic damping.
        logged_gains: ``low``, ``high`` or 12 numbers: the gains the log was recorded with.
        compare: Other gains to replay beside the schedule (same syntax as ``logged_gains``;
            one string or several).
        contacts: State-dependent contact springs
            (:func:`impplan_cli.core.replay.model.replay_contact`).
        limits: Gain limits to check, or a limits YAML (default: the paper's).
        reconstruction: ``savgol``: ``u = m x'' + c x' + k x`` with Savitzky–Golay derivatives
            of ``x`` (order 3 over ``window`` samples), averaged over each step; robust to
            sensor noise. ``zoh``: the exact inverse of the sampled model from the logged
            ``x`` and ``xdot``; exact for noise-free logs, noise-sensitive otherwise.
        window: Samples of the Savitzky–Golay window (odd); 21 is 52.5 ms at 400 Hz.
        min_fit: An axis whose replay under the logged gains fits the log below this (%)
            and whose residual is larger than the log's noise explains is ``inconclusive``
            (its verdict would be the model's, not the robot's); None:
            :data:`FIT_WARN_PERCENT`.
        start_s, end_s: Window, s from the log's first message.
        progress: Progress callback while reading.
        strict: Refuse a log that is not whole instead of reading what is there.

    Raises:
        SignalError, ConfigError: Missing gains, a schedule that does not cover the log, a bad
            option (reconstruction, window, gains, contact, d_intrinsic), ...
    """
    if isinstance(schedule, (str, Path)):
        from impplan_cli.files.schedule_read import read_schedule

        schedule_path = schedule if schedule_path is None else schedule_path
        schedule = read_schedule(schedule)
    elif not isinstance(schedule, Schedule):
        raise ConfigError(
            "schedule must be a Schedule or a schedule file", value=type(schedule).__name__
        )
    compare = [compare] if isinstance(compare, str) else list(compare)
    check_options(reconstruction, window, logged_gains, compare, contacts)
    if min_fit is not None and not percentage(min_fit):
        raise ConfigError("min_fit must be a percentage in [0, 100]", value=repr(min_fit))
    if identified is not None:
        if d_intrinsic is not None:
            raise ConfigError("give the identification or d_intrinsic, not both")
        from impplan_cli.api.plan import json_of
        from impplan_cli.files.plan_inputs import load_identified

        d_intrinsic = load_identified(json_of(identified, "identified")).d_intrinsic
    if isinstance(limits, (str, Path)):
        from impplan_cli.files.plan_inputs import load_limits

        limits = load_limits(limits)
    elif limits is not None and not isinstance(limits, Limits):
        raise ConfigError("limits must be Limits or a limits file", value=type(limits).__name__)
    d_given = None if d_intrinsic is None else six_values(d_intrinsic, "d_intrinsic")
    if d_given is not None and (d_given < 0).any():
        raise ConfigError("d_intrinsic must be >= 0", value=d_given.tolist())
    check_window(start_s, end_s)
    # The inputs' hashes (for the report) are computed on the other core while the log is read:
    # hashlib releases the GIL on large blocks.
    files = (Path(log_path), None if schedule_path is None else Path(schedule_path))
    hashes = Background(lambda: [sha256_of(p) for p in files])
    schedule_path = "<schedule>" if schedule_path is None else schedule_path
    data = load_tracking(
        log_path,
        profile=profile,
        overrides=overrides,
        start_s=start_s,
        end_s=end_s,
        extras=("inertia", "gains", "events"),
        distro=distro,
        msg_dirs=msg_dirs,
        progress=progress,
        held=("inertia", "gains"),
        optional=("gains",) if logged_gains is not None else (),
        strict=strict,
        keep_position=True,  # where a contact's surface is fixed (the contact hints)
    )
    t = data.t
    if len(t) < 3:
        raise SignalError("too few samples to replay", value=len(t), path=data.path)
    idx, held_s = _schedule_on(schedule, t, schedule_path)
    if data.gains is not None:
        held = data.gains.hold(t)
        if held.shape[1] != 12:
            raise SignalError(
                "the gains signal must have 12 values (k then d)",
                value=held.shape[1],
                path=data.path,
            )
        k_log, d_log = held[:, :6], held[:, 6:]
        gains_source = "log"
    elif logged_gains is not None:
        gains_source, k6, d6 = parse_gains(logged_gains)
        k_log, d_log = np.broadcast_to(k6, (len(t), 6)), np.broadcast_to(d6, (len(t), 6))
    else:
        raise SignalError(
            "the log has no gains signal",
            path=data.path,
            hint="give the gains it was recorded with: --logged-gains low|high|k1,...,k6,d1,...,d6",
        )
    m = data.inertia.hold(t) if data.inertia is not None else take_rows(schedule.m, idx)
    if (layout := (data.source.get("inertia") or {}).get("layout")) not in (None, "diagonal"):
        from impplan_cli.signals.inertia import inertia_diagonal

        m = inertia_diagonal(m, layout)  # a per-axis replay runs on the matrices' diagonals
    lam = None  # a coupled schedule: its inertia, (N, 6, 6) on the log's samples
    if schedule.matrices is not None:
        if contacts:
            raise ConfigError(
                "contacts are replayed per axis, not under a coupled schedule",
                path=schedule_path,
                hint="replay the coupled schedule without --contact",
            )
        lam = take_rows(schedule.matrix("Lambda"), idx)
        m = np.ascontiguousarray(np.diagonal(lam, axis1=1, axis2=2))
    if d_given is not None:
        d_int = d_given
    elif schedule.d_intrinsic is not None:
        d_int = np.asarray(schedule.d_intrinsic, np.float64)
    else:
        d_int = np.zeros(6)
    # The stamps are whole nanoseconds: so are the steps (float seconds since the start carry
    # ~1e-13 s of rounding), and equal steps let the recursion reuse its coefficients.
    steps = np.round(np.diff(t) * 1e9) / 1e9
    s0 = np.stack([data.x[0], data.xdot[0]], axis=-1)
    if reconstruction == "savgol" and window <= len(t):
        # Start from the state of the reconstruction's own first fit: the noisy logged state is
        # not the one its input continues from, and the difference rings for a second or so.
        s0 = rp.savgol_state(data.x[:window], float(np.median(steps)), window=window)
    c_log = _plus_row(d_log, d_int)
    if lam is not None and (reconstruction == "zoh" or window <= len(t)):
        from impplan_cli.api.replay_coupled import coupled_input

        u = coupled_input(
            data.x,
            data.xdot,
            lam,
            c_log,
            k_log,
            steps,
            reconstruction=reconstruction,
            window=window,
        )
    elif reconstruction == "zoh":
        u = rp.reconstruct_zoh(data.x, data.xdot, m, c_log, k_log, steps[:, None])
    else:
        if window > len(t):
            raise SignalError(
                f"the window holds {len(t)} samples, fewer than the --window of {window}",
                value=f"{float(t[-1] - t[0]):.4g} s",
                path=data.path,
                hint="choose a longer window (--start/--end) or a smaller --window",
            )
        u = rp.reconstruct_savgol(
            data.x, m, c_log, k_log, float(np.median(steps)), window=window, held=True
        )
    step_ok = data.valid[:-1] & data.valid[1:]
    u[~step_ok] = 0.0
    for contact in contacts:
        # The logged input holds the contact's force; keep only the free disturbance.
        j = AXES.index(contact.axis)
        u[:, j] -= rp.contact_input(
            data.x[:-1, j], position=contact.position, stiffness=contact.stiffness
        )
    b = take_rows(schedule.b, idx)
    if reconstruction == "savgol" and lam is not None:
        from impplan_cli.api.replay_coupled import coupled_initial_state, diagonal

        s0 = coupled_initial_state(
            lam, diagonal(k_log), diagonal(c_log), u, s0, steps, data.x, data.valid
        )
    elif reconstruction == "savgol" and not contacts:
        # The state the log starts from, fitted to the whole log under the logged gains: the
        # reconstruction's first fit carries the noise of its first samples, which with soft
        # gains rings for seconds; every run starts from the fitted state.
        s0 = rp.estimate_initial_state(
            data.x,
            u,
            m[:-1],
            d_log[:-1],
            k_log[:-1],
            s0,
            steps[:, None],
            data.valid,
            c_offset=d_int,
        )

    Mats = tuple[FloatArray | None, FloatArray | None]

    def run(name: str, d: FloatArray, k: FloatArray, mats: Mats = (None, None)) -> Run:
        full = None if lam is None else (lam, mats[0], mats[1])
        return _run(name, t, d, k, d_int, m, u, s0, steps, b, data.valid, contacts, coupled=full)[0]

    logged, fit, res2 = _run(
        "logged",
        t,
        d_log,
        k_log,
        d_int,
        m,
        u,
        s0,
        steps,
        b,
        data.valid,
        contacts,
        data.x,
        coupled=None if lam is None else (lam, None, None),
    )
    assert fit is not None
    assert res2 is not None
    least = FIT_WARN_PERCENT if min_fit is None else float(min_fit)
    trust = validity(data.x, res2, fit, data.valid, min_fit=least)
    mats: Mats = (None, None)
    if lam is not None:
        mats = (take_rows(schedule.matrix("K"), idx), take_rows(schedule.matrix("D"), idx))
    sched = run("schedule", take_rows(schedule.d, idx), take_rows(schedule.k, idx), mats)
    runs = []
    for text in compare:
        name, k6, d6 = parse_gains(text)
        runs.append(run(name, np.broadcast_to(d6, (len(t), 6)), np.broadcast_to(k6, (len(t), 6))))
    d_total = schedule.d_total if schedule.d_total is not None else schedule.d + d_int
    slack, stability = None, None
    if lam is not None:  # the coupled plan's own condition, when the schedule stores it
        from impplan_cli.api.replay_coupled import lyapunov_check

        slack, stability = lyapunov_check(schedule, schedule_path)
    if slack is None:
        mdot = (
            schedule.mdot if schedule.mdot is not None else estimate_mdot(schedule.m, schedule.ts)
        )
        slack = eq24_min_slack(d_total, schedule.m, mdot, schedule.ts)
    limits = limits or Limits()
    inputs = {
        "log": str(data.path),
        "log_sha256": hashes.result()[0],
        "schedule": str(schedule_path),
        "schedule_sha256": hashes.result()[1],
        "schedule_constraint": schedule.constraint,
        "schedule_zeta": schedule.zeta,
        "schedule_ts": schedule.ts,
        "d_intrinsic": d_int.tolist(),
        "logged_gains": gains_source,
        "logged_gains_ignored": logged_gains if gains_source == "log" else None,
        "compare": list(compare),
        "limits": limits.to_json(),
        "reconstruction": reconstruction,
        "savgol_window": window if reconstruction == "savgol" else None,
        "min_fit_percent": least,
        "noise_ratio_max": trust.noise_ratio_max,
        "signals": data.source,
        "window": [start_s, end_s],
    }
    if lam is not None:
        inputs["coupled"] = True
        inputs["stability"] = stability
    planned = schedule.d_intrinsic
    if d_given is not None and planned is not None:
        planned_six = np.broadcast_to(np.asarray(planned, np.float64), (6,))
        # what the warning shows (4 significant digits) must differ: a file's rounding does not
        if not np.allclose(d_given, planned_six, rtol=1e-3, atol=1e-6):
            inputs["schedule_d_intrinsic"] = planned_six.tolist()
    for key in ("x0_max", "xdot0_max"):  # what the schedule's bounds are guaranteed from
        if isinstance(given := schedule.inputs.get(key), dict):
            inputs[f"schedule_{key}"] = given
    if held_s:
        inputs["schedule_held"] = held_s
    disturbance = schedule.inputs.get("disturbance")  # a hand-written file may hold anything
    frame = disturbance.get("frame") if isinstance(disturbance, dict) else None
    if isinstance(frame, str) and frame != "world":  # replay checks the world-frame errors
        inputs["schedule_frame"] = frame
    feasible = None
    if schedule.feasible is not None:  # samples the plan itself could not guarantee b for
        feasible = np.asarray(take_rows(schedule.feasible, idx), bool)
        infeasible = np.count_nonzero(~feasible, axis=0)
        inputs["schedule_infeasible"] = {a: int(n) for a, n in zip(AXES, infeasible, strict=True)}
    return ReplayResult(
        data=data,
        t=t,
        m=m,
        b=b,
        u=u,
        logged=logged,
        schedule_run=sched,
        compare=tuple(runs),
        reconstruction_fit=fit,
        stability_min_slack=np.asarray(slack, np.float64),
        limit_violations=_check_limits(schedule, d_total, limits),
        validity=trust,
        feasible=feasible,
        contacts=tuple(contacts),
        schedule_limit=None if schedule.limit is None else take_rows(schedule.limit, idx),
        inputs=inputs,
    )
