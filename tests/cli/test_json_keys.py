"""docs/json.md documents every key of every command's JSON output, and no key that is gone.

Each command runs once on the sample logs (or small simulated ones); its JSON is flattened
into dotted paths as docs/json.md writes them: a mapping keyed by axis names becomes
``<axis>``, the open-ended mappings named in :data:`NAMED` (topics, signals, compare runs,
limit names) ``<name>``, and list elements ``[]``. A list of numbers or strings is one key.
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from impplan_cli.logs.formats import LogFormat
from impplan_cli.naming import AXES
from tests.clirun import run_cli
from tests.logbuilder import trajectory, write_walk_log

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs"
DOC = ROOT / "docs" / "json.md"

SECTIONS = {
    "impplan inspect": "inspect",
    "impplan errors": "errors",
    "impplan errors, several logs": "errors-many",
    "impplan identify": "identify",
    "impplan plan": "plan",
    "Schedule file": "schedule",
    "impplan replay": "replay",
    "impplan replay, several logs": "replay-many",
    "impplan simulate": "simulate",
    "impplan check": "check",
}
"""Heading of each section of docs/json.md -> the output its table documents."""

SIGNAL_LITERALS = frozenset({"time", "frame", "clock"})
"""The keys of a ``signals`` mapping that are not signal names."""

NAMED: dict[str, dict[str, frozenset[str]]] = {
    "inspect": {
        "signals": frozenset(),
        "detected_profile": frozenset(),
        "ambiguous": frozenset(),
        "tf_frames": frozenset(),
        "needs_transform": frozenset(),
        "fields": frozenset(),
    },
    "errors": {"signals": SIGNAL_LITERALS},
    "errors-many": {"signals": SIGNAL_LITERALS, "logs[].signals": SIGNAL_LITERALS},
    "identify": {
        "source[].signals": SIGNAL_LITERALS,
        "source[].protocols": frozenset(),
        "axes.<axis>.protocols": frozenset(),
    },
    "plan": {"axes.<axis>.limits": frozenset()},
    "schedule": {},
    "replay": {"compare": frozenset(), "inputs.signals": SIGNAL_LITERALS},
    "replay-many": {"logs[].compare": frozenset(), "logs[].inputs.signals": SIGNAL_LITERALS},
    "simulate": {"messages": frozenset()},
    "check": {},
}
"""Per output, the mappings whose keys are names (written ``<name>``), with the keys of each
that stay as they are."""

BORROWED = {"schedule": ("inputs", "plan")}
"""The schedule file's ``inputs`` are the plan's: its rows are in the plan's table."""

NESTED = {"errors-many": ("logs[]", "errors"), "replay-many": ("logs[]", "replay")}
"""Outputs that hold another's whole output per log: its rows, under ``logs[].``."""

SPLIT = re.compile(r"(?<!\\)\|")

SCALE = ["0.04", "0.04", "0.04", "0.5236", "0.5236", "0.5236"]
Outputs = dict[str, list[dict[str, Any]]]


def flatten(value: Any, named: Mapping[str, frozenset[str]], path: str = "") -> Iterator[str]:
    """The dotted paths of the leaves of ``value`` (an empty mapping or list is a leaf)."""
    if isinstance(value, dict) and value:
        literal = named.get(path)
        by_axis = literal is None and set(value) <= set(AXES)
        for key, item in value.items():
            if literal is not None and key not in literal:
                part = "<name>"
            elif by_axis:
                part = "<axis>"
            else:
                part = key
            yield from flatten(item, named, f"{path}.{part}" if path else part)
    elif isinstance(value, list) and any(isinstance(item, dict) for item in value):
        for item in value:
            yield from flatten(item, named, path + "[]")
    else:
        yield path


def within(path: str, container: str) -> bool:
    """``path`` is ``container`` or lies inside it."""
    return path == container or path.startswith((container + ".", container + "[]"))


def documented() -> dict[str, dict[str, bool]]:
    """Per output, its documented paths and whether each is marked ``(optional)``."""
    out: dict[str, dict[str, bool]] = {name: {} for name in SECTIONS.values()}
    section: str | None = None
    for line in DOC.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            section = SECTIONS.get(line.lstrip("#").strip())
            continue
        cells = [c.strip() for c in SPLIT.split(line.strip())]
        if section is None or len(cells) < 5 or not cells[1].startswith("`"):
            continue
        key = cells[1].strip("`")
        assert key not in out[section], f"{key} is documented twice under {section}"
        out[section][key] = "(optional)" in cells[2]
    return out


def _json(
    args: list[str], capsys: pytest.CaptureFixture[str], codes: tuple[int, ...] = (0,)
) -> Any:
    """The JSON ``impplan ARGS`` prints, after checking its exit code is one of ``codes``."""
    code, out, err = run_cli(args, capsys)
    assert code in codes, f"impplan {' '.join(args)}: exit {code}\n{err}"
    return json.loads(out)


