"""The replay report in a real headless browser: no console errors, every figure shown."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from impplan_cli.api.simulate import simulate
from impplan_cli.cli import main

CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser")) if p), None)
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-logging=stderr",
    "--v=0",
    "--virtual-time-budget=5000",
]
PROBE = """<script>
window.addEventListener('load', () => {
  const imgs = Array.from(document.images);
  const shown = imgs.filter(i => i.complete && i.naturalWidth > 100 && i.naturalHeight > 100);
  const page = document.documentElement.scrollWidth;
  const verdict = document.querySelector('.verdict span');
  document.title = 'IMAGES ' + shown.length + '/' + imgs.length
    + ' OVERFLOW ' + (page > window.innerWidth ? 'yes' : 'no')
    + ' VERDICT ' + (verdict ? verdict.textContent : 'none');
});
</script>"""
WIDTHS = {"desktop": "1200,2000", "phone": "390,844"}
"""Window sizes the page is checked at: a desktop and a phone's portrait width."""


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (Debian package chromium)")
def test_report_loads_in_chromium(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "push.mcap"
    simulate("push", log, duration_s=16.0)
    sched = tmp_path / "schedule.json"
    axes = {
        a: {"m": [m], "b": [0.5], "d": [d], "k": [k]}
        for a, m, d, k in [
            ("x", 30, 230, 440),
            ("y", 30, 230, 440),
            ("z", 30, 230, 440),
            ("roll", 0.6, 19, 200),
            ("pitch", 1.6, 36, 200),
            ("yaw", 1.8, 38, 200),
        ]
    }
    sched.write_text(json.dumps({"ts": 0.0025, "t": [0.0], "axes": axes}))
    with pytest.raises(SystemExit):
        main(
            [
                "replay",
                str(log),
                "--schedule",
                str(sched),
                "--compare",
                "low",
                "-o",
                str(tmp_path / "rep"),
                "--fail-on",
                "none",
            ]
        )
    capsys.readouterr()
    page = (tmp_path / "rep" / "report.html").read_text()
    verdict = json.loads((tmp_path / "rep" / "summary.json").read_text())["verdict"]
    probed = tmp_path / "probed.html"
    probed.write_text(page.replace("</body>", PROBE + "</body>"))
    assert CHROMIUM is not None
    for name, size in WIDTHS.items():
        out = subprocess.run(
            [
                CHROMIUM,
                *FLAGS,
                f"--user-data-dir={tmp_path / ('profile-' + name)}",
                f"--window-size={size}",
                "--dump-dom",
                probed.as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert out.returncode == 0, out.stderr[-2000:]
        # Every figure shown; the page no wider than the window (wide tables scroll inside
        # their own box); the verdict on top.
        assert f"<title>IMAGES 6/6 OVERFLOW no VERDICT {verdict}</title>" in out.stdout, name
        console = [
            line for line in out.stderr.splitlines() if "CONSOLE" in line or "Uncaught" in line
        ]
        assert console == [], name
        # The page as shipped (no probe) renders too.
        shot = tmp_path / f"shot-{name}.png"
        res = subprocess.run(
            [
                CHROMIUM,
                *FLAGS,
                f"--user-data-dir={tmp_path / ('profile-shot-' + name)}",
                f"--screenshot={shot}",
                f"--window-size={size}",
                (tmp_path / "rep" / "report.html").as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert res.returncode == 0, res.stderr[-2000:]
        assert shot.stat().st_size > 20_000, name


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (Debian package chromium)")
def test_chain_report_loads_in_chromium(chain: dict[str, Path], tmp_path: Path) -> None:
    page = chain["report"].read_text()
    images = page.count("<img ")
    assert images == 13  # the schedule's figure, and six per replay
    verdicts = [
        json.loads((chain[n] / "summary.json").read_text())["verdict"]
        for n in ("replay_bounds", "replay_walk")
    ]
    worst = next((w for w in ("fail", "inconclusive") if w in verdicts), "pass")
    probed = tmp_path / "probed.html"
    probed.write_text(page.replace("</body>", PROBE + "</body>"))
    assert CHROMIUM is not None
    for name, size in WIDTHS.items():
        out = subprocess.run(
            [
                CHROMIUM,
                *FLAGS,
                f"--user-data-dir={tmp_path / ('profile-' + name)}",
                f"--window-size={size}",
                "--dump-dom",
                probed.as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert out.returncode == 0, out.stderr[-2000:]
        # Every figure decoded (the folded ones too), the page no wider than the window, the
        # replays' overall verdict on top.
        title = f"<title>IMAGES {images}/{images} OVERFLOW no VERDICT {worst}</title>"
        assert title in out.stdout, (name, re.findall(r"<title>.*?</title>", out.stdout))
        console = [
            line for line in out.stderr.splitlines() if "CONSOLE" in line or "Uncaught" in line
        ]
        assert console == [], name
