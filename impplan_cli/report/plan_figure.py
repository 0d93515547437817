"""The figure of ``impplan plan --plot``, in the style of the paper's Fig. 4 and 5.

Rows: inertia ``m``, damping ``d``, stiffness ``k``, bounds ``b`` (with the guaranteed
peak); columns: translational and rotational axes. The range allowed by the limits is
shaded per axis; samples that cannot guarantee ``b`` are marked red, rate-limited
samples grey, on the time axis of the bounds panel.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.planning.schedule import LIMIT_CODES
from impplan_cli.naming import AXES, ROTATIONAL, TRANSLATIONAL, unit
from impplan_cli.report.figure import envelope, new_figure, save_figure

if TYPE_CHECKING:
    from impplan_cli.api.plan import PlanResult
    from impplan_cli.core.planning.schedule import Schedule

COLORS = ("tab:blue", "tab:orange", "tab:green")


def _spans(t: NDArray[Any], mask: NDArray[np.bool_], ts: float) -> list[tuple[float, float]]:
    """Time spans ``[t0, t1)`` where ``mask`` holds."""
    if not mask.any():
        return []
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(float(t[a]), float(t[b - 1] + ts)) for a, b in zip(starts, stops, strict=True)]


def plot_plan(result: PlanResult, path: str | Path, *, force: bool = False) -> Path:
    """Write :func:`plan_figure` to ``path``; the format follows the suffix (png, svg, pdf).

    Raises:
        OutputExistsError: ``path`` exists and ``force`` is false.
    """
    return save_figure(plan_figure(result), path, force=force)


def plan_figure(result: PlanResult) -> Any:
    """The plan's ``matplotlib.figure.Figure`` (a notebook shows it inline; nothing is written)."""
    return schedule_figure(result.schedule)


def schedule_figure(s: Schedule) -> Any:
    """:func:`plan_figure` of a schedule (one read from its file, for the chain's report)."""
    limits = s.inputs.get("limits", {})
    t = s.t if len(s) > 1 else np.array([s.t[0], s.t[0] + s.ts])
    rows = 1 if len(s) > 1 else 0

    def series(arr: NDArray[Any], j: int) -> NDArray[Any]:
        col = arr[:, j]
        return col if rows else np.repeat(col, 2)

    fig = new_figure(figsize=(12, 10), layout="constrained")
    axes = fig.subplots(4, 2, sharex=True)
    for c, group in enumerate((TRANSLATIONAL, ROTATIONAL)):
        for i, axis in enumerate(group):
            j = AXES.index(axis)
            color = COLORS[i]
            # The damping limits bound d_total (the controller's d plus the intrinsic damping):
            # with intrinsic damping the solid line is d_total, inside the limits' band, and the
            # controller's d is dashed.
            d_main = s.d if s.d_total is None else s.d_total
            panels: list[tuple[int, str, NDArray[Any], str | None, str | None]] = [
                (0, "m", s.m, None, None),
                (1, "d", d_main, "l_d", "u_d"),
                (2, "k", s.k, "l_k", "u_k"),
            ]
            for row, sym, arr, lo_key, hi_key in panels:
                ax = axes[row, c]
                ax.plot(*envelope(t, series(arr, j)), color=color, lw=0.9, label=axis)
                if lo_key and hi_key and lo_key in limits and hi_key in limits:
                    lo, hi = limits[lo_key][j], limits[hi_key][j]
                    hi = hi if hi is not None and np.isfinite(hi) else np.nan
                    if np.isfinite(hi):
                        ax.axhspan(lo, hi, color=color, alpha=0.07, lw=0)
                        ax.axhline(hi, color=color, lw=0.6, ls=":")
                    ax.axhline(lo, color=color, lw=0.6, ls=":")
                name = "d_total, d" if sym == "d" and s.d_total is not None else sym
                ax.set_ylabel(f"{name} [{unit(sym, group[0])}]")
            if s.d_total is not None:
                axes[1, c].plot(
                    *envelope(t, series(s.d, j)),
                    color=color,
                    lw=0.7,
                    ls="--",
                )
            ax_b = axes[3, c]
            ax_b.plot(*envelope(t, series(s.b, j)), color=color, lw=1.0, label=f"b {axis}")
            if s.peak is not None:
                peak = np.where(np.isfinite(s.peak[:, j]), s.peak[:, j], np.nan)
                ax_b.plot(*envelope(t, series(peak[:, None], 0)), color=color, lw=0.6, ls="--")
            ax_b.set_ylabel(f"b [{unit('b', group[0])}]")
        ax_b = axes[3, c]
        cols = [AXES.index(a) for a in group]
        if s.feasible is not None and len(s) > 1:
            bad = np.asarray(~s.feasible[:, cols].all(axis=1), dtype=bool)
            for t0, t1 in _spans(s.t, bad, s.ts):
                for row in range(4):
                    axes[row, c].axvspan(t0, t1, color="tab:red", alpha=0.12, lw=0)
        if s.limit is not None and len(s) > 1:
            rate = np.asarray((s.limit[:, cols] == LIMIT_CODES["rate"]).any(axis=1), dtype=bool)
            for t0, t1 in _spans(s.t, rate, s.ts):
                axes[1, c].axvspan(t0, t1, color="0.6", alpha=0.25, lw=0)
        axes[0, c].legend(loc="upper right", fontsize=8, ncols=3)
        axes[0, c].set_title("translational" if c == 0 else "rotational")
        axes[3, c].set_xlabel("t [s]")
    damping = (
        "damping: solid d_total (what the limits bound), dashed the controller's d; "
        if s.d_total is not None
        else ""
    )
    note = f"{damping}bounds: dashed the guaranteed peak; red: b not guaranteed"
    fig.suptitle(
        f"Gain schedule ({s.constraint} constraint, zeta = {s.zeta:g}, ts = {s.ts:g} s)\n{note}",
        fontsize=10,
    )
    return fig
