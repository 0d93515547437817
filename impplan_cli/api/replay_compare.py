"""Why the schedule differs from a ``--compare`` set that kept the bounds with less force.

On one log a fixed set may keep the bounds with a smaller peak force than the schedule. Per
such set and axis, :func:`comparison_reasons` says what set the schedule's gains at its
peak-force sample (the bound, through the worst case of the error box; a limit; the rate
limit), what the fixed set guarantees for the same box (its exact worst-case peak, for its own
damping ratio), whether it keeps the limits the schedule keeps, and how each peak force splits
into spring (``k x``) and damper (``d x'``). :func:`comparison_notes` gives the same as text.
:meth:`impplan_cli.api.replay.ReplayResult.to_json` puts both in ``summary.json``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.planning.limits import Limits
from impplan_cli.core.planning.peaks import box_peak, damping_kappa
from impplan_cli.core.planning.schedule import LIMIT_NAMES
from impplan_cli.naming import AXES, unit

if TYPE_CHECKING:
    from impplan_cli.api.replay import ReplayResult, Run

FloatArray = NDArray[np.float64]

MOST_ROWS = 1000
"""A fixed set's worst case is taken over at most this many of the window's distinct
``(m, b)`` (evenly spread over them, the tightest ``b`` always among them)."""


def fixed_box_peak(
    k: float, c: float, m: FloatArray, b: FloatArray, x0_max: float, xdot0_max: float
) -> tuple[float, float, int]:
    """A fixed set's exact worst case over the box ``(x0_max, xdot0_max)``, against ``b``.

    The closed loop ``m x'' + c x' + k x = 0`` from any initial error in the box peaks at
    ``box_peak(x0_max, xdot0_max / wn, zeta)`` (docs/method.md), ``wn = sqrt(k / m)``,
    ``zeta = c / (2 sqrt(k m))``: the same exact worst case the plan keeps within ``b``, for the
    fixed set's own damping ratio.

    Args:
        k, c: Stiffness and total (closed-loop) damping, N/m and N s/m (N m/rad, N m s/rad).
        m, b: (N,) inertia and bound at each sample, kg and m (kg m^2, rad).
        x0_max, xdot0_max: The box, m and m/s (rad, rad/s).

    Returns:
        ``(peak, peak / b, index)`` at the sample where ``peak / b`` is largest: infinite for
        ``k <= 0`` (nothing pulls the error back).
    """
    if not len(m):
        return math.nan, math.nan, 0
    if k <= 0.0:
        return math.inf, math.inf, int(np.argmin(b))
    rows, first = np.unique(np.stack([m, b], axis=1), axis=0, return_index=True)
    if len(rows) > MOST_ROWS:
        pick = np.unique(np.r_[np.linspace(0, len(rows) - 1, MOST_ROWS).astype(int)])
        tightest = np.flatnonzero(rows[:, 1] == rows[:, 1].min())
        pick = np.unique(np.r_[pick, tightest[0], tightest[-1]])
        rows, first = rows[pick], first[pick]
    best = (-math.inf, 0.0, 0)
    for (m_i, b_i), n in zip(rows, first, strict=True):
        wn = math.sqrt(k / m_i)
        zeta = c / (2.0 * math.sqrt(k * m_i))
        q = xdot0_max / wn
        # undamped: x0 cos + q sin, never decaying
        peak = math.hypot(x0_max, q) if zeta <= 0.0 else float(box_peak(x0_max, q, zeta))
        ratio = peak / b_i if b_i > 0 else math.inf
        if ratio > best[1] or best[0] == -math.inf:
            best = (peak, ratio, int(n))
    return best


def _distinct_rows(m: FloatArray, b: FloatArray) -> int:
    """How many distinct ``(m, b)`` the window holds (1 for a constant plan)."""
    if not len(m):
        return 0
    same = (m == m[0]).all() and (b == b[0]).all()
    return 1 if same else len(np.unique(np.stack([m, b], axis=1), axis=0))


def _peak_force(run: Run, j: int, valid: NDArray[np.bool_]) -> tuple[int, float, float]:
    """The sample of ``run``'s largest |k x + d x'| on axis ``j`` (valid samples) and its
    spring and damper parts ``k x``, ``d x'``, N (N m)."""
    spring = run.k[:, j] * run.x[:, j]
    damper = run.d[:, j] * run.xdot[:, j]
    force = np.where(valid, np.abs(spring + damper), -1.0)
    n = int(np.argmax(force))
    return n, float(spring[n]), float(damper[n])


