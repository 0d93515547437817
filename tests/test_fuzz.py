"""Fuzzing: any input gives exit 0, 1 or 2, never an internal error, never a partial output,
never a changed input.

Valid inputs of every kind (errors and identification JSON, schedules as JSON and CSV, bounds,
limits, profiles, trials tables, check files, MCAP and ROS 1 logs) are mutated by hypothesis
(bytes flipped, inserted, deleted, the file cut short, nesting and numbers blown up), then read
by their readers and commands; the numeric options of ``plan`` and ``errors`` get any float.
A reader may return or raise :class:`impplan_cli.errors.ImpplanError` (exit 2 at the command
line), nothing else.

``make test`` runs a short, derandomized run (profile ``ci``: a fixed seed, bounded in time);
``make fuzz`` a long one (``IMPPLAN_FUZZ=long``: many more examples, new seeds each run).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from impplan_cli.errors import ImpplanError
from impplan_cli.naming import AXES
from tests.clirun import run_cli

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_logs"

settings.register_profile(
    "ci",
    max_examples=20,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
settings.register_profile(
    "long",
    max_examples=int(os.environ.get("IMPPLAN_FUZZ_EXAMPLES", "400")),
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
PROFILE = "long" if os.environ.get("IMPPLAN_FUZZ") == "long" else "ci"
fuzz = settings.get_profile(PROFILE)

SIX = "0.02,0.02,0.01,0.02,0.01,0.02"
CONSTANT_PLAN = [
    "--x0-max",
    SIX,
    "--xdot0-max",
    "0.2,0.1,0.1,0.4,0.1,0.1",
    "--inertia",
    "30,30,30,0.6,1.6,1.8",
    "--b",
    "0.04,0.04,0.04,0.5,0.5,0.5",
]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# -- mutations ----------------------------------------------------------------------------


@st.composite
def mutated(draw: st.DrawFn, seed: bytes) -> bytes:
    """``seed`` with a few byte edits, a cut, or a blown-up piece."""
    data = bytearray(seed)
    kind = draw(st.sampled_from(["flip", "insert", "delete", "cut", "nest", "number", "repeat"]))
    at = draw(st.integers(0, max(len(data) - 1, 0)))
    if kind == "flip" and data:
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] = draw(st.integers(0, 255))
    elif kind == "insert":
        data[at:at] = draw(st.binary(min_size=1, max_size=16))
    elif kind == "delete":
        del data[at : at + draw(st.integers(1, 64))]
    elif kind == "cut":
        data = data[:at]
    elif kind == "nest":
        depth = draw(st.sampled_from([100, 5000, 60000]))
        data[at:at] = b"[" * depth
    elif kind == "number":
        data[at:at] = draw(
            st.sampled_from([b"1" * 5001, b"1e999", b"-0", b"nan", b"NaN", b"1e-320", b"-1e308"])
        )
    else:
        piece = bytes(data[at : at + 32]) or b"x"
        data[at:at] = piece * draw(st.integers(2, 200))
    return bytes(data)


def _only_impplan_errors(read: Callable[[Path], Any], path: Path) -> None:
    """``read(path)`` returns, or raises an ImpplanError: never anything else."""
    before = _digest(path)
    with contextlib.suppress(ImpplanError):
        read(path)
    assert _digest(path) == before, "an input was modified"


# -- seed inputs ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One valid input of each kind, written by the tool itself where it writes them."""
    from impplan_cli.api.plan import plan
    from impplan_cli.files.schedule_write import write_schedule

    work = tmp_path_factory.mktemp("seeds")
    result = plan(
        x0_max=[0.02, 0.02, 0.01, 0.02, 0.01, 0.02],
        xdot0_max=[0.2, 0.1, 0.1, 0.4, 0.1, 0.1],
        inertia=[30, 30, 30, 0.6, 1.6, 1.8],
        b=[0.04, 0.04, 0.04, 0.5, 0.5, 0.5],
        duration=0.02,
    )
    out = {
        "schedule.json": write_schedule(result.schedule, work / "schedule.json"),
        "schedule.csv": write_schedule(result.schedule, work / "schedule.csv"),
        "schedule.npz": write_schedule(result.schedule, work / "schedule.npz"),
    }
    texts = {
        "errors.json": json.dumps(
            {
                "x0_max": dict.fromkeys(AXES, 0.02),
                "xdot0_max": dict.fromkeys(AXES, 0.2),
                "log": "walk.mcap",
                "warnings": [],
            }
        ),
        "identified.json": json.dumps(
            {"axes": {"x": {"m": 30.0, "d_intrinsic": 50.0}}, "source": [{"log": "i.mcap"}]}
        ),
        "bounds.yaml": "- {t: 0.0, b: [0.04, 0.04, 0.04, 0.5, 0.5, 0.5]}\n"
        "- {t: 0.01, b: [0.05, 0.05, 0.05, 0.5, 0.5, 0.5]}\n",
        "limits.yaml": "l_d: [230, 230, 230, 20, 20, 20]\n",
        "profile.yaml": "measured:\n  pose: /odom\nreference:\n  pose: /base_ref/pose\n"
        "time: header\n",
        "trials.csv": "axis,start,end,k,trial\nx,0.4,2.0,800,a\nx,2.4,4.0,1000,b\n",
        "check.json": json.dumps(
            {
                "chain": {"errors": {"log": "walk.mcap", "percentile": 99.0, "start": 0.5}},
                "tolerance": {"rel": 1e-3},
                "expected": {"errors.x0_max.x": 0.01},
            }
        ),
    }
    for name, text in texts.items():
        path = work / name
        path.write_text(text)
        out[name] = path
    return out


