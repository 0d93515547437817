"""Identification speed and accuracy on the paper's full design (Sec. V-A).

Input: ``impplan simulate identify`` as it ships, the paper's procedure: 3 translational
axes x 3 stiffness values (800, 1000, 1200 N/m) x 4 displacements x 3 repetitions = 108
trials, each a 3 s free response at 400 Hz after a 0.5 s ramp and a 0.5 s hold, with the
default sensor noise (0.5 mm) and the paper's d_intrinsic as ground truth: 864 k messages,
written as the MCAP file it writes by default (zstd, about 38 MB) and as a ROS 1 bag
(uncompressed, about 230 MB, what a new user who asks for ``.bag`` gets).
``IMPPLAN_BENCH_SCALE`` scales the number of repetitions.

Figures, per log (the best of several runs each; the machine is shared, so CPU time, which
does not count waiting for a core, is given beside wall time):

- ``impplan identify LOG --json`` as a process, interpreter start and imports included, the
  log in the page cache (target: at most 2 s on the MCAP log); it imports neither numba nor
  scipy;
- ``impplan errors LOG --json`` as a process on the same log, and the ratio (target: at
  most 2x on the bag);
- ``identify()`` in this process, split into reading the log, finding the trials, and
  everything after it (both estimators and the cross-validation);
- per axis, the linear estimator vs the output-error refinement on the same trials
  (target: linear at least 20x faster), each the best of at least 1 s of calls made in
  turn, and both estimates against the truth. This part
  runs in a child process with BLAS on one thread: BLAS's idle worker threads spin for a
  while after each call, which would count as CPU time of work not done.
"""

from __future__ import annotations

import functools
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path


def best(func: Callable[[], object], runs: int = 3, *, for_s: float = 0.0) -> tuple[float, float]:
    """Best wall time and best CPU time of ``runs`` calls, or of as many as take ``for_s``, s."""
    wall: list[float] = []
    cpu: list[float] = []
    end = time.perf_counter() + for_s
    while len(wall) < runs or time.perf_counter() < end:
        start, start_cpu = time.perf_counter(), time.process_time()
        func()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return min(wall), min(cpu)


