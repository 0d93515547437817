"""``impplan replay`` as a library function: :func:`replay_log`.

The logged error and the gains active while it was recorded give the input of the
closed loop (:func:`impplan_cli.core.replay.model.reconstruct_zoh`); that input drives the model
under the new schedule and under any comparison gains, and the results are checked
against the schedule's bounds, its stability condition (paper eq. 23/24) and the limits.
"""

from __future__ import annotations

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
from impplan_cli.errors import ConfigError, SignalError
from impplan_cli.naming import AXES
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
    "Contact",
    "ReplayResult",
    "Run",
    "parse_contact",
    "parse_gains",
    "replay_log",
]

LIMIT_TOLERANCE = 1e-9
"""Relative slack allowed when checking gains against limits (rounding in files)."""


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

    def axis_json(self, j: int) -> dict[str, Any]:
        """Figures of axis ``j``."""
        return {
            "max_abs_error": float(self.bounds.max_abs_error[j]),
            "worst_margin": float(self.bounds.worst_margin[j]),
            "t_worst": float(self.bounds.t_worst[j]),
            "violations": int(self.bounds.violations[j]),
            "peak_force": float(self.figures.peak_force[j]),
            "rms_force": float(self.figures.rms_force[j]),
        }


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
        logged: The model under the logged gains (its fit to the log is the validity figure).
        schedule_run: The model under the schedule's gains.
        compare: The model under each ``compare`` gain set.
        reconstruction_fit: (6,) NRMSE fit of ``logged`` to the log, %, NaN where the logged
            error does not move.
        stability_min_slack: (6,) least slack of the schedule's eq. 24 over its steps (> 0:
            stable), N s/m / N m s/rad.
        limit_violations: (6,) samples whose closed-loop gains leave the limits.
        contacts: The contact springs modelled.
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
    contacts: tuple[Contact, ...] = ()
    inputs: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        failed = [a for a, ok in zip(AXES, self.axis_pass, strict=True) if not ok]
        fit = ", ".join(
            f"{a} {f:.0f} %" for a, f in zip(AXES, self.reconstruction_fit, strict=True)
        )
        return (
            f"ReplayResult({self.data.path.name}: {len(self.t)} samples; "
            f"{'passed' if self.passed else 'failed on ' + ', '.join(failed)}; fit {fit}; "
            f"{len(self.warnings)} warning(s))"
        )

    @property
    def stability_ok(self) -> NDArray[np.bool_]:
        """(6,) eq. 24 holds at every step of the schedule."""
        return np.asarray(self.stability_min_slack > 0)

    @property
    def fit_ok(self) -> NDArray[np.bool_]:
        """(6,) the replay reproduces the log at least as well as ``min_fit`` asks (where the
        logged error moves; every axis when no ``min_fit`` was given)."""
        least = self.inputs.get("min_fit_percent")
        fit = self.reconstruction_fit
        if least is None:
            return np.ones(len(fit), dtype=bool)
        return np.asarray(np.isnan(fit) | (fit >= float(least)))

    @property
    def axis_pass(self) -> NDArray[np.bool_]:
        """(6,) no bound violation, stable, within limits (and, with ``min_fit``, a replay
        that reproduces the log well enough to vouch for the rest)."""
        return np.asarray(
            (self.schedule_run.bounds.violations == 0)
            & self.stability_ok
            & (self.limit_violations == 0)
            & self.fit_ok
        )

    @property
    def passed(self) -> bool:
        """Every check on every axis passed."""
        return bool(self.axis_pass.all())

    @property
    def warnings(self) -> list[str]:
        """What limits the trust in the checks: axes the replay reproduces only roughly, samples
        the plan could not guarantee b for, and a start from errors larger than the schedule's
        bounds are guaranteed for."""
        out = []
        fit = self.reconstruction_fit
        low = [a for j, a in enumerate(AXES) if np.isfinite(fit[j]) and fit[j] < FIT_WARN_PERCENT]
        if low:
            out.append(
                f"the replay reproduces the logged error below {FIT_WARN_PERCENT:g} % fit on "
                f"{', '.join(low)}: there its peaks are the model's, not the robot's (sensor noise "
                "or forces the model leaves out)"
            )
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
        """The ``summary.json`` of the report."""
        axes = {}
        valid = np.asarray(self.data.valid, bool)  # as impplan errors takes its x0_max
        measured = np.max(np.abs(self.data.x[valid]), axis=0) if valid.any() else np.zeros(6)
        for j, axis in enumerate(AXES):
            row = self.schedule_run.axis_json(j)
            row.update(
                {
                    "bound_min": float(self.schedule_run.bounds.bound_min[j]),
                    "stability_ok": bool(self.stability_ok[j]),
                    "stability_min_slack": float(self.stability_min_slack[j]),
                    "limits_ok": bool(self.limit_violations[j] == 0),
                    "limit_violations": int(self.limit_violations[j]),
                    "reconstruction_fit_percent": float(self.reconstruction_fit[j]),
                    "fit_ok": bool(self.fit_ok[j]),
                    "logged_max_abs_error": float(self.logged.max_abs_all[j]),
                    "measured_max_abs_error": float(measured[j]),
                    "pass": bool(self.axis_pass[j]),
                }
            )
            axes[axis] = row
        compare = {
            run.name: {"axes": {axis: run.axis_json(j) for j, axis in enumerate(AXES)}}
            for run in self.compare
        }
        summary: dict[str, Any] = to_jsonable(
            {
                "pass": self.passed,
                "axes": axes,
                "compare": compare,
                "logged": {"axes": {axis: self.logged.axis_json(j) for j, axis in enumerate(AXES)}},
                "inputs": self.inputs,
                "contacts": [c.__dict__ for c in self.contacts],
                "samples": len(self.t),
                "window": [float(self.t[0]), float(self.t[-1])],
                "warnings": self.warnings,
                "recovered": recovered_json(self.data.path, self.data.recovered),
            }
        )
        return summary