def produce(work: Path, capsys: pytest.CaptureFixture[str]) -> Outputs:
    """Every output once: the sample logs, and what they leave out (rejected trials, a bounds
    table, ROS parameters, the scenarios' own ground truth, moved figures)."""
    walk, push = str(SAMPLES / "walk-rough.mcap"), str(SAMPLES / "push-ros2-mcap")
    ident = str(SAMPLES / "identify.mcap")
    errors_file, identified, schedule = work / "E.json", work / "I.json", work / "s.json"
    out: Outputs = {name: [] for name in SECTIONS.values()}

    out["inspect"].append(_json(["inspect", walk, "--json"], capsys))
    out["errors"].append(_json(["errors", walk, "--json", "-o", str(errors_file)], capsys))
    cut = work / "walk-cut.mcap"  # a log cut short: what was recovered of it
    data = (SAMPLES / "walk-rough.mcap").read_bytes()
    cut.write_bytes(data[: len(data) * 7 // 10])
    out["inspect"].append(_json(["inspect", str(cut), "--json"], capsys))
    out["errors"].append(_json(["errors", str(cut), "--json"], capsys))
    bad = work / "bad.bag"
    bad.write_text("not a bag\n")
    crawl, cache = str(SAMPLES / "crawl.bag"), str(work / "cache")
    many = [walk, crawl, str(bad), "--jobs", "1", "--keep-going", "--cache", cache, "--json"]
    out["errors-many"].append(_json(["errors", *many], capsys))
    gappy = work / "gappy"  # a folder, a log with a gap, no cache
    gappy.mkdir()
    traj = trajectory(300, seed=1)
    keep = np.r_[0:100, 150:300]
    holed = type(traj)(*(getattr(traj, f.name)[keep] for f in dataclasses.fields(traj)))
    write_walk_log(gappy / "holed.mcap", holed, LogFormat.MCAP)
    out["errors-many"].append(_json(["errors", str(gappy), "--jobs", "1", "--json"], capsys))

    out["identify"].append(_json(["identify", ident, "--json", "-o", str(identified)], capsys))
    table = work / "trials.csv"  # the x trials of identify.mcap, and one too short to use
    table.write_text(
        "axis,start,end,k,trial\nx,0.4,2.0,800,a\nx,2.4,4.0,1000,b\nx,4.4,6.0,1200,c\n"
        "x,6.0,6.2,1000,d\n"
    )
    out["identify"].append(
        _json(["identify", ident, "--axes", "x,roll", "--trials", str(table), "--json"], capsys)
    )

    plan_a = [
        "plan",
        "--errors",
        str(errors_file),
        "--identified",
        str(identified),
        "--inertia-log",
        push,
        "--b",
        ",".join(SCALE),
        "-o",
        str(schedule),
        "--json",
    ]
    out["plan"].append(_json(plan_a, capsys))
    out["schedule"].append(json.loads(schedule.read_text()))
    bounds = work / "bounds.yaml"  # its second row starts after the schedule's end
    bounds.write_text(
        f"- {{t: 0.0, b: [{', '.join(SCALE)}]}}\n- {{t: 5.0, b: [1, 1, 1, 1, 1, 1]}}\n"
    )
    plan_b = [
        "plan",
        "--x0-max",
        "0.02,0.02,0.01,0.02,0.01,0.02",
        "--xdot0-max",
        "0.2,0.1,0.1,0.4,0.1,0.1",
        "--inertia",
        "30,30,30,0.6,1.6,1.8",
        "--bounds",
        str(bounds),
        "--duration",
        "0.0101",
        "--mdot",
        "0",
        "--ros-params",
        str(work / "params.yaml"),
        "-o",
        str(work / "s_b.json"),
        "--json",
    ]
    out["plan"].append(_json(plan_b, capsys))
    out["schedule"].append(json.loads((work / "s_b.json").read_text()))
    from tests.core.coupled.example import base_inertia

    matrix = work / "lam.yaml"  # the coupled inertia: one design, then a bounds table
    matrix.write_text(json.dumps(base_inertia().tolist()))
    box = [
        "--x0-max",
        "0.02,0.016,0.006,0.019,0.01,0.03",
        "--xdot0-max",
        "0.17,0.12,0.06,0.4,0.2,0.2",
    ]
    coupled = ["plan", *box, "--inertia-matrix", str(matrix), "--json"]
    coupled_schedule = work / "s_coupled.json"
    plan_e = [*coupled, "--b", ",".join(SCALE), "-o", str(coupled_schedule)]
    out["plan"].append(_json(plan_e, capsys))
    out["schedule"].append(json.loads(coupled_schedule.read_text()))
    plan_d = [
        *coupled,
        "--bounds",
        str(bounds),
        "--duration",
        "0.0101",
        "-o",
        str(work / "s_d.json"),
    ]
    out["plan"].append(_json(plan_d, capsys))
    replay_d = ["replay", push, "--schedule", str(coupled_schedule)]
    out["replay"].append(_json([*replay_d, "--json"], capsys, codes=(0, 1)))
    out["schedule"].append(json.loads((work / "s_d.json").read_text()))

    replay = [
        "replay",
        push,
        "--schedule",
        str(schedule),
        "--compare",
        "low",
        "--contact",
        "z,-0.02,20000",
        "--json",
    ]
    out["replay"].append(_json(replay, capsys, codes=(0, 1)))
    replays = [push, str(SAMPLES / "walk-rough.mcap"), str(bad), "--schedule", str(schedule)]
    replays += ["--jobs", "1", "--keep-going", "--cache", cache, "--json"]
    out["replay-many"].append(_json(["replay", *replays], capsys, codes=(0, 1)))
    # b below x0_max on x: infeasible spans; z breaks b in the obstacle: a contact hint.
    tight = work / "s_c.json"
    plan_c = [*plan_a[: plan_a.index("--b")], "--b", ",".join(["0.02", *SCALE[1:]])]
    _json([*plan_c, "-o", str(tight), "--json"], capsys)
    replay_c = ["replay", push, "--schedule", str(tight), "--compare", "high", "--json"]
    out["replay"].append(_json(replay_c, capsys, codes=(1,)))

    config = work / "scenario.yaml"  # a push log short enough for its obstacle to fit
    config.write_text(
        "push:\n  step_forces: []\n  obstacles:\n"
        "    - {axis: z, start_s: 0.1, end_s: 0.4, stiffness: 20000.0, surface: 0.46, "
        "side: 1.0, ramp_s: 0.1}\n"
    )
    for scenario, seconds, extra in (
        ("walk-rough", "2", ["--truth-json", str(work / "truth.json")]),
        ("identify", "4", []),
        ("crawl", "1", []),
        ("bound-change", "1", []),
        ("push", "1", ["--config", str(config)]),
    ):
        log = str(work / f"{scenario}.mcap")
        args = ["simulate", scenario, "-o", log, "--duration", seconds, *extra, "--json"]
        out["simulate"].append(_json(args, capsys))

    check = work / "check.json"  # one figure moved, one gone, the rest new; a stray tolerance
    check.write_text(
        json.dumps(
            {
                "chain": {"errors": {"log": walk}},
                "tolerances": {"plan.*": {"rel": 1e-3}},
                "expected": {"errors.x0_max.x": 0.0, "errors.gone": 1.0},
            }
        )
    )
    out["check"].append(_json(["check", str(check), "--json"], capsys, codes=(1,)))
    return out


@pytest.fixture(scope="module")
def store() -> Outputs:
    """Filled once by :func:`outputs`: ``capsys``, which ``run_cli`` reads, is per test."""
    return {}


@pytest.fixture
def outputs(
    store: Outputs, tmp_path_factory: pytest.TempPathFactory, capsys: pytest.CaptureFixture[str]
) -> Outputs:
    """The outputs of :func:`produce`, by output name."""
    if not store:
        store.update(produce(tmp_path_factory.mktemp("json_keys"), capsys))
    return store


@pytest.fixture(scope="module")
def docs() -> dict[str, dict[str, bool]]:
    """The rows of docs/json.md, by output name."""
    return documented()


def produced(outputs: Outputs, name: str) -> set[str]:
    """The paths of every run of output ``name``."""
    return {p for js in outputs[name] for p in flatten(js, NAMED[name])}


def test_the_doc_has_a_table_per_output(docs: dict[str, dict[str, bool]]) -> None:
    for name, rows in docs.items():
        assert rows, f"docs/json.md has no key table for {name}"


@pytest.mark.parametrize("name", list(SECTIONS.values()))
def test_every_output_key_is_documented(
    name: str, outputs: Outputs, docs: dict[str, dict[str, bool]]
) -> None:
    rows = set(docs[name])
    if name in BORROWED:
        prefix, other = BORROWED[name]
        rows |= {key for key in docs[other] if within(key, prefix)}
    if name in NESTED:
        prefix, other = NESTED[name]
        rows |= {f"{prefix}.{key}" for key in docs[other]}
    missing = sorted(p for p in produced(outputs, name) if not any(within(k, p) for k in rows))
    assert not missing, f"keys of {name} not in docs/json.md: {missing}"


@pytest.mark.parametrize("name", list(SECTIONS.values()))
def test_every_documented_key_is_produced(
    name: str, outputs: Outputs, docs: dict[str, dict[str, bool]]
) -> None:
    paths = produced(outputs, name)
    stale = sorted(
        key
        for key, optional in docs[name].items()
        if not optional and not any(within(p, key) for p in paths)
    )
    assert not stale, f"keys of {name} in docs/json.md that no run produces: {stale}"