def _readers() -> dict[str, Callable[[Path], Any]]:
    from impplan_cli.api.check import load_check
    from impplan_cli.files.plan_inputs import (
        load_bounds,
        load_errors_file,
        load_identified,
        load_limits,
    )
    from impplan_cli.files.schedule_read import read_schedule
    from impplan_cli.files.trials_table import read_trials_table
    from impplan_cli.signals.profile import load_profile

    return {
        "schedule.json": read_schedule,
        "schedule.csv": read_schedule,
        "schedule.npz": read_schedule,
        "errors.json": load_errors_file,
        "identified.json": load_identified,
        "bounds.yaml": load_bounds,
        "limits.yaml": load_limits,
        "profile.yaml": load_profile,
        "trials.csv": read_trials_table,
        "check.json": load_check,
    }


KINDS = sorted(_readers())


@pytest.mark.parametrize("kind", KINDS)
def test_seed_inputs_are_read(seeds: dict[str, Path], kind: str) -> None:
    """The seeds themselves are valid (a mutation is then what breaks them)."""
    _readers()[kind](seeds[kind])


@pytest.mark.parametrize("kind", KINDS)
def test_mutated_input_files(seeds: dict[str, Path], tmp_path: Path, kind: str) -> None:
    read = _readers()[kind]
    seed = seeds[kind].read_bytes()

    @fuzz
    @given(data=mutated(seed))
    def run(data: bytes) -> None:
        path = tmp_path / kind
        path.write_bytes(data)
        _only_impplan_errors(read, path)

    run()


# -- logs -----------------------------------------------------------------------------------


LOGS = ["walk-rough.mcap", "walk-rough.bag"]


@pytest.mark.slow
@pytest.mark.parametrize("name", LOGS)
def test_mutated_logs(tmp_path: Path, name: str) -> None:
    from impplan_cli.api.inspect import inspect_log

    seed = (SAMPLES / name).read_bytes()

    @fuzz
    @given(data=mutated(seed))
    def run(data: bytes) -> None:
        path = tmp_path / name
        path.write_bytes(data)
        _only_impplan_errors(inspect_log, path)

    run()


# -- numeric options and outputs ----------------------------------------------------------------


FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, 1e9, 1e6, 0.0025, 5e-324]),
)


def _no_partial_outputs(work: Path, wanted: list[Path], code: int) -> None:
    """Exit 0: every output there; otherwise none; never a temporary one left behind."""
    left = sorted(p.name for p in work.iterdir())
    if code == 0:
        assert all(p.exists() for p in wanted), left
    else:
        assert not any(p.exists() for p in wanted), left
    assert not [n for n in left if n.endswith(".tmp")], left


def test_plan_numeric_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    @fuzz
    @given(
        option=st.sampled_from(["--ts", "--duration", "--zeta", "--margin"]),
        value=FLOATS,
    )
    def run(option: str, value: float) -> None:
        work = tmp_path / "out"
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir()
        outputs = [work / "s.json", work / "params.yaml"]
        args = ["plan", *CONSTANT_PLAN, option, repr(value), "-o", str(outputs[0])]
        if option != "--duration":
            args += ["--duration", "0.01"]
        code, _, err = run_cli([*args, "--ros-params", str(outputs[1])], capsys)
        assert code in (0, 1, 2), err
        _no_partial_outputs(work, outputs, code)

    run()


def test_errors_numeric_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "walk.mcap"
    shutil.copyfile(SAMPLES / "walk-rough.mcap", log)
    before = _digest(log)

    @fuzz
    @given(option=st.sampled_from(["--start", "--end", "--percentile"]), value=FLOATS)
    def run(option: str, value: float) -> None:
        out = tmp_path / "e.json"
        out.unlink(missing_ok=True)
        code, _, err = run_cli(["errors", str(log), option, repr(value), "-o", str(out)], capsys)
        assert code in (0, 1, 2), err
        assert out.exists() == (code == 0)

    run()
    assert _digest(log) == before