FIT_WARN_PERCENT = 80.0
"""Below this reconstruction fit (%) an axis is warned about."""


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
) -> tuple[Run, FloatArray | None]:
    """The run under gains ``d``, ``k``; and, with a ``reference`` error, the replay's fit to
    it over the valid samples (%)."""
    ref_rows = None if reference is None else (reference if valid.all() else reference[valid])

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
        fit = None if ref_rows is None else rp.fit_percent(ref_rows, x[valid])
        run = Run(name, d, k, figures, np.abs(x).max(axis=0), lambda: (x, xdot))
        return run, fit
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
    return Run(name, d, k, summary.figures, summary.max_abs_all, states), fit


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
        min_fit: Fail an axis whose replay under the logged gains fits the log below this, %
            (its verdict would be the model's, not the robot's); None: only warn below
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
        extras=("inertia", "gains"),
        distro=distro,
        msg_dirs=msg_dirs,
        progress=progress,
        held=("inertia", "gains"),
        optional=("gains",) if logged_gains is not None else (),
        strict=strict,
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
    c_log = _plus_row(d_log, d_int)
    if reconstruction == "zoh":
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

    def run(name: str, d: FloatArray, k: FloatArray) -> Run:
        return _run(name, t, d, k, d_int, m, u, s0, steps, b, data.valid, contacts)[0]

    logged, fit = _run(
        "logged", t, d_log, k_log, d_int, m, u, s0, steps, b, data.valid, contacts, data.x
    )
    assert fit is not None
    sched = run("schedule", take_rows(schedule.d, idx), take_rows(schedule.k, idx))
    runs = []
    for text in compare:
        name, k6, d6 = parse_gains(text)
        runs.append(run(name, np.broadcast_to(d6, (len(t), 6)), np.broadcast_to(k6, (len(t), 6))))
    d_total = schedule.d_total if schedule.d_total is not None else schedule.d + d_int
    mdot = schedule.mdot if schedule.mdot is not None else estimate_mdot(schedule.m, schedule.ts)
    slack = eq24_min_slack(d_total, schedule.m, mdot, schedule.ts)
    limits = limits or Limits()
    inputs = {
        "log": str(data.path),
        "log_sha256": hashes.result()[0],
        "schedule": str(schedule_path),
        "schedule_sha256": hashes.result()[1],
        "schedule_constraint": schedule.constraint,
        "schedule_ts": schedule.ts,
        "d_intrinsic": d_int.tolist(),
        "logged_gains": gains_source,
        "logged_gains_ignored": logged_gains if gains_source == "log" else None,
        "compare": list(compare),
        "limits": limits.to_json(),
        "reconstruction": reconstruction,
        "savgol_window": window if reconstruction == "savgol" else None,
        "min_fit_percent": min_fit,
        "signals": data.source,
        "window": [start_s, end_s],
    }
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
    if schedule.feasible is not None:  # samples the plan itself could not guarantee b for
        infeasible = np.count_nonzero(~take_rows(schedule.feasible, idx), axis=0)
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
        contacts=tuple(contacts),
        inputs=inputs,
    )