def _gains(result: ReplayResult, run: Run, j: int, n: int) -> dict[str, float]:
    d_int = float(result.inputs.get("d_intrinsic", [0.0] * 6)[j])
    k, d = float(run.k[n, j]), float(run.d[n, j])
    m = float(result.m[n, j])
    c = d + d_int
    zeta = c / (2.0 * math.sqrt(k * m)) if k > 0 and m > 0 else math.inf
    return {"d": d, "d_total": c, "k": k, "zeta": zeta}


def _run_figures(result: ReplayResult, run: Run, j: int) -> dict[str, Any]:
    n, spring, damper = _peak_force(run, j, np.asarray(result.data.valid, bool))
    return {
        **_gains(result, run, j, n),
        "t_peak_force": float(result.t[n]),
        "peak_force": abs(spring + damper),
        "spring_force": spring,
        "damper_force": damper,
    }


def _set_by(result: ReplayResult, j: int, n: int) -> str | None:
    """What set the schedule's damping at sample ``n``: ``bound`` or a limit's name."""
    codes = result.schedule_limit
    if codes is None:
        return None
    name = LIMIT_NAMES[int(codes[n, j])]
    return "bound" if name == "none" else name


def _d_star(result: ReplayResult, j: int, n: int, constraint: str) -> float | None:
    """The damping the bound alone asks at sample ``n`` by ``constraint`` (before limits)."""
    box = _box(result, AXES[j])
    if box is None:
        return None
    zeta = float(result.inputs.get("schedule_zeta", 1.0))
    kappa = damping_kappa(
        float(result.b[n, j]),
        box[0],
        box[1],
        constraint="linear" if constraint == "linear" else "exact",
        zeta=zeta,
    )
    return float(kappa) * float(result.m[n, j])


def _box(result: ReplayResult, axis: str) -> tuple[float, float] | None:
    x0_max, xdot0_max = (
        result.inputs.get("schedule_x0_max"),
        result.inputs.get("schedule_xdot0_max"),
    )
    if not (isinstance(x0_max, dict) and isinstance(xdot0_max, dict)):
        return None
    x0, xd = x0_max.get(axis), xdot0_max.get(axis)
    numbers = all(isinstance(v, int | float) and not isinstance(v, bool) for v in (x0, xd))
    if not numbers:
        return None
    assert isinstance(x0, int | float)
    assert isinstance(xd, int | float)
    return float(x0), float(xd)


def _outside_limits(result: ReplayResult, gains: dict[str, float], j: int) -> list[str]:
    """Which of the replay's limits a fixed set's closed-loop gains leave."""
    raw = result.inputs.get("limits")
    limits = Limits(**raw) if isinstance(raw, dict) else Limits()
    axis = AXES[j]
    c, k = gains["d_total"], gains["k"]
    out = []
    for value, name, bound, below in (
        (c, "l_d", limits.l_d[j], True),
        (c, "u_d", limits.u_d[j], False),
        (k, "l_k", limits.l_k[j], True),
        (k, "u_k", limits.u_k[j], False),
    ):
        if (value < bound * (1 - 1e-9)) if below else (value > bound * (1 + 1e-9)):
            what = "total damping" if name.endswith("_d") else "stiffness"
            symbol = "d" if name.endswith("_d") else "k"
            side = "below" if below else "above"
            out.append(f"{what} {value:.4g} {side} {name} {bound:.4g} {unit(symbol, axis)}")
    return out


def _pct(a: float, b: float) -> str:
    return f"{100.0 * (a / b - 1.0):.0f} %"


def comparison_reasons(result: ReplayResult) -> list[dict[str, Any]]:
    """Per ``--compare`` set and axis where it kept the bounds with less peak force than the
    schedule, why the schedule differs (keys in docs/json.md, ``comparison_reasons``)."""
    sched = result.schedule_run
    out: list[dict[str, Any]] = []
    for run in result.compare:
        for j, axis in enumerate(AXES):
            if not (
                run.bounds.violations[j] == 0
                and sched.bounds.violations[j] == 0
                and run.figures.peak_force[j] < sched.figures.peak_force[j] * (1 - 1e-3)
            ):
                continue
            out.append(_reason(result, run, j, axis))
    return out


