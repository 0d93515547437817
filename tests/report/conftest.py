"""The chain's outputs, made once: errors, identification, a time-varying plan and two
replays, by the commands themselves on short simulated logs."""

from __future__ import annotations

from pathlib import Path

import pytest

from impplan_cli.api.simulate import simulate
from impplan_cli.cli import main

IDENT = Path(__file__).resolve().parents[2] / "sample_logs" / "identify.mcap"


def _run(args: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert isinstance(exc.value.code, int)
    return exc.value.code


@pytest.fixture(scope="session")
def chain(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Paths of ``errors.json``, ``identified.json``, ``schedule.json`` (planned over a log whose
    bounds are tightened at 4 s and reset at 8 s) and the replay folders of that log and of
    a walking log under it, then ``report.html`` of them all."""
    folder = tmp_path_factory.mktemp("chain")
    walk, bounds = folder / "walk.mcap", folder / "bound-change.mcap"
    simulate("walk-rough", walk, duration_s=4.0)
    wide, tight = [0.06, 0.055, 0.05, 0.5236, 0.5236, 0.5236], [0.03] * 3 + [0.5236] * 3
    rows = [{"t_s": 0.0, "b": wide}, {"t_s": 4.0, "b": tight}, {"t_s": 8.0, "b": wide}]
    simulate("bound-change", bounds, duration_s=9.0, overrides={"bound-change": {"schedule": rows}})
    out = {
        "errors": folder / "errors.json",
        "identified": folder / "identified.json",
        "schedule": folder / "schedule.json",
        "replay_bounds": folder / "replay-bounds",
        "replay_walk": folder / "replay-walk",
        "report": folder / "report.html",
    }
    assert _run(["errors", str(walk), "-o", str(out["errors"])]) == 0
    assert _run(["identify", str(IDENT), "-o", str(out["identified"])]) == 0
    plan = ["plan", "--errors", str(out["errors"]), "--inertia-log", str(bounds)]
    plan += ["--bounds", str(bounds), "--identified", str(out["identified"])]
    assert _run([*plan, "-o", str(out["schedule"])]) == 0
    for log, name in ((bounds, "replay_bounds"), (walk, "replay_walk")):
        replay = ["replay", str(log), "--schedule", str(out["schedule"]), "--compare", "low"]
        assert _run([*replay, "--fail-on", "none", "-o", str(out[name])]) == 0
    report = ["report", "--errors", str(out["errors"]), "--identified", str(out["identified"])]
    report += ["--schedule", str(out["schedule"]), "--replay", str(out["replay_bounds"])]
    report += ["--replay", str(out["replay_walk"] / "summary.json"), "-o", str(out["report"])]
    assert _run(report) == 0
    return out
