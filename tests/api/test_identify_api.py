"""``identify`` on logs: synthetic experiments written by the real writers, and
``impplan simulate identify`` logs with the paper's design and ground truth."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from impplan_cli.api.identify import IdentifyResult, identify
from impplan_cli.api.simulate import simulate
from impplan_cli.errors import ConfigError, InputError, SignalError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.naming import AXES
from tests.identify_synth import PAPER_D, Experiment, experiment, write_log
from tests.logbuilder import trajectory, write_walk_log

M = {"x": 30.0, "y": 30.0, "z": 30.0, "roll": 1.2, "pitch": 1.6}
D = {**PAPER_D, "roll": 4.0, "pitch": 6.0}
K = (800.0, 1000.0, 1200.0)
SMALL = {  # the paper's procedure, thinned out to keep the tests fast
    "identify": {
        "repetitions": 1,
        "free_s": 2.0,
        "ramp_s": 0.3,
        "hold_s": 0.3,
        "displacements": {"x": [0.01, 0.05], "y": [0.02, 0.035], "z": [0.05, 0.17]},
    }
}


def inside(ci: list[float] | tuple[float, float], value: float) -> bool:
    return ci[0] <= value <= ci[1]


def design(axes: tuple[str, ...], x0s: tuple[float, ...] = (0.02, 0.04)) -> list[Any]:
    return [(a, k, x0) for a in axes for k in K for x0 in x0s]


# Seeded spot checks: a 95 % interval misses the truth for one seed in twenty; that the
# intervals cover it as often as they should is tested in tests/core/test_identification.py.
@pytest.fixture(scope="module")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> tuple[Experiment, Path]:
    exp = experiment(design(("x",)), m=M, d=D, noise=3e-4, seed=7, fs=200.0, free_s=1.5)
    path = write_log(tmp_path_factory.mktemp("synth") / "ident.mcap", exp)
    return exp, path


def numbers(result: IdentifyResult) -> dict[str, Any]:
    """The numbers of the result, without where they came from."""
    out = {}
    for axis, entry in result.to_json()["axes"].items():
        out[axis] = {
            key: entry[key]
            for key in ("m", "m_ci95", "d_intrinsic", "d_intrinsic_ci95", "fit_percent")
        }
        out[axis]["linear"] = {
            key: entry["linear"][key] for key in ("m", "d_intrinsic", "fit_percent")
        }
        out[axis]["cv"] = entry["cv_fit_percent"]
        out[axis]["trials"] = [(t["k"], t["samples"], t["fit_percent"]) for t in entry["trials"]]
    return out


def assert_close(a: Any, b: Any, rel: float) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_close(a[key], b[key], rel)
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for u, v in zip(a, b, strict=True):
            assert_close(u, v, rel)
    elif isinstance(a, float):
        assert math.isclose(a, b, rel_tol=rel, abs_tol=1e-12), (a, b)
    else:
        assert a == b


def test_synthetic_log(synthetic: tuple[Experiment, Path]) -> None:
    _, path = synthetic
    result = identify([path])
    assert list(result.axes) == ["x"]
    assert result.skipped == {"y": "no trials", "z": "no trials"}
    js = result.to_json()
    x = js["axes"]["x"]
    for est in (x, x["linear"], x["output_error"]):
        assert est["m"] == pytest.approx(30.0, rel=0.02)
        assert est["d_intrinsic"] == pytest.approx(D["x"], rel=0.02)
        assert inside(est["m_ci95"], 30.0)
        assert inside(est["d_intrinsic_ci95"], D["x"])
    assert x["trials_used"] == 6
    assert x["trials_rejected"] == []
    assert x["m"] == x["output_error"]["m"]
    assert [row["k"] for row in x["by_k"]] == list(K)
    assert all(row["trials"] == 2 for row in x["by_k"])
    assert x["units"] == {
        "m": "kg",
        "d_intrinsic": "N s/m",
        "k": "N/m",
        "x": "m",
        "omega_n": "rad/s",
    }
    assert js["source"][0]["trials_from"] == "events"
    assert js["source"][0]["trials_found"] == 6
    assert "output" in js["method"]
    trial = x["trials"][0]
    assert trial["x0_nominal"] == 0.02
    assert trial["origin"] == "events"
    assert trial["log"] == str(path)


def test_trials_from_gains_and_from_a_table(
    synthetic: tuple[Experiment, Path], tmp_path: Path
) -> None:
    exp, _ = synthetic
    no_events = write_log(tmp_path / "gains.mcap", exp, events=False)
    by_gains = identify([no_events])
    assert by_gains.to_json()["source"][0]["trials_from"] == "gains"
    table = tmp_path / "trials.csv"
    lines = ["axis,start,end,k"]
    for tr in exp.trials:
        lines.append(f"{tr.axis},{tr.start_s - 0.1},{tr.end_s + 0.001},{tr.k}")
    table.write_text("\n".join(lines) + "\n")
    by_table = identify([no_events], trials_file=table)
    assert by_table.to_json()["source"][0]["trials_from"] == "table"
    ref = identify([synthetic[1]])
    assert_close(numbers(by_gains), numbers(ref), rel=1e-9)
    assert_close(numbers(by_table), numbers(ref), rel=1e-9)
    # With a table, a robot profile's events topic that this log lacks is only noted.
    profile = tmp_path / "robot.yaml"
    profile.write_text("events: {topic: /experiment/event}\ngains: {topic: /other/gains}\n")
    noted = identify([no_events], trials_file=table, profile=profile)
    assert_close(numbers(noted), numbers(ref), rel=1e-9)
    for topic in ("/experiment/event", "/other/gains"):
        assert any(f"names {topic}, which this log does not have" in w for w in noted.warnings)
    with pytest.raises(SignalError, match=r"topic not in log \(/other/gains\)"):
        identify([no_events], profile=profile)  # without the table they are needed


def test_several_logs_in_different_formats_give_the_same_result(
    synthetic: tuple[Experiment, Path], tmp_path: Path
) -> None:
    exp, whole = synthetic
    # Cut between trials, well before each trial's start event (outside its look-back).
    cuts = [0.0, exp.trials[2].start_s - 0.4, exp.trials[4].start_s - 0.4, exp.t[-1] + 1.0]
    formats = [LogFormat.ROS1, LogFormat.ROS2_SQLITE3, LogFormat.MCAP]
    parts = []
    for i, fmt in enumerate(formats):
        name = f"part{i}" + (".bag" if fmt is LogFormat.ROS1 else ".mcap" if i == 2 else "")
        parts.append(write_log(tmp_path / name, exp, fmt, window=(cuts[i], cuts[i + 1])))
    split = identify(parts)
    assert [s["trials_accepted"] for s in split.to_json()["source"]] == [2, 2, 2]
    assert_close(numbers(split), numbers(identify([whole])), rel=1e-9)


def test_rotational_axes(tmp_path: Path) -> None:
    exp = experiment(
        design(("roll", "pitch"), (0.05, 0.1)),
        m=M,
        d=D,
        noise=2e-4,
        seed=3,
        fs=200.0,
        free_s=1.5,
    )
    exp.gains[:, 3:6] = 300.0  # trial k of the rotational axes are what the events say
    path = write_log(tmp_path / "rot.mcap", exp)
    result = identify([path], axes=("roll", "pitch"))
    for axis in ("roll", "pitch"):
        entry = result.to_json()["axes"][axis]
        for est in (entry["linear"], entry["output_error"]):
            assert est["m"] == pytest.approx(M[axis], rel=0.02)
            assert est["d_intrinsic"] == pytest.approx(D[axis], rel=0.02)
            assert inside(est["m_ci95"], M[axis])
            assert inside(est["d_intrinsic_ci95"], D[axis])
        assert entry["units"]["m"] == "kg m^2"
        assert entry["units"]["d_intrinsic"] == "N m s/rad"


def test_no_trials_found_says_what_was_looked_for(tmp_path: Path) -> None:
    walk = write_walk_log(tmp_path / "walk.mcap", trajectory(200), LogFormat.MCAP)
    with pytest.raises(InputError, match="no trials found") as err:
        identify([walk])
    assert "trial_start/trial_end events" in str(err.value)
    assert "damping gain 0" in str(err.value)
    assert "--trials" in str(err.value)


def test_all_trials_rejected_says_why(synthetic: tuple[Experiment, Path], tmp_path: Path) -> None:
    exp, _ = synthetic
    table = tmp_path / "short.csv"
    rows = [f"x,{tr.release_s - 0.05},{tr.release_s + 0.2},{tr.k}" for tr in exp.trials]
    table.write_text("axis,start,end,k\n" + "\n".join(rows) + "\n")
    path = write_log(tmp_path / "x.mcap", exp, events=False, gains=False)
    with pytest.raises(InputError, match=r"all 6 trials rejected \(6 too short\)"):
        identify([path], trials_file=table)


def test_single_stiffness_needs_a_mass(tmp_path: Path) -> None:
    exp = experiment(
        [("x", 1000.0, 0.02), ("x", 1000.0, 0.04)], m=M, d=D, noise=2e-4, seed=4, fs=200.0
    )
    path = write_log(tmp_path / "one_k.mcap", exp)
    with pytest.raises(InputError, match="not separately identifiable on axis x"):
        identify([path])
    result = identify([path], mass=30.0)
    x = result.to_json()["axes"]["x"]
    assert x["m_fixed"] is True
    assert x["m"] == 30.0
    assert x["m_ci95"] == [30.0, 30.0]
    assert x["d_intrinsic"] == pytest.approx(D["x"], rel=0.02)
    assert inside(x["d_intrinsic_ci95"], D["x"])
    assert x["cv_fit_percent"] is None
    with pytest.raises(ConfigError, match="mass of axis x must be positive"):
        identify([path], mass={"x": -1.0})
    with pytest.raises(ConfigError, match="unknown axis"):
        identify([path], mass={"q": 1.0})


def test_gaps_reject_the_trials_they_touch(tmp_path: Path) -> None:
    exp = experiment(design(("x",)), m=M, d=D, noise=2e-4, seed=6, fs=200.0, free_s=1.5)
    for j in (1, 3):
        rel = exp.trials[j].release_s
        keep = (exp.t < rel + 0.5) | (exp.t > rel + 0.7)
        exp.t, exp.x, exp.xdot = exp.t[keep], exp.x[keep], exp.xdot[keep]
    path = write_log(tmp_path / "holes.mcap", exp)
    result = identify([path])
    x = result.to_json()["axes"]["x"]
    assert x["trials_used"] == 4
    assert [r["reason"] for r in x["trials_rejected"]] == ["gap in the data"] * 2
    assert [r["trial"] for r in x["trials_rejected"]] == ["1", "3"]


def test_nan_in_the_log_is_an_error_naming_where(tmp_path: Path) -> None:
    exp = experiment(design(("x",)), m=M, d=D, fs=200.0, free_s=1.5)
    exp.x[np.searchsorted(exp.t, exp.trials[1].release_s + 0.5), 0] = np.nan
    path = write_log(tmp_path / "nan.mcap", exp)
    with pytest.raises(SignalError, match=r"NaN or inf in the measured.pose signal.*at t ="):
        identify([path])


def test_a_table_naming_times_outside_the_log(
    synthetic: tuple[Experiment, Path], tmp_path: Path
) -> None:
    table = tmp_path / "late.csv"
    table.write_text("axis,start,end,k\nx,10,9000,800\n")
    with pytest.raises(ConfigError, match="names times outside the log"):
        identify([synthetic[1]], trials_file=table)


def test_no_logs() -> None:
    with pytest.raises(InputError, match="no logs"):
        identify([])


def test_one_path_and_axis_names(synthetic: tuple[Experiment, Path]) -> None:
    _, path = synthetic
    one = identify(str(path), axes="x")  # a path, not a list of its characters
    assert list(one.axes) == ["x"]
    assert one.to_json()["axes"] == identify([path], axes=["x"]).to_json()["axes"]
    for bad in (("X", "q"), "x,q", ()):
        with pytest.raises(ConfigError, match=r"unknown axis|no axes"):
            identify(path, axes=bad)


# -- logs of `impplan simulate identify` ---------------------------------------------------


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("sim")
    out = {}
    noisy = simulate("identify", root / "noisy.mcap", overrides=SMALL)
    out["noisy"] = noisy.path
    quiet = {**SMALL, "defaults": {"noise": {"enabled": False}}}
    out["quiet"] = simulate("identify", root / "quiet.mcap", overrides=quiet).path
    out["noisy_ros1"] = simulate(
        "identify", root / "noisy.bag", overrides=SMALL, fmt=LogFormat.ROS1
    ).path
    return out


def truth_of(path: Path) -> tuple[dict[str, float], dict[str, float]]:
    from impplan_cli.signals.load import load_tracking

    truth = load_tracking(path).truth
    assert truth is not None
    assert truth["scenario"] == "identify"
    m = dict(zip(AXES, truth["m"], strict=True))
    d = dict(zip(AXES, truth["d_intrinsic"], strict=True))
    return m, d


def test_simulated_with_sensor_noise(simulated: dict[str, Path]) -> None:
    m, d = truth_of(simulated["noisy"])
    assert d["x"] == PAPER_D["x"]
    result = identify([simulated["noisy"]])
    js = result.to_json()
    assert list(js["axes"]) == ["x", "y", "z"]
    for axis, entry in js["axes"].items():
        assert entry["trials_used"] == 6
        for est in (entry["linear"], entry["output_error"]):
            assert est["m"] == pytest.approx(m[axis], rel=0.02)
            assert est["d_intrinsic"] == pytest.approx(d[axis], rel=0.02)
            assert inside(est["m_ci95"], m[axis]), (axis, est)
            assert inside(est["d_intrinsic_ci95"], d[axis]), (axis, est)


def test_simulated_without_noise_is_exact(simulated: dict[str, Path]) -> None:
    m, d = truth_of(simulated["quiet"])
    result = identify([simulated["quiet"]])
    for axis, res in result.axes.items():
        for est in (res.fit.linear, res.fit.output_error):
            assert est.m == pytest.approx(m[axis], rel=1e-6)
            assert est.d_intrinsic == pytest.approx(d[axis], rel=1e-6)


def test_simulated_in_several_formats(simulated: dict[str, Path]) -> None:
    mcap = identify([simulated["noisy"]])
    ros1 = identify([simulated["noisy_ros1"]])
    assert_close(numbers(ros1), numbers(mcap), rel=1e-9)
    both = identify([simulated["noisy"], simulated["noisy_ros1"]])
    for axis in mcap.axes:
        one, two = mcap.axes[axis].best, both.axes[axis].best
        assert two.m == pytest.approx(one.m, rel=1e-9)  # the same data twice: the same fit
        assert two.d_intrinsic == pytest.approx(one.d_intrinsic, rel=1e-9)
        assert len(both.axes[axis].fit.trials) == 2 * len(mcap.axes[axis].fit.trials)


def test_correlated_residuals_are_warned_about(tmp_path: Path) -> None:
    """AR(1) position noise (rho 0.9): the residuals' lag-1 autocorrelation shows it and the
    intervals are warned about; white noise of the same size gives no warning."""
    rng = np.random.default_rng(3)
    white = experiment(design(("x",)), m=M, d=D, noise=0.0, fs=200.0, free_s=1.5)
    correlated = experiment(design(("x",)), m=M, d=D, noise=0.0, fs=200.0, free_s=1.5)
    e = rng.normal(scale=3e-4, size=len(white.t))
    ar = np.empty_like(e)
    ar[0] = e[0]
    for i in range(1, len(e)):
        ar[i] = 0.9 * ar[i - 1] + np.sqrt(1 - 0.81) * e[i]
    white.x[:, 0] += e
    correlated.x[:, 0] += ar
    plain = identify(write_log(tmp_path / "white.mcap", white), axes="x")
    assert abs(plain.axes["x"].residual_lag1) < 0.2
    assert plain.warnings == []
    result = identify(write_log(tmp_path / "ar.mcap", correlated), axes="x")
    rho = result.axes["x"].residual_lag1
    assert rho > 0.75
    assert len(result.warnings) == 1
    assert "residuals on x are correlated" in result.warnings[0]
    assert result.to_json()["warnings"] == result.warnings
    assert result.to_json()["axes"]["x"]["residual_lag1"] == rho


def test_identification_loads_no_compiled_loops() -> None:
    """The identify API and the estimators, on every kind of trial (irregular sampling,
    trials of 4 samples, controller damping, a fixed mass, cross-validation and prediction),
    run without numba: importing it and loading a first compiled loop would cost ~0.9 s."""
    import subprocess
    import sys

    code = """
import sys
import numpy as np
from impplan_cli.api.identify import identify
from impplan_cli.core.dynamics.free_response import response
from impplan_cli.core.identification.fit import TrialData, identify_axis, predict

identify(['sample_logs/identify.mcap'])
rng = np.random.default_rng(0)
trials = []
for k in (800.0, 1000.0, 1200.0):
    for n, d_c in ((4, 0.0), (300, 40.0), (500, 0.0)):
        t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, n - 1) / 400)])
        x = response(30.0, 50.0 + d_c, k, t, x0=0.02) + rng.normal(scale=1e-4, size=n)
        trials.append(TrialData(t, x, k, d_c))
free = identify_axis(trials)
fixed = identify_axis(trials, mass=30.0)
predict(trials, m=free.output_error.m, d_intrinsic=free.output_error.d_intrinsic)
assert abs(free.output_error.d_intrinsic - 50.0) < 2.0, free.output_error.d_intrinsic
assert free.output_error.cv is not None and fixed.linear.cv is not None
print('LOADED:' + ','.join(m for m in ('numba', 'llvmlite', 'scipy') if m in sys.modules))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "LOADED:"
