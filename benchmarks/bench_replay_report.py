"""``impplan replay -o DIR`` (figures and report) against ``impplan replay`` without it, on the
sample logs as ``make demo`` replays them (``scripts/demo.sh``): the walking and push logs under
the plan over the push log's inertia, the crawl under its time-varying plan, each with
``--identified`` and the paper's low and high gains compared.

Each command runs in this process (``impplan_cli.cli.main``), warm: numba's loops compiled and
the modules imported before the clock starts; with and without ``-o`` interleaved, best of
``REPEATS``. Then where ``-o``'s time goes (the summary, the six figures as PNG and SVG, the
page; of the figures' time, the shares of drawing them, of the PNGs and of the SVGs), and the
same commands in a fresh process each, as a user types them: without ``-o``, with it (the
figures drawn by forked processes beside the replay unless the cores are all taken,
:mod:`impplan_cli.report.figure_worker`), and with it and ``IMPPLAN_FIGURE_PROCESSES=1``
(always forked) and ``=0`` (always drawn in the command's process), interleaved,
best of ``FRESH_REPEATS``, with the CPU time of each (its children's included) and the load
average. ``IMPPLAN_BENCH_PROFILE=1`` also prints cProfile's heaviest calls of one ``-o`` run.

Target: ``replay -o`` at most 1.5x ``replay`` without it on every sample log; met or not is
printed for each, warm and fresh.
"""

from __future__ import annotations

import contextlib
import cProfile
import io
import os
import pstats
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "sample_logs"
OUT = Path("bench_output") / "replay_report"
B = "0.04,0.04,0.04,0.5236,0.5236,0.5236"  # the paper's b: 4 cm, pi/6 rad
CRAWL_BOUNDS = """\
- {t: 0.0, b: [0.04, 0.04, 0.04, 0.5236, 0.5236, 0.5236]}
- {t: 6.0, b: [0.04, 0.04, 0.012, 0.5236, 0.5236, 0.5236]}
"""
REPEATS = 5
FRESH_REPEATS = 3
TARGET = 1.5


def _verdict(ratio: float) -> str:
    return "met" if ratio <= TARGET else "NOT met"


def _cli(args: list[str]) -> None:
    """One command in this process, its output discarded; exit 0 expected."""
    from impplan_cli.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            main(args)
        except SystemExit as done:
            if done.code not in (0, None):
                raise RuntimeError(f"impplan {' '.join(args)}: exit {done.code}") from None


def _inputs() -> dict[str, list[str]]:
    """The demo's errors, identification and plans (in ``OUT``); each replay's arguments,
    without ``-o``, by log name."""
    OUT.mkdir(parents=True, exist_ok=True)
    errors, ident = OUT / "errors.json", OUT / "identified.json"
    sched, sched_crawl = OUT / "schedule.json", OUT / "schedule-crawl.json"
    bounds = OUT / "bounds-crawl.yaml"
    bounds.write_text(CRAWL_BOUNDS, encoding="utf-8")
    _cli(["errors", str(LOGS / "walk-rough.mcap"), "-o", str(errors), "--force"])
    _cli(["identify", str(LOGS / "identify.mcap"), "-o", str(ident), "--force"])
    plan = ["plan", "--errors", str(errors), "--identified", str(ident), "--force"]
    _cli([*plan, "--inertia-log", str(LOGS / "push-ros2-mcap"), "--b", B, "-o", str(sched)])
    crawl = ["--inertia-log", str(LOGS / "crawl.bag"), "--bounds", str(bounds)]
    _cli([*plan, *crawl, "-o", str(sched_crawl)])
    common = ["--identified", str(ident), "--compare", "low", "--compare", "high"]
    common += ["--fail-on", "none"]
    return {
        log: ["replay", str(LOGS / log), "--schedule", str(s), *common]
        for log, s in (
            ("walk-rough.mcap", sched),
            ("push-ros2-mcap", sched),
            ("crawl.bag", sched_crawl),
        )
    }


def _with_output(args: list[str], name: str) -> list[str]:
    return [*args, "-o", str(OUT / f"replay-{name}"), "--force"]


def _best(runs: Sequence[Callable[[], object]], repeats: int) -> list[float]:
    """Best wall time of each of ``runs``, called in turn ``repeats`` times (interleaved, so
    that each sees the machine in the same states), s."""
    times: list[list[float]] = [[] for _ in runs]
    for _ in range(repeats):
        for i, run in enumerate(runs):
            start = time.perf_counter()
            run()
            times[i].append(time.perf_counter() - start)
    return [min(t) for t in times]