def _reason(result: ReplayResult, run: Run, j: int, axis: str) -> dict[str, Any]:
    sched_fig = _run_figures(result, result.schedule_run, j)
    fixed_fig = _run_figures(result, run, j)
    n = int(np.clip(np.searchsorted(result.t, sched_fig["t_peak_force"]), 0, len(result.t) - 1))
    set_by = _set_by(result, j, n)
    constraint = result.inputs.get("schedule_constraint")
    box = _box(result, axis)
    row: dict[str, Any] = {
        "compare": run.name,
        "axis": axis,
        "set_by": set_by,
        "b": float(result.b[n, j]),
        "x0_max": None if box is None else box[0],
        "xdot0_max": None if box is None else box[1],
        "d_star_exact": _d_star(result, j, n, "exact"),
        "d_star_linear": _d_star(result, j, n, "linear"),
        "schedule": sched_fig,
        "fixed": fixed_fig,
    }
    valid = np.asarray(result.data.valid, bool)
    if valid.any():
        x_abs, v_abs = np.abs(result.data.x[:, j]), np.abs(result.data.xdot[:, j])
        i = int(np.argmax(np.where(valid, x_abs, -1.0)))
        v = int(np.argmax(np.where(valid, v_abs, -1.0)))
        row["log_max_abs_error"], row["t_log_max_abs_error"] = float(x_abs[i]), float(result.t[i])
        row["log_max_abs_rate"], row["t_log_max_abs_rate"] = float(v_abs[v]), float(result.t[v])
    fixed_gains = fixed_fig
    if box is not None:
        peak, ratio, at = fixed_box_peak(
            fixed_gains["k"], fixed_gains["d_total"], result.m[:, j], result.b[:, j], *box
        )
        row["fixed"]["box_peak"], row["fixed"]["box_peak_to_b"] = peak, ratio
        row["fixed"]["t_box_peak"] = float(result.t[at])
    row["fixed"]["outside_limits"] = _outside_limits(result, fixed_gains, j)
    varying = _distinct_rows(result.m[:, j], result.b[:, j]) > 1
    row["reason"] = _reason_text(
        row, axis, str(constraint) if constraint else None, result, varying=varying
    )
    return row


