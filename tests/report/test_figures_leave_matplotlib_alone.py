"""Plotting from a notebook: impplan's figures leave the caller's backend and pyplot alone."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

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