def _phases(args: list[str]) -> tuple[dict[str, float], dict[str, float]]:
    """Seconds of each part of ``-o``'s work from the replay's result (best of ``REPEATS``),
    and the shares of the figures' time (cProfile of one :func:`write_figures`)."""
    from impplan_cli.api.replay import replay_log
    from impplan_cli.files.plan_inputs import load_identified
    from impplan_cli.files.schedule_read import read_schedule
    from impplan_cli.report import replay_report as rr

    log, schedule = args[1], args[args.index("--schedule") + 1]
    ident = load_identified(args[args.index("--identified") + 1]).d_intrinsic
    result = replay_log(
        log, read_schedule(schedule), compare=["low", "high"], d_intrinsic=ident.tolist()
    )
    folder = OUT / "phases"
    folder.mkdir(exist_ok=True)
    best: dict[str, float] = {}
    for _ in range(REPEATS):
        result.__dict__.pop("_summary", None)  # made once per result: make it again
        start = time.perf_counter()
        summary = result.to_json()
        parts = {"summary": time.perf_counter() - start}
        start = time.perf_counter()
        rr.write_figures(result, folder)
        parts["figures"] = time.perf_counter() - start
        start = time.perf_counter()
        rr.render_html(summary, folder)
        parts["html"] = time.perf_counter() - start
        for key, value in parts.items():
            best[key] = min(best.get(key, value), value)
    profile = cProfile.Profile()
    profile.runcall(rr.write_figures, result, folder)
    loaded: Any = pstats.Stats(profile)
    stats = loaded.stats  # (file, line, name) -> (.., cumulative, ..)
    total = sum(v[3] for k, v in stats.items() if k[2] == "write_figures")
    shares = {
        part: sum(v[3] for k, v in stats.items() if k[2] in names) / total
        for part, names in (
            ("drawing", ("_draw", "_empty", "_panels", "replay_figure")),
            ("PNG", ("print_png",)),
            ("SVG", ("print_svg",)),
        )
    }
    return best, shares


def _fresh(args: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall and CPU time (its children's included) of ``impplan ARGS`` as a fresh process, s."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "impplan_cli", *args],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, **(env or {})},
    )
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall, cpu


def _best_fresh(runs: Sequence[Callable[[], tuple[float, float]]]) -> list[tuple[float, float]]:
    """Each run's best wall time and the CPU time of that run, interleaved."""
    times: list[list[tuple[float, float]]] = [[] for _ in runs]
    for _ in range(FRESH_REPEATS):
        for i, run in enumerate(runs):
            times[i].append(run())
    return [min(t) for t in times]


def main() -> None:
    """Print the figures."""
    replays = _inputs()
    for name, args in replays.items():  # warm: every loop compiled, every module imported
        _cli(_with_output(args, name))
    figures: dict[str, Any] = {}
    for name, args in replays.items():
        runs = [partial(_cli, args), partial(_cli, _with_output(args, name))]
        plain, report = _best(runs, REPEATS)
        ratio = report / plain
        print(
            f"   {name:<16} in-process warm: replay {plain:.3f} s, with -o {report:.3f} s = "
            f"{ratio:.2f}x (target <= {TARGET}x: {_verdict(ratio)}), -o adds "
            f"{report - plain:.3f} s",
            flush=True,
        )
        parts, shares = _phases(args)
        print(
            "      -o's parts: "
            + ", ".join(f"{k} {v:.3f} s" for k, v in parts.items())
            + "; of the figures: "
            + ", ".join(f"{k} {100 * v:.0f} %" for k, v in shares.items())
        )
        figures[name] = {"replay_s": plain, "replay_o_s": report, "ratio": ratio}
    print(f"   load average {os.getloadavg()[0]:.2f} (1 min) on {os.cpu_count()} cores", flush=True)
    serial, forked = {"IMPPLAN_FIGURE_PROCESSES": "0"}, {"IMPPLAN_FIGURE_PROCESSES": "1"}
    for name, args in replays.items():
        out = _with_output(args, name)
        fresh = [
            partial(_fresh, args),
            partial(_fresh, out),
            partial(_fresh, out, forked),
            partial(_fresh, out, serial),
        ]
        (plain, plain_cpu), (report, report_cpu), *variants = _best_fresh(fresh)
        ratio = report / plain
        print(
            f"   {name:<16} fresh process: replay {plain:.2f} s (CPU {plain_cpu:.2f} s), with -o "
            f"{report:.2f} s (CPU {report_cpu:.2f} s) = {ratio:.2f}x (target <= {TARGET}x: "
            f"{_verdict(ratio)}, load {os.getloadavg()[0]:.1f})",
            flush=True,
        )
        (fork, fork_cpu), (alone, alone_cpu) = variants
        print(
            f"      -o, the figures always drawn by forked processes {fork:.2f} s (CPU "
            f"{fork_cpu:.2f} s) = {fork / plain:.2f}x; always in the command's process "
            f"{alone:.2f} s (CPU {alone_cpu:.2f} s) = {alone / plain:.2f}x",
            flush=True,
        )
        figures[name].update(
            fresh_replay_s=plain,
            fresh_replay_o_s=report,
            fresh_ratio=ratio,
            fresh_replay_o_forked_s=fork,
            fresh_replay_o_one_process_s=alone,
        )
    print(f"   load average {os.getloadavg()[0]:.2f} (1 min)")
    sizes = {p.name: p.stat().st_size for p in OUT.glob("replay-*/*.svg")}
    print(f"   largest SVG {max(sizes.values()) / 1e3:.0f} KB (target < 300 KB)")
    if os.environ.get("IMPPLAN_BENCH_PROFILE"):
        name, args = next(iter(replays.items()))
        profile = cProfile.Profile()
        profile.runcall(_cli, _with_output(args, name))
        pstats.Stats(profile).sort_stats("cumulative").print_stats(40)
    print("   " + repr({k: {n: round(v, 3) for n, v in f.items()} for k, f in figures.items()}))


if __name__ == "__main__":
    main()
