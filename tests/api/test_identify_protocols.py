"""``identify`` on logs of every protocol: from ``impplan simulate identify --protocol`` in
every container format, and from logs written independently with the real writers (lab
event texts, gains on their own clock), with the results checked against the truth."""

from __future__ import annotations

from pathlib import Path

import pytest

from impplan_cli.api.identify import identify
from impplan_cli.api.simulate import simulate
from impplan_cli.errors import InputError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.signals.load import load_tracking
from impplan_cli.signals.profile import parse_profile
from tests.clirun import run_cli
from tests.identify_protocols import PATTERNS, protocol_log, write_protocol_log
from tests.logbuilder import ALL_FORMATS, FORMAT_IDS

SHORT = {
    "identify": {
        "stiffness": [800.0, 1200.0],
        "displacements": {"x": [0.03], "y": [0.03], "z": [0.08]},
        "repetitions": 2,
        "ramp_s": 0.3,
        "hold_s": 0.4,
        "free_s": 1.2,
        "controller_damping": [20.0, 60.0],
    }
}
SIM_FORMATS = [LogFormat.MCAP, LogFormat.ROS1, LogFormat.ROS2_SQLITE3, LogFormat.ROS2_MCAP]
LABEL = {"hold": "hold", "damped": "hold", "step": "step", "push": "push"}


@pytest.mark.parametrize("fmt", SIM_FORMATS, ids=[f.value for f in SIM_FORMATS])
@pytest.mark.parametrize("protocol", ["hold", "step", "push", "damped"])
def test_simulated_protocols_are_found_in_every_format(
    protocol: str, fmt: LogFormat, tmp_path: Path
) -> None:
    name = "log.bag" if fmt is LogFormat.ROS1 else "log.mcap" if fmt is LogFormat.MCAP else "log"
    sim = simulate("identify", tmp_path / name, fmt=fmt, overrides=SHORT, protocol=protocol)
    truth = sim.truth
    result = identify([sim.path])
    js = result.to_json()
    for i, axis in enumerate(("x", "y", "z")):
        entry = js["axes"][axis]
        designed = [tr for tr in truth["trials"] if tr["axis"] == axis]
        assert entry["trials_used"] == len(designed)
        assert entry["trials_rejected"] == []
        assert entry["protocols"] == {LABEL[protocol]: len(designed)}
        assert entry["m"] == pytest.approx(truth["m"][i], rel=0.01)
        assert entry["d_intrinsic"] == pytest.approx(truth["d_intrinsic"][i], rel=0.01)
        if protocol == "damped":
            assert entry["d_c_values"] == [20.0, 60.0]
            assert entry["d_total"] is None
            assert [row["d_c"] for row in entry["by_d_c"]] == [20.0, 60.0]
            assert entry["by_d_c"][0]["d_total"] == pytest.approx(entry["d_intrinsic"] + 20.0)
        else:
            assert entry["d_c_values"] == [0.0]
            assert entry["d_total"] == entry["d_intrinsic"]
        for row in entry["trials"]:
            assert row["protocol"] == LABEL[protocol]
    assert js["source"][0]["trials_from"] == "events"


@pytest.mark.slow(seconds=11)
def test_every_push_of_the_full_design_is_found_as_a_push(tmp_path: Path) -> None:
    """The shipped design (108 trials) with pushes: a push rises through the noise band in
    single samples before it stays out of it, and is still a push, never a hold."""
    sim = simulate("identify", tmp_path / "push.mcap", protocol="push")
    result = identify([sim.path])
    for i, axis in enumerate(("x", "y", "z")):
        res = result.axes[axis]
        assert res.protocols == {"push": sum(tr["axis"] == axis for tr in sim.truth["trials"])}
        assert res.best.m == pytest.approx(sim.truth["m"][i], rel=0.01)
        assert res.best.d_intrinsic == pytest.approx(sim.truth["d_intrinsic"][i], rel=0.01)


@pytest.mark.parametrize("protocol", ["step", "push"])
def test_simulated_protocols_are_found_from_the_gains_alone(protocol: str, tmp_path: Path) -> None:
    sim = simulate("identify", tmp_path / "log.mcap", overrides=SHORT, protocol=protocol)
    # The events read from another String topic: no trial events there, so the gains serve.
    profile = parse_profile({"events": "/impplan_truth"})
    result = identify([sim.path], profile=profile)
    assert result.to_json()["source"][0]["trials_from"] == "gains"
    for i, axis in enumerate(("x", "y", "z")):
        res = result.axes[axis]
        assert res.protocols == {protocol: sum(tr["axis"] == axis for tr in sim.truth["trials"])}
        assert res.best.d_intrinsic == pytest.approx(sim.truth["d_intrinsic"][i], rel=0.01)


CASES = [
    ("hold", "kv"),
    ("step", "lab"),
    ("push", "json"),
    ("switch", "none"),
    ("hold", "lab"),
    ("step", "kv"),
    ("push", "none"),
    ("switch", "kv"),
]
"""(protocol, event texts) of the independent logs, one per container format."""