def best_pair(
    f: Callable[[], object], g: Callable[[], object], *, runs: int = 5, for_s: float = 1.0
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Best (wall, CPU) of ``f`` and of ``g``, called in turn so that both see the machine
    alike (its speed drifts over seconds): ``runs`` pairs, or as many as take ``for_s``, s."""
    times: list[list[tuple[float, float]]] = [[], []]
    end = time.perf_counter() + for_s
    while len(times[0]) < runs or time.perf_counter() < end:
        for out, func in zip(times, (f, g), strict=True):
            start, start_cpu = time.perf_counter(), time.process_time()
            func()
            out.append((time.perf_counter() - start, time.process_time() - start_cpu))
    (fw, fc), (gw, gc) = (tuple(map(min, zip(*t, strict=True))) for t in times)
    return (fw, fc), (gw, gc)


def run_process(cmd: Sequence[str], runs: int = 3) -> tuple[float, float]:
    """Best wall time and best CPU time (user + system, from the children's rusage) of
    ``runs`` runs of ``cmd``, s."""
    wall: list[float] = []
    cpu: list[float] = []
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        wall.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return min(wall), min(cpu)


def main() -> None:
    """Simulate the design, then time and check the identification."""
    from impplan_cli.api.simulate import simulate

    scale = float(os.environ.get("IMPPLAN_BENCH_SCALE", "1.0"))
    reps = max(1, round(3 * scale))
    overrides = {"identify": {"repetitions": reps}}
    with tempfile.TemporaryDirectory(prefix="impplan-bench-") as tmp:
        logs = {"MCAP": Path(tmp) / "identify.mcap", "ROS 1 bag": Path(tmp) / "identify.bag"}
        for log in logs.values():
            sim = simulate("identify", log, overrides=overrides)
        sizes = ", ".join(f"{name} {log.stat().st_size / 1e6:.0f} MB" for name, log in logs.items())
        print(
            f"   design: 3 axes x 3 k x 4 x0 x {reps} reps = {len(sim.truth['trials'])} trials; "
            f"log {sim.samples} samples, {sum(sim.messages.values())} messages: {sizes}"
        )
        met = []
        for name, log in logs.items():
            met.append(time_log(name, log))
        truth = Path(tmp) / "truth.json"
        truth.write_text(json.dumps(sim.truth))
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
        child = [sys.executable, "-m", "benchmarks.bench_identify", str(logs["MCAP"]), str(truth)]
        subprocess.run(child, check=True, env=env)
        (cli_wall, cli_cpu), _ = met[0]
        _, (ratio_wall, ratio_cpu) = met[1]
        print(
            f"   MCAP end to end at most 2 s: {'met' if cli_wall <= 2.0 else 'NOT met'} "
            f"(wall), {'met' if cli_cpu <= 2.0 else 'NOT met'} (CPU); bag at most 2x errors: "
            f"{'met' if ratio_wall <= 2.0 else 'NOT met'} (wall), "
            f"{'met' if ratio_cpu <= 2.0 else 'NOT met'} (CPU)"
        )


def time_log(name: str, log: Path) -> tuple[tuple[float, float], tuple[float, float]]:
    """Time ``identify`` and ``errors`` on ``log``; returns the process's (wall, CPU) s and
    the ratios to ``errors`` (wall, CPU)."""
    from impplan_cli.api.identify.run import _detect, _fit_all, identify
    from impplan_cli.signals.load import load_tracking

    identify_cmd = [sys.executable, "-m", "impplan_cli", "identify", str(log), "--json"]
    errors_cmd = [sys.executable, "-m", "impplan_cli", "errors", str(log), "--json"]
    subprocess.run(identify_cmd, check=True, capture_output=True)  # the pages, the bytecode
    t_cli, c_cli = run_process(identify_cmd)
    t_err, c_err = run_process(errors_cmd)
    print(
        f"   {name}: impplan identify LOG --json {t_cli:.3f} s wall, {c_cli:.3f} s CPU; "
        f"impplan errors LOG --json {t_err:.3f} s wall, {c_err:.3f} s CPU; identify / errors "
        f"{t_cli / t_err:.2f}x wall, {c_cli / c_err:.2f}x CPU"
    )
    t_all, c_all = best(lambda: identify([log]))
    t_read, c_read = best(lambda: load_tracking(log, extras=("gains", "events")))
    data = load_tracking(log, extras=("gains", "events"))
    axes = ("x", "y", "z")
    t_find, c_find = best(lambda: _detect(data, 0, axes, None, None))
    found = _detect(data, 0, axes, None, None)
    t_fit, c_fit = best(lambda: _fit_all([found], axes, {}, [data.source]))
    print(
        f"      identify() in process {t_all:.3f} s wall ({c_all:.3f} s CPU): reading the log "
        f"{t_read:.3f} s ({c_read:.3f}), finding the trials {t_find:.3f} s ({c_find:.3f}), both "
        f"estimators and the cross-validation {t_fit:.3f} s ({c_fit:.3f})"
    )
    return (t_cli, c_cli), (t_cli / t_err, c_cli / c_err)


def compare_estimators(log: Path, truth_file: Path) -> None:
    """Per axis: the two estimators on the same trials, timed, and against the truth."""
    from impplan_cli.api.identify import identify
    from impplan_cli.core.identification.estimators import TrialSet
    from impplan_cli.core.identification.fit import fit_linear, fit_output_error

    result = identify([log])
    truth = json.loads(truth_file.read_text())
    truth_m = dict(zip(truth["axes"], truth["m"], strict=True))
    truth_d = dict(zip(truth["axes"], truth["d_intrinsic"], strict=True))
    ratios = []
    for axis, res in result.axes.items():
        trials = list(res.fit.trials)
        lin = fit_linear(trials)
        # Best of at least 1 s of calls (as timeit does: a 1 ms call is at the mercy of this
        # machine's neighbours in any handful of runs), the two estimators in turn.
        (t_lin, c_lin), (t_oe, c_oe) = best_pair(
            functools.partial(fit_linear, trials),
            functools.partial(fit_output_error, trials, start=lin),
        )
        t_prob, _ = best(functools.partial(TrialSet, trials), runs=5)
        ratios.append(t_oe / t_lin)
        n = sum(len(tr.t) for tr in trials)
        print(
            f"   {axis}: {len(trials)} trials, {n} samples; linear {t_lin * 1e3:.1f} ms "
            f"({c_lin * 1e3:.1f} ms CPU), output error {t_oe * 1e3:.1f} ms "
            f"({c_oe * 1e3:.1f} ms CPU, {res.best.nfev} evaluations): {t_oe / t_lin:.1f}x "
            f"(target >= 20x); laying out the trials {t_prob * 1e3:.2f} ms (in both)"
        )
        for est in (res.fit.linear, res.best):
            m_err = 100 * (est.m / truth_m[axis] - 1)
            d_err = 100 * (est.d_intrinsic / truth_d[axis] - 1)
            m_in = est.m_ci95[0] <= truth_m[axis] <= est.m_ci95[1]
            d_in = est.d_intrinsic_ci95[0] <= truth_d[axis] <= est.d_intrinsic_ci95[1]
            print(
                f"      {est.method:12s} m = {est.m:.4f} kg ({m_err:+.3f} %, truth in CI: "
                f"{m_in}), d_intrinsic = {est.d_intrinsic:.4f} N s/m ({d_err:+.3f} %, "
                f"truth {truth_d[axis]:g}, in CI: {d_in}), fit {est.fit_percent:.2f} %, "
                f"CV fit {est.cv.fit_percent if est.cv else float('nan'):.2f} %"
            )
    x_trials = list(result.axes["x"].fit.trials)
    t_plain, c_plain, m_plain, d_plain = _plain_output_error(x_trials)
    print(
        f"   for scale, x by the textbook output error (m, d and every trial's x0, xdot0 as "
        f"unknowns, finite-difference Jacobian, scipy trf): {t_plain * 1e3:.0f} ms "
        f"({c_plain * 1e3:.0f} ms CPU), m = {m_plain:.4f}, d_intrinsic = {d_plain:.4f}"
    )
    print(
        f"   linear vs output error: {min(ratios):.1f}x .. {max(ratios):.1f}x faster "
        f"(target >= 20x: {'met' if min(ratios) >= 20 else 'NOT met'})"
    )


def _plain_output_error(trials: Sequence[object]) -> tuple[float, float, float, float]:
    """The same fit without variable projection or analytic Jacobian, for comparison."""
    import numpy as np
    from scipy import optimize

    from impplan_cli.core.dynamics.free_response import basis
    from impplan_cli.core.identification.fit import fit_linear

    lin = fit_linear(trials)  # type: ignore[arg-type]
    ts = [np.asarray(tr.t) for tr in trials]  # type: ignore[attr-defined]
    xs = [np.asarray(tr.x) for tr in trials]  # type: ignore[attr-defined]
    ks = [float(tr.k) for tr in trials]  # type: ignore[attr-defined]
    n = len(trials)

    def residual(theta: np.ndarray) -> np.ndarray:
        m, d = theta[0], theta[1]
        out = []
        for j in range(n):
            h0, h1 = basis(m, d, ks[j], ts[j])
            out.append(xs[j] - theta[2 + j] * h0 - theta[2 + n + j] * h1)
        return np.concatenate(out)

    theta0 = np.concatenate([[lin.m, lin.d_intrinsic], lin.x0, lin.xdot0])
    start, start_cpu = time.perf_counter(), time.process_time()
    sol = optimize.least_squares(residual, theta0, method="trf", x_scale="jac")
    wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    return wall, cpu, float(sol.x[0]), float(sol.x[1])


if __name__ == "__main__":
    if len(sys.argv) == 3:
        from impplan_cli.memory import prefer_base_pages

        prefer_base_pages()  # as the parent and the command line do (malloc's are per process)
        compare_estimators(Path(sys.argv[1]), Path(sys.argv[2]))
    else:
        main()
