"""``impplan replay`` as a library function: :func:`replay_log`.

The logged error and the gains active while it was recorded give the input of the
closed loop (:func:`impplan_cli.core.replay.model.reconstruct_zoh`); that input drives the model
under the new schedule and under any comparison gains, and the results are checked
against the schedule's bounds, its stability condition (paper eq. 23/24) and the limits.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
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
    six_values,
)
from impplan_cli.api.replay_result import LIMIT_TOLERANCE, VERDICTS, ReplayResult, Run
from impplan_cli.core.planning.planner import Limits, estimate_mdot
from impplan_cli.core.planning.ratelimit import eq24_min_slack
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.core.replay import model as rp
from impplan_cli.core.replay.validity import validity
from impplan_cli.errors import ConfigError, SignalError
from impplan_cli.naming import AXES
from impplan_cli.signals.load import (
    check_window,
    load_tracking,
    take_rows,
)
from impplan_cli.signals.not_whole import tells_not_whole
from impplan_cli.signals.profile import Profile, SignalSpec
from impplan_cli.signals.series import ProgressCallback

if TYPE_CHECKING:
    from impplan_cli.api.identify import IdentifyResult

FloatArray = NDArray[np.float64]

__all__ = [  # the result types are defined in replay_result.py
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


@tells_not_whole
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
        # events only mark the report and place contact hints: a shared profile's events entry
        # may name a topic this log lacks (a walking log)
        optional=("events", "gains") if logged_gains is not None else ("events",),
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