@pytest.mark.parametrize(
    ("case", "fmt"), list(zip(CASES, ALL_FORMATS, strict=True)), ids=FORMAT_IDS
)
def test_independent_logs_of_every_protocol(
    case: tuple[str, str], fmt: tuple[LogFormat, str, str | None], tmp_path: Path
) -> None:
    protocol, events = case
    exp = protocol_log(
        protocol, events=events, seed=7, d_cs=(0.0, 40.0) if protocol == "hold" else (0.0,)
    )
    log_format, mcap_profile, compression = fmt
    name = {LogFormat.MCAP: "lab.mcap", LogFormat.ROS1: "lab.bag"}.get(log_format, "lab")
    path = write_protocol_log(
        tmp_path / name,
        exp,
        log_format,
        mcap_profile=mcap_profile,
        compression=compression,  # type: ignore[arg-type]
    )
    profile = parse_profile({"event_patterns": PATTERNS}) if events == "lab" else None
    result = identify([path], axes="x", profile=profile)
    res = result.axes["x"]
    assert not res.rejected
    assert len(res.trials) >= len(exp.releases)
    assert res.best.m == pytest.approx(exp.m, rel=0.01)
    assert res.best.d_intrinsic == pytest.approx(exp.d, rel=0.01)
    origin = result.to_json()["source"][0]["trials_from"]
    assert origin == ("gains" if events == "none" else "events")


def test_lab_sentences_are_no_trials_without_their_patterns(tmp_path: Path) -> None:
    exp = protocol_log("step", events="lab", seed=2)
    path = write_protocol_log(tmp_path / "lab.mcap", exp)
    events = load_tracking(path, extras=("events",)).events
    assert events
    assert all(e.data is None for e in events)
    assert identify([path], axes="x").to_json()["source"][0]["trials_from"] == "gains"


def test_a_rejected_trial_says_when_where_and_what_to_try(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    exp = protocol_log("hold", events="kv", seed=1, free_s=0.3)  # too short to fit
    path = write_protocol_log(tmp_path / "short.mcap", exp)
    with pytest.raises(InputError, match=r"all 8 trials rejected \(8 too short\)") as err:
        identify([path], axes="x")
    text = str(err.value)
    assert "short.mcap trial rep 1 x at t = " in text
    assert "and 5 more" in text
    assert "--trials" in text
    code, _, stderr = run_cli(["identify", str(path), "--axes", "x"], capsys)
    assert code == 2
    assert "too short" in stderr
    assert "--trials" in stderr
    assert len(stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("protocol", ["hold", "step", "push", "damped"])
def test_a_table_whose_rows_start_at_the_release_finds_what_the_events_find(
    protocol: str, tmp_path: Path
) -> None:
    """The simulator's truth as ``--trials`` (each row starting where its free response
    starts, at the release or the push): the release is looked for before the row's start,
    so every trial is found as from the log's events, protocol, start and numbers alike."""
    import json

    sim = simulate("identify", tmp_path / "log.mcap", overrides=SHORT, protocol=protocol)
    table = tmp_path / "truth.json"
    table.write_text(json.dumps({"trials": sim.truth["trials"]}))
    by_events = identify([sim.path]).to_json()
    by_table = identify([sim.path], trials_file=table).to_json()
    for axis in ("x", "y", "z"):
        events, rows = by_events["axes"][axis], by_table["axes"][axis]
        assert rows["protocols"] == {LABEL[protocol]: len(rows["trials"])}
        assert rows["protocols"] == events["protocols"]
        assert [t["release"] for t in rows["trials"]] == [t["release"] for t in events["trials"]]
        # the same trials; the rows end where the truth says, the events a sample apart
        assert rows["m"] == pytest.approx(events["m"], rel=1e-4)
        assert rows["d_intrinsic"] == pytest.approx(events["d_intrinsic"], rel=1e-3)
        i = ("x", "y", "z").index(axis)
        assert rows["m"] == pytest.approx(sim.truth["m"][i], rel=0.01)
        assert rows["d_intrinsic"] == pytest.approx(sim.truth["d_intrinsic"][i], rel=0.01)


def test_a_row_is_searched_from_before_its_start_not_into_the_row_before() -> None:
    from impplan_cli.core.identification.trials import TrialSpan, searched_before

    rows = [
        TrialSpan("x", 800.0, 0.0, 1.0, "table"),
        TrialSpan("x", 800.0, 1.1, 2.0, "table"),
        TrialSpan("y", 800.0, 1.05, 2.0, "table"),
        TrialSpan("x", 800.0, 3.0, 4.0, "table", source=1),
    ]
    out = searched_before(rows)
    assert [s.search_from_s for s in out] == [-0.25, 1.0, pytest.approx(0.8), 2.75]
    assert [s.start_s for s in out] == [s.start_s for s in rows]
