"""The error time series of ``impplan errors --plot``, with the maxima marked."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from impplan_cli.naming import AXES, unit
from impplan_cli.report.figure import envelope, new_figure, save_figure

if TYPE_CHECKING:
    from impplan_cli.api.errors import ErrorsResult


def plot_errors(result: ErrorsResult, path: str | Path, *, force: bool = False) -> Path:
    """Write :func:`errors_figure` to ``path``; the format follows the suffix (png, svg, pdf).

    Raises:
        OutputExistsError: ``path`` exists and ``force`` is false.
    """
    return save_figure(errors_figure(result), path, force=force)


def errors_figure(result: ErrorsResult) -> Any:
    """x and xdot per axis over time with the maxima marked, as a ``matplotlib.figure.Figure``
    (a notebook shows it inline; nothing is written)."""
    data, m = result.data, result.maxima
    fig = new_figure(figsize=(11, 12), layout="constrained")
    axes = fig.subplots(6, 2, sharex=True)
    valid = data.valid
    for i, axis in enumerate(AXES):
        for j, (series, peak, t_peak, name, sym) in enumerate(
            (
                (data.x[:, i], m.x0_max[i], m.t_x0[i], "error", "x0_max"),
                (data.xdot[:, i], m.xdot0_max[i], m.t_xdot0[i], "error rate", "xdot0_max"),
            )
        ):
            ax = axes[i, j]
            # min and max per bucket: an hour at 400 Hz draws fast, and every peak shows
            ax.plot(*envelope(data.t, series, valid=valid), lw=0.7, color="tab:blue")
            ax.axhline(peak, color="tab:red", lw=0.8, ls="--")
            ax.axhline(-peak, color="tab:red", lw=0.8, ls="--")
            k = int(np.argmin(np.abs(data.t - t_peak)))
            ax.plot([t_peak], [series[k]], "o", color="tab:red", ms=4)
            ax.set_ylabel(f"{axis} {name} [{unit(sym, axis)}]")
            ax.set_title(f"{sym} = {peak:.4g} at t = {t_peak:.3f} s", fontsize=8, loc="right")
            for gap in data.gaps:
                ax.axvspan(gap.t0, gap.t1, color="0.85")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    label = "maximum" if result.percentile is None else f"{result.percentile:g}th percentile"
    fig.suptitle(f"Tracking errors of {data.path.name} ({label} marked)")
    return fig
