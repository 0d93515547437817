"""Plotting from a notebook: impplan's figures leave the caller's backend and pyplot alone."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import impplan_cli

SAMPLES = Path(__file__).parents[2] / "sample_logs"


def test_no_module_switches_the_backend_or_uses_pyplot() -> None:
    package = Path(impplan_cli.__file__).parent
    offenders = [
        str(path.relative_to(package))
        for path in package.rglob("*.py")
        if re.search(
            r"matplotlib\.use\(|import matplotlib\.pyplot|from matplotlib import pyplot",
            path.read_text(),
        )
    ]
    assert offenders == []


@pytest.mark.slow
def test_plots_keep_the_callers_backend(tmp_path: Path) -> None:
    script = f"""
import sys, matplotlib
matplotlib.use("svg")
from impplan_cli.api.errors import compute_errors
from impplan_cli.api.plan import plan
from impplan_cli.report.errors_plot import plot_errors
from impplan_cli.report.plan_figure import plot_plan
res = compute_errors({str(SAMPLES / "walk-rough.mcap")!r})
plot_errors(res, {str(tmp_path / "e.png")!r}, force=False)
p = plan(x0_max=res.maxima.x0_max, xdot0_max=res.maxima.xdot0_max,
         inertia=[30, 30, 30, 1, 2, 2], b=[0.1] * 6, duration=1.0)
plot_plan(p, {str(tmp_path / "p.png")!r}, force=False)
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["svg", "False"]
    for name in ("e.png", "p.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_figures_for_a_notebook_are_returned_not_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from matplotlib.figure import Figure

    from impplan_cli.api.errors import compute_errors
    from impplan_cli.api.identify import identify
    from impplan_cli.api.plan import plan
    from impplan_cli.api.replay import replay_log
    from impplan_cli.report.errors_plot import errors_figure
    from impplan_cli.report.identify_figures import identify_figure, identify_summary_figure
    from impplan_cli.report.plan_figure import plan_figure
    from impplan_cli.report.replay_report import replay_figure

    monkeypatch.chdir(tmp_path)
    errors = compute_errors(SAMPLES / "walk-rough.mcap")
    ident = identify(SAMPLES / "identify.mcap", axes="z")
    planned = plan(errors=errors, identified=ident, inertia=[30, 30, 30, 1, 2, 2], b=[0.1] * 6)
    replayed = replay_log(SAMPLES / "walk-rough.mcap", planned.schedule, end_s=2.0)
    figures = {
        "errors": (errors_figure(errors), 12),
        "plan": (plan_figure(planned), 8),
        "identify": (identify_figure(ident, "z"), len(ident.axes["z"].fit.trials)),
        "summary": (identify_summary_figure(ident), 3),
        "replay": (replay_figure(replayed, "yaw"), 6),  # error, zoom, d, k, inertia, verdict
    }
    for name, (fig, panels) in figures.items():
        assert isinstance(fig, Figure), name
        assert len(fig.axes) == panels, name
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(KeyError):
        identify_figure(ident, "x")  # not identified
    with pytest.raises(ValueError, match="not in tuple"):
        replay_figure(replayed, "Yaw")
