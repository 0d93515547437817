"""Figures of ``impplan identify --plot DIR``.

Per identified axis:

- ``identify_<axis>.png``: every trial's measured free response with the output-error fit
  (and the linear estimate's, dotted), in a grid of stiffness (rows) by displacement
  (columns); repetitions share a cell.
- ``identify_<axis>_residuals.png``: the residuals (measured minus output-error fit) in the
  same grid, with the ±2 sigma band of the residual noise.

And ``identify_summary.png``: per axis, m and d_intrinsic of both estimators with their
95 % intervals and the leave-one-stiffness-out estimates, and each trial's fit by k.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from impplan_cli.core.identification.trials import Trial
from impplan_cli.naming import TRANSLATIONAL, unit
from impplan_cli.outputs import atomic_output
from impplan_cli.report.figure import new_figure, rc_params

if TYPE_CHECKING:
    from impplan_cli.api.identify import AxisResult, IdentifyResult

DPI = 110


def plot_identification(
    result: IdentifyResult, out_dir: str | Path, *, force: bool = False
) -> list[Path]:
    """Write the figures of every identified axis and the summary into the folder ``out_dir``,
    whole: a previous folder of them is replaced (with ``force``), a folder that holds other
    files is not (see :func:`impplan_cli.outputs.atomic_output`).

    Raises:
        OutputExistsError: The folder exists (and is not empty) and ``force`` is false.
        ConfigError: It holds files these figures would not replace, or is not a folder.
    """
    out = Path(out_dir)
    names = []
    with atomic_output(out, force=force, directory=True) as tmp:
        tmp.mkdir()
        for axis, res in result.axes.items():
            for residuals in (False, True):
                fig = _grid_figure(res, residuals=residuals)
                names.append(f"identify_{axis}{'_residuals' if residuals else ''}.png")
                fig.savefig(tmp / names[-1], format="png", dpi=DPI)
        fig = _summary_figure(result)
        names.append("identify_summary.png")
        fig.savefig(tmp / names[-1], format="png", dpi=DPI)
    return [out / name for name in names]


def identify_figure(result: IdentifyResult, axis: str, *, residuals: bool = False) -> Any:
    """One axis's free responses (or their residuals) against the fits, as a
    ``matplotlib.figure.Figure`` (a notebook shows it inline; nothing is written).

    Raises:
        KeyError: ``axis`` was not identified.
    """
    return _grid_figure(result.axes[axis], residuals=residuals)


def identify_summary_figure(result: IdentifyResult) -> Any:
    """m and d_intrinsic with their intervals per axis, and the fit per trial, as a Figure."""
    return _summary_figure(result)


def displacement_groups(res: AxisResult) -> list[int]:
    """Column of each trial: nominal displacements when every trial has one, else |x0| clusters."""
    trials = res.trials
    nominal = [tr.span.x0 for tr in trials]
    if trials and all(x is not None for x in nominal):
        values = np.abs(np.array(nominal, dtype=float))
    else:
        values = np.abs(res.best.x0)
    order = np.argsort(values)
    groups = np.zeros(len(values), dtype=int)
    current, anchor = 0, None
    for i in order:
        v = float(values[i])
        if anchor is not None and abs(v - anchor) > 0.15 * max(anchor, 1e-12):
            current += 1
            anchor = v
        elif anchor is None:
            anchor = v
        groups[i] = current
    return [int(g) for g in groups]


def _grid_figure(res: AxisResult, *, residuals: bool) -> Any:
    axis = res.axis
    best, lin = res.best, res.fit.linear
    ks = list(res.fit.k_values)
    cols = displacement_groups(res)
    n_cols = max(cols) + 1 if cols else 1
    fig = new_figure(figsize=(2.9 * n_cols + 1, 2.2 * len(ks) + 1), layout="constrained")
    grid = fig.subplots(len(ks), n_cols, sharex=True, squeeze=False)
    x_unit = "m" if axis in TRANSLATIONAL else "rad"
    labels: dict[tuple[int, int], list[float]] = {}
    colors = rc_params()["axes.prop_cycle"].by_key()["color"]
    for i, tr in enumerate(res.fit.trials):
        row = next(j for j, k in enumerate(ks) if np.isclose(k, tr.k, rtol=1e-6))
        cell = grid[row, cols[i]]
        seen = labels.setdefault((row, cols[i]), [])
        color = colors[len(seen) % len(colors)]
        if residuals:
            cell.plot(tr.t, tr.x - best.fitted[i], lw=0.6, color=color)
        else:
            cell.plot(tr.t, tr.x, lw=0.6, color=color, alpha=0.8)
            cell.plot(tr.t, best.fitted[i], lw=1.0, ls="--", color="black")
            cell.plot(tr.t, lin.fitted[i], lw=0.8, ls=":", color="tab:red")
        seen.append(float(best.trial_fit_percent[i]))
        nominal = tr.span.x0 if isinstance(tr, Trial) else None
        shown = abs(float(best.x0[i])) if nominal is None else abs(nominal)
        cell.set_title(
            f"k = {tr.k:g}, |x0| {'=' if nominal is not None else '~'} {shown:.3g}: fit "
            + ", ".join(f"{f:.1f}" for f in seen)
            + " %",
            fontsize=7,
        )
    for (row, col), _ in labels.items():
        cell = grid[row, col]
        cell.tick_params(labelsize=7)
        if residuals:
            for sign in (-2, 2):
                cell.axhline(sign * best.sigma, color="0.5", lw=0.6, ls="--")
    for row in range(len(ks)):
        grid[row, 0].set_ylabel(
            f"{'residual' if residuals else axis} [{x_unit}]\nk = {ks[row]:g} {unit('k', axis)}",
            fontsize=8,
        )
    for col in range(n_cols):
        grid[-1, col].set_xlabel("t since release [s]", fontsize=8)
    what = "Residuals (measured - output-error fit)" if residuals else "Free responses"
    fixed = " (fixed)" if best.m_fixed else ""
    parts = [
        f"{what}, axis {axis}:",
        f"m = {best.m:.4g} {unit('m', axis)}{fixed}, d_intrinsic = "
        f"{best.d_intrinsic:.4g} {unit('d', axis)}, fit {best.fit_percent:.2f} %",
        *([] if residuals else ["(dashed: output error, dotted: linear)"]),
    ]
    # one line where the grid is wide enough, else one line per part
    fig.suptitle((" " if n_cols > 2 else "\n").join(parts), fontsize=9)
    return fig


def _summary_figure(result: IdentifyResult) -> Any:
    axes = list(result.axes)
    fig = new_figure(figsize=(12, 2.8 * len(axes) + 0.6), layout="constrained")
    grid = fig.subplots(len(axes), 3, squeeze=False)
    for row, axis in enumerate(axes):
        res = result.axes[axis]
        estimates = (res.fit.linear, res.fit.output_error)
        for col, (name, sym) in enumerate((("m", "m"), ("d_intrinsic", "d"))):
            ax = grid[row, col]
            for j, est in enumerate(estimates):
                value = est.m if name == "m" else est.d_intrinsic
                ci = est.m_ci95 if name == "m" else est.d_intrinsic_ci95
                ax.errorbar(
                    [j], [value], yerr=[[value - ci[0]], [ci[1] - value]], fmt="o", capsize=4
                )
                if est.cv is not None:
                    folds = [m if name == "m" else d for _, _, m, d in est.cv.by_k]
                    ax.plot([j + 0.2] * len(folds), folds, "x", color="0.4", ms=5)
            ax.set_xticks([0, 1], ["linear", "output error"])
            ax.set_xlim(-0.5, 1.7)
            ax.set_ylabel(f"{axis}: {name} [{unit(sym, axis)}]", fontsize=8)
            ax.tick_params(labelsize=7)
            if row == 0:
                ax.set_title(f"{name}, 95 % CI (x: leave-one-k-out)", fontsize=9)
        ax = grid[row, 2]
        for est, marker in zip(estimates, ("s", "o"), strict=True):
            ks = [tr.k for tr in res.fit.trials]
            ax.plot(ks, est.trial_fit_percent, marker, ms=4, alpha=0.7, label=est.method)
        ax.set_xlabel(f"k [{unit('k', axis)}]", fontsize=8)
        ax.set_ylabel("fit [%]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7)
        if row == 0:
            ax.set_title("NRMSE fit per trial", fontsize=9)
    fig.suptitle("Identification summary", fontsize=10)
    return fig