def _reason_text(
    row: dict[str, Any],
    axis: str,
    constraint: str | None,
    result: ReplayResult,
    *,
    varying: bool,
) -> str:
    s, f = row["schedule"], row["fixed"]
    name = row["compare"]
    ud, uk, ub = unit("d", axis), unit("k", axis), unit("b", axis)
    uf = unit("force", axis)
    zeta = float(result.inputs.get("schedule_zeta", 1.0))
    family = "critically damped" if zeta == 1.0 else f"damping ratio {zeta:.3g}"
    parts = []
    gains = f"total damping {s['d_total']:.4g} {ud}, k {s['k']:.4g} {uk}"
    set_by, exact, linear = row["set_by"], row["d_star_exact"], row["d_star_linear"]
    if set_by == "bound" and row["x0_max"] is not None:
        box = (
            f"x0_max {row['x0_max']:.4g} {ub}, xdot0_max {row['xdot0_max']:.4g} "
            f"{unit('xdot0_max', axis)}"
        )
        text = (
            f"the bound sets the schedule there ({gains}): the least {family} gains whose worst "
            f"case over the error box ({box}) stays within b = {row['b']:.4g} {ub}"
        )
        if constraint == "linear" and exact is not None and linear:
            text += f", by the paper's linear bound (the exact peak allows {exact:.4g} {ud})"
        elif exact and linear is not None and math.isfinite(linear):
            text += (
                f", by the exact peak (the paper's linear bound would ask {linear:.4g} {ud}, "
                f"{_pct(linear, exact)} more)"
            )
        parts.append(text)
    elif set_by == "rate":
        parts.append(
            f"the rate limit of eq. 24 holds the schedule's damping up there ({gains}) after a "
            "stiffer span"
        )
    elif set_by == "d_intrinsic":
        parts.append(f"the intrinsic damping alone exceeds the plan's total there ({gains})")
    elif set_by is not None and set_by != "bound":
        bound_alone = ""
        if exact is not None and not math.isfinite(exact):
            bound_alone = "; no damping keeps the bound there (b <= x0_max)"
        elif exact is not None:
            verb = "would need" if exact > s["d_total"] else "would allow"
            bound_alone = f"; the bound alone {verb} {exact:.4g} {ud}"
        parts.append(f"the limit {set_by} holds the schedule there ({gains}{bound_alone})")
    else:
        parts.append(f"the schedule does not say what set its gains ({gains})")
    if "box_peak" in f and math.isfinite(f["box_peak_to_b"]):
        where = f" at t = {f['t_box_peak']:.3f} s" if varying else ""
        worst = (
            f"{name}'s worst case over the same box is {f['box_peak']:.4g} {ub} "
            f"({f['box_peak_to_b']:.2f} b{where})"
        )
        if f["box_peak_to_b"] > 1.0:
            worst += ": it keeps b on this log only, not for every initial error in the box"
        elif set_by == "bound" and abs(f["zeta"] - zeta) > 1e-3:
            worst += (
                f", so it too guarantees b, with damping ratio {f['zeta']:.2f}: stiffness "
                f"{f['k']:.4g} against {s['k']:.4g} {uk}, total damping {f['d_total']:.4g} "
                f"against {s['d_total']:.4g} {ud}; the plan keeps to {family} gains (plan --zeta "
                "plans another ratio)"
            )
        else:
            worst += ", so it too guarantees b"
        parts.append(worst)
    elif "box_peak" in f:
        parts.append(f"{name} has no stiffness: nothing guarantees b for it")
    if f["outside_limits"]:
        outside = "; ".join(f["outside_limits"])
        parts.append(f"{name} is outside the limits the schedule keeps ({outside})")
    parts.append(
        f"peak force {s['peak_force']:.3g} {uf} for the schedule (k x {s['spring_force']:.3g}, "
        f"d x' {s['damper_force']:.3g}) against {f['peak_force']:.3g} {uf} for {name} "
        f"(k x {f['spring_force']:.3g}, d x' {f['damper_force']:.3g})"
    )
    if "log_max_abs_error" in row:
        apart = abs(row["t_log_max_abs_error"] - row["t_log_max_abs_rate"]) > 0.05
        parts.append(
            f"this log's largest |x| was {row['log_max_abs_error']:.4g} {ub} "
            f"(t = {row['t_log_max_abs_error']:.3f} s) and its largest |x'| "
            f"{row['log_max_abs_rate']:.4g} {unit('xdot0_max', axis)} "
            f"(t = {row['t_log_max_abs_rate']:.3f} s)"
            + (": the box's worst corner has both at once" if apart else "")
        )
    return f"{axis}, against {name}: " + "; ".join(parts)


def comparison_notes(
    result: ReplayResult, reasons: list[dict[str, Any]] | None = None
) -> list[str]:
    """Per ``--compare`` set that kept the bounds with less peak force than the schedule on
    some axes, a plain note of it, then one line per axis saying why
    (:func:`comparison_reasons`, or ``reasons`` if the caller has them)."""
    if reasons is None:
        reasons = comparison_reasons(result)
    sched = result.schedule_run
    out = []
    for run in result.compare:
        mine = [r for r in reasons if r["compare"] == run.name]
        if not mine:
            continue
        figures = ", ".join(
            f"{r['axis']} {run.figures.peak_force[AXES.index(r['axis'])]:.3g} against "
            f"{sched.figures.peak_force[AXES.index(r['axis'])]:.3g} {unit('force', r['axis'])}"
            for r in mine
        )
        out.append(
            f"the fixed gains {run.name} kept the bounds on this log with less peak force than "
            f"the schedule on {', '.join(r['axis'] for r in mine)} ({figures}). The schedule's "
            "guarantee is for the worst case of the error box it was planned for (x0_max, "
            "xdot0_max: any initial error within it), within the limits, not for this log's "
            "disturbance"
        )
        out.extend(r["reason"] for r in mine)
    return out
