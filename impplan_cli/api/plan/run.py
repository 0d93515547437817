""":func:`plan`: the inputs read, then the per-axis plan (eqs. 11-24) or, with a 6x6
inertia, the coupled one (:mod:`.coupled`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from numpy.typing import ArrayLike

from impplan_cli.api.plan import coupled
from impplan_cli.api.plan import inertia as grids
from impplan_cli.api.plan import inputs as read
from impplan_cli.api.plan.options import FloatArray, LogOptions, PerAxis, check_options
from impplan_cli.api.plan.result import PlanResult
from impplan_cli.core.planning.peaks import CONSTRAINTS, Constraint
from impplan_cli.core.planning.planner import Limits, d_star_range, plan_schedule
from impplan_cli.core.planning.ratelimit import DEFAULT_MARGIN
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.signals.not_whole import tells_not_whole
from impplan_cli.signals.series import ProgressCallback

if TYPE_CHECKING:
    from impplan_cli.api.errors import ErrorsResult
    from impplan_cli.api.identify import IdentifyResult


@tells_not_whole
def plan(
    *,
    errors: str | Path | Mapping[str, Any] | ErrorsResult | None = None,
    walk_log: str | Path | None = None,
    x0_max: PerAxis | None = None,
    xdot0_max: PerAxis | None = None,
    inertia_log: str | Path | None = None,
    inertia: PerAxis | None = None,
    inertia_matrix: ArrayLike | str | Path | None = None,
    bounds: str | Path | None = None,
    b: PerAxis | None = None,
    limits: Limits | str | Path | None = None,
    identified: str | Path | Mapping[str, Any] | IdentifyResult | None = None,
    d_intrinsic: PerAxis | None = None,
    ts: float = 0.0025,
    duration: float | None = None,
    constraint: Constraint = "exact",
    zeta: float = 1.0,
    mdot: PerAxis | None = None,
    mdot_window_s: float = 0.1,
    margin: float = DEFAULT_MARGIN,
    log_options: LogOptions | None = None,
    progress: ProgressCallback | None = None,
) -> PlanResult:
    """Plan a gain schedule.

    Args:
        errors: An ``impplan errors --json`` file giving ``x0_max`` and ``xdot0_max``, or
            the :class:`~impplan_cli.api.errors.ErrorsResult` itself.
        walk_log: A walking log to compute them from instead.
        x0_max, xdot0_max: Or the six values directly, m (rad) and m/s (rad/s). Per-axis
            values here (also ``inertia``, ``b``, ``d_intrinsic``, ``mdot``) are six numbers in
            axis order or a mapping axis -> number, as the JSON outputs key them.
        inertia_log: A log with an inertia signal: the schedule spans it, resampled at ``ts``.
            With a profile's ``layout: full`` or ``upper`` its messages are 6x6 matrices and
            the plan is coupled.
        inertia: Or six constant inertias, kg / kg m^2.
        inertia_matrix: Or the full 6x6 task-space inertia (kg, kg m, kg m^2; rows and
            columns in axis order), or a YAML/JSON file holding it: the plan is coupled
            (docs/method.md, "Coupled inertia"), the limits hold on the diagonals of K and D,
            and the schedule carries the matrices.
        bounds: A bounds YAML table, or a log whose ``{"event": "bounds"}`` events set them.
        b: Or six constant bounds, m / rad. Without either, the inertia log's bounds events.
        limits: Limits or a limits YAML (default the paper's).
        identified: An ``impplan identify --json`` file (or the
            :class:`~impplan_cli.api.identify.IdentifyResult`): its intrinsic damping is
            subtracted.
        d_intrinsic: Or the six intrinsic dampings directly, N s/m (N m s/rad).
        ts: Sampling time, s.
        duration: Length of the schedule, s: required when nothing else sets it (constant
            inertia with a bounds table); with an inertia log it may shorten it.
        constraint: ``"exact"`` or ``"linear"``.
        zeta: Damping ratio.
        mdot: A constant worst-case inertia rate (one or six values, kg/s) instead of the
            estimate from the inertia series.
        mdot_window_s: Smoothing window of that estimate, s.
        margin: Relative strict margin of the eq. 24 rate limit.
        log_options: How to read the logs.
        progress: ``callback(done, total)`` while reading logs.

    Raises:
        ConfigError, InputError, LogError, SignalError: Bad or missing inputs.
    """
    opts = log_options or LogOptions()
    check_options(
        ts=ts, constraint=constraint, zeta=zeta, duration=duration, mdot_window_s=mdot_window_s
    )
    inputs: dict[str, Any] = {"ts": ts, "constraint": constraint, "zeta": zeta}

    x0, xd = read.disturbance(errors, walk_log, x0_max, xdot0_max, opts, progress, inputs)
    limits_obj = read.limits_of(limits, inputs)
    d_int = read.intrinsic(identified, d_intrinsic, inputs)
    lam_given = grids.inertia_matrix(inertia_matrix, inertia_log, inertia, inputs)
    if lam_given is not None:
        coupled.refuse_mdot(mdot, from_log=False)
    grid = grids.read_inertia(
        inertia_log, inertia, lam_given, ts, duration, bounds, opts, progress, inputs
    )
    if grid.matrix is not None and lam_given is None:
        coupled.refuse_mdot(mdot, from_log=True)
    t, m = grid.t, grid.m
    b_rows = read.bounds_on(
        bounds, b, t, grid.t0_ns, grid.events, inertia_log, opts, progress, inputs
    )
    mdot_rows = read.mdot_of(mdot, mdot_window_s, len(t) > 1 and inertia_log is not None, inputs)
    inputs["margin"] = margin
    if grid.t0_ns is not None:
        inputs["t0_ns"] = grid.t0_ns
    _check_ranges(
        x0=(x0, _source(errors, walk_log, "--x0-max")),
        xd=(xd, _source(errors, walk_log, "--xdot0-max")),
        d=(d_int, _source(identified, None, "d_intrinsic")),
        b=(b_rows, _source(bounds, None, "--b" if b is not None else inertia_log)),
        m=(
            grid.matrix if grid.matrix is not None else m,
            _source(inertia_matrix, inertia_log, "--inertia"),
        ),
    )
    read.warn_implausible(m, b_rows, x0, inputs)

    def d_star(schedule: Schedule) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Per constraint, the per-axis damping before the limits: ``(min, max)`` per axis."""
        return {c: d_star_range(schedule.b, schedule.m, x0, xd, c, zeta) for c in CONSTRAINTS}

    if grid.matrix is not None:
        return coupled.plan_matrices(
            grid.matrix,
            b_rows,
            x0=x0,
            xd=xd,
            ts=ts,
            t=t,
            limits=limits_obj,
            constraint=constraint,
            zeta=zeta,
            margin=margin,
            inputs=inputs,
            d_star=d_star,
            d_intrinsic=d_int,
        )
    schedule = plan_schedule(
        m,
        b_rows,
        x0_max=x0,
        xdot0_max=xd,
        ts=ts,
        t=t,
        limits=limits_obj,
        constraint=constraint,
        zeta=zeta,
        d_intrinsic=d_int,
        mdot=mdot_rows,
        margin=margin,
        mdot_window_s=mdot_window_s,
        inputs=inputs,
    )
    return PlanResult(schedule, d_star(schedule))


def _source(file: Any, log: Any, option: Any) -> str:
    """Where a value came from, for messages: its file or log, else its option."""
    given = next((v for v in (file, log, option) if isinstance(v, (str, Path))), None)
    return str(given) if given is not None else "the given value"


def _check_ranges(**values: tuple[Any, str]) -> None:
    """Refuse a value no plan takes (:data:`PLANNED_RANGE`), naming where it came from."""
    from impplan_cli.core.planning.limits import check_range

    names = {"x0": "x0_max", "xd": "xdot0_max", "d": "d_intrinsic", "b": "b", "m": "m"}
    symbols = {"x0": "x0_max", "xd": "xdot0_max", "d": "d", "b": "b", "m": "m"}
    for key, (value, source) in values.items():
        if value is not None:
            check_range(value, symbols[key], f"{names[key]} of {source}")
