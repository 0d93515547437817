"""The commands that reproduce the paper's figures (scripts/paper_figures.sh) still run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NAMES = [
    "fig4_crawl_schedule.png",
    "fig4_crawl_replay_x.png",
    "fig5_bound_change.png",
    "fig7_rough_terrain.png",
    "fig7_rough_terrain_replay_x.png",
]


@pytest.mark.slow(seconds=90)
def test_paper_figure_commands_run(tmp_path: Path) -> None:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["PAPER_DURATION"] = "40"  # long enough for the bound changes at 15, 37 and 38 s
    env["MPLBACKEND"] = "Agg"
    out = subprocess.run(
        ["bash", str(ROOT / "scripts" / "paper_figures.sh"), str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    for name in NAMES:
        made = tmp_path / name
        assert made.stat().st_size > 30_000, name
        assert made.read_bytes()[:4] == b"\x89PNG"
        assert (ROOT / "docs" / "figures" / name).exists(), f"docs/figures/{name} is not committed"
