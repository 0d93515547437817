"""``impplan errors`` and ``replay`` over several logs and folders: outputs, exit codes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from impplan_cli.api.errors import compute_errors
from impplan_cli.api.fleet import engine
from impplan_cli.api.replay import replay_log
from tests.clirun import run_cli

SCALE = "0.04,0.04,0.04,0.5236,0.5236,0.5236"


def _json(args: list[str], capsys: pytest.CaptureFixture[str], code: int = 0) -> Any:
    got, out, err = run_cli(args, capsys)
    assert got == code, err
    return json.loads(out)


def test_one_log_gives_the_single_log_result(
    fleet: tuple[Path, list[Path]], capsys: pytest.CaptureFixture[str]
) -> None:
    log = fleet[1][0]
    js = _json(["errors", str(log), "--json"], capsys)
    assert js == json.loads(json.dumps(compute_errors(log).to_json()))
    assert "logs" not in js


def test_a_folder_gives_the_envelope_the_same_however_it_is_read(
    fleet: tuple[Path, list[Path]],
    cluster: Any,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
) -> None:
    folder = str(fleet[0])
    one = _json(["errors", folder, "--jobs", "1", "--json", "-o", str(tmp_path / "e.json")], capsys)
    assert one == json.loads((tmp_path / "e.json").read_text())
    assert len(one["logs"]) == 8
    assert one["failed"] == []
    assert set(one["worst_log"]["x0_max"].values()) <= {js["log"] for js in one["logs"]}
    for axis in one["axes"]:
        assert one["x0_max"][axis] == max(js["x0_max"][axis] for js in one["logs"])
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", cluster.address)  # --jobs 2: tests/api/fleet
    remote = _json(["errors", folder, "--json"], capsys)
    assert one == remote
    code, out, err = run_cli(["errors", folder], capsys)  # the tables
    assert code == 0, err
    assert "envelope over 8 logs" in out
    assert f"read on the workers of the Dask scheduler at {cluster.address}" in err


def test_plan_takes_the_envelope(
    fleet: tuple[Path, list[Path]], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    envelope = tmp_path / "fleet.json"
    js = _json(["errors", str(fleet[0]), "--jobs", "1", "-o", str(envelope), "--json"], capsys)
    args = ["plan", "--errors", str(envelope), "--inertia", "30,30,30,0.6,1.6,1.8"]
    plan = _json([*args, "--b", SCALE, "--duration", "1", "--json"], capsys)
    assert plan["inputs"]["x0_max"] == js["x0_max"]
    assert plan["inputs"]["xdot0_max"] == js["xdot0_max"]


def test_bad_logs_exit_2_each_with_its_line_unless_keep_going(
    fleet: tuple[Path, list[Path]], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    cut = tmp_path / "cut.bag"
    cut.write_bytes(fleet[1][3].read_bytes()[:500])
    logs = [str(fleet[1][0]), str(fleet[1][1]), str(cut)]
    out_file = tmp_path / "e.json"
    code, _, err = run_cli(["errors", *logs, "--jobs", "1", "-o", str(out_file)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    first = next(line for line in lines if line.startswith("Error: "))
    assert first.startswith(f"Error: {cut}: ")
    assert lines[-1].startswith("Error: 1 of 3 logs could not be read")
    assert "--keep-going" in lines[-1]
    assert not out_file.exists()  # no envelope that leaves a log out without being asked to
    js = _json(
        ["errors", *logs, "--jobs", "1", "--keep-going", "-o", str(out_file), "--json"], capsys
    )
    assert [f["log"] for f in js["failed"]] == [str(cut)]
    assert len(js["logs"]) == 2
    assert json.loads(out_file.read_text()) == js


def test_an_unreachable_scheduler_is_one_line_and_exit_2(
    fleet: tuple[Path, list[Path]],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 1.0)
    args = ["errors", str(fleet[0]), "--scheduler", "tcp://127.0.0.1:9"]
    code, _, err = run_cli(args, capsys)
    assert code == 2
    assert err.startswith("Error: cannot reach the Dask scheduler (tcp://127.0.0.1:9")
    assert len(err.strip().splitlines()) == 1
    code, _, err = run_cli([*args[:2], "--jobs", "2", "--scheduler", "tcp://h:1"], capsys)
    assert code == 2
    assert "give --jobs or --scheduler, not both" in err


def test_plot_is_for_one_log(
    fleet: tuple[Path, list[Path]], capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run_cli(["errors", str(fleet[0]), "--plot", "p.png"], capsys)
    assert code == 2
    assert "--plot draws one log's error series" in err


@pytest.fixture(scope="module")
def schedule(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from impplan_cli.api.plan import plan
    from impplan_cli.files.schedule_write import write_schedule

    path = tmp_path_factory.mktemp("schedule") / "s.json"
    result = plan(
        x0_max=[0.03, 0.03, 0.015, 0.06, 0.03, 0.09],
        xdot0_max=[0.3, 0.3, 0.15, 0.9, 0.6, 0.3],
        inertia=[30, 30, 30, 0.6, 1.6, 1.8],
        b=[float(v) for v in SCALE.split(",")],
        duration=1.0,
    )
    write_schedule(result.schedule, path, force=False)
    return path


def test_replay_gives_each_logs_verdict_and_one_report(
    fleet: tuple[Path, list[Path]],
    schedule: Path,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
) -> None:
    logs = fleet[1][:2]
    report = tmp_path / "report"
    args = ["replay", *map(str, logs), "--schedule", str(schedule), "--logged-gains", "low"]
    single = [replay_log(p, schedule, logged_gains="low").to_json() for p in logs]
    code = 0 if all(s["pass"] for s in single) else 1
    js = _json([*args, "--jobs", "1", "-o", str(report), "--json"], capsys, code=code)
    assert js == json.loads((report / "summary.json").read_text())
    assert [s["pass"] for s in js["logs"]] == [s["pass"] for s in single]
    assert js["pass"] == all(s["pass"] for s in single)
    assert js["counts"] == {
        "logs": 2,
        "passed": sum(s["pass"] for s in single),
        "not_passed": sum(not s["pass"] for s in single),
        "bad": 0,
    }
    for mine, theirs in zip(js["logs"], single, strict=True):
        assert mine["axes"] == json.loads(json.dumps(theirs["axes"]))
        page = report / mine["page"]
        assert page.is_file()
        assert (page.parent / "replay_x.png").is_file()
        assert json.loads((page.parent / "summary.json").read_text())["axes"] == mine["axes"]
    html = (report / "report.html").read_text()
    assert all(s["page"] in html for s in js["logs"])
    code, out, err = run_cli([*args, "--jobs", "1", "--fail-on", "none"], capsys)
    assert code == 0, err
    assert "replay of 2 logs" in out


def test_identify_reads_its_logs_in_parallel_to_the_same_result(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    import shutil

    sample = Path(__file__).resolve().parents[2] / "sample_logs" / "identify.mcap"
    other = tmp_path / "identify-again.mcap"  # another file: its trials count again
    shutil.copy(sample, other)
    args = ["identify", str(sample), str(other), "--axes", "x", "--json"]
    here = _json([*args, "--jobs", "1"], capsys)
    there = _json([*args, "--jobs", "2"], capsys)
    assert here == there
    assert (
        here["axes"]["x"]["trials_used"]
        == 2 * _json(args[:2] + args[3:], capsys)["axes"]["x"]["trials_used"]
    )


def test_strict_refuses_a_cut_log_in_a_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A log cut short is read as far as it goes, with a warning; --strict makes it a bad
    log of the batch (exit 2), in errors and replay alike."""
    folder = tmp_path / "logs"
    folder.mkdir()
    whole = Path("sample_logs/walk-rough.mcap").read_bytes()
    (folder / "whole.mcap").write_bytes(whole)
    (folder / "cut.mcap").write_bytes(whole[: len(whole) * 7 // 10])
    read = _json(["errors", str(folder), "--jobs", "1", "--json"], capsys)
    assert sorted(Path(js["log"]).name for js in read["logs"]) == ["cut.mcap", "whole.mcap"]
    cut = next(js for js in read["logs"] if js["log"].endswith("cut.mcap"))
    assert [r["kind"] for r in cut["recovered"]] == ["truncated"]
    code, out, err = run_cli(["errors", str(folder), "--jobs", "1", "--strict", "--json"], capsys)
    assert code == 2
    assert "cut.mcap" in err
    assert [Path(js["log"]).name for js in json.loads(out)["logs"]] == ["whole.mcap"]
    schedule = tmp_path / "s.json"
    plan = ["plan", "--errors", str(tmp_path / "e.json"), "--inertia", "30,30,30,1,1,1"]
    assert run_cli(["errors", str(folder / "whole.mcap"), "-o", str(plan[2])], capsys)[0] == 0
    assert run_cli([*plan, "--b", SCALE, "-o", str(schedule)], capsys)[0] == 0
    replay = ["replay", str(folder), "--schedule", str(schedule), "--jobs", "1", "--json"]
    code, out, err = run_cli([*replay, "--strict", "--fail-on", "none"], capsys)
    assert code == 2
    assert "cut.mcap" in err
    assert [Path(s["inputs"]["log"]).name for s in json.loads(out)["logs"]] == ["whole.mcap"]


def _worker_processes(me: Any) -> tuple[list[Any], set[int]]:
    """The Dask worker processes below ``me`` (a ``psutil.Process``): spawned ones, or forked
    by a multiprocessing forkserver; and the forkservers' pids."""
    import psutil

    procs, servers = [], set()
    for child in me.children(recursive=True):
        try:
            procs.append((child, " ".join(child.cmdline()), child.ppid()))
        except psutil.Error:  # gone meanwhile
            continue
    servers = {c.pid for c, cmd, parent in procs if "forkserver" in cmd and parent == me.pid}
    workers = [c for c, cmd, parent in procs if "spawn_main" in cmd or parent in servers]
    return workers, servers


@pytest.mark.slow
@pytest.mark.parametrize("when", ["starting", "running"])
def test_ctrl_c_gives_one_line_and_leaves_no_worker_behind(tmp_path: Path, when: str) -> None:
    """Ctrl-C while the local workers start or while they read: exit 130, the one line, no
    traceback, and no worker process left running."""
    import os
    import signal
    import subprocess
    import sys
    import time

    import psutil

    walk = Path("sample_logs/walk-rough.mcap").read_bytes()
    for i in range(200):  # about 20 s of reading: still at it when interrupted
        (tmp_path / f"walk-{i:03d}.mcap").write_bytes(walk)
    proc = subprocess.Popen(
        [sys.executable, "-m", "impplan_cli", "errors", str(tmp_path), "--jobs", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "MPLBACKEND": "Agg"},
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    me = psutil.Process(proc.pid)
    seen: set[int] = set()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        workers, servers = _worker_processes(me)
        seen |= {c.pid for c in workers} | servers
        if (when == "starting" and workers) or (when == "running" and len(workers) >= 2):
            break
        time.sleep(0.05)
    if when == "running":
        time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert seen, "no worker process was started"
    assert proc.returncode == 130, err
    assert err.decode().strip() == "Aborted.", err.decode()
    time.sleep(1.0)
    assert not [p for p in seen if psutil.pid_exists(p) and psutil.Process(p).status() != "zombie"]


@pytest.mark.parametrize("address", ["foo", "tcp://host:abc", "bogus://x:1"])
def test_a_malformed_scheduler_address_is_one_line(
    fleet: tuple[Path, list[Path]], address: str
) -> None:
    """Refused before a Dask client is made: one whose start failed on the address printed a
    traceback at exit, 20 s later, after the one-line error."""
    import subprocess
    import sys

    logs = [str(p) for p in fleet[1][:2]]
    run = subprocess.run(
        [sys.executable, "-m", "impplan_cli", "errors", *logs, "--scheduler", address],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert run.returncode == 2, run.stderr
    assert run.stderr.startswith(f"Error: cannot reach the Dask scheduler ({address}: "), run.stderr
    assert "give it as tcp://HOST:PORT" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr
