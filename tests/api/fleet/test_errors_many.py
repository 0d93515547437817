"""The envelope over a fleet: the single-log results' maxima, the same in this process, on local
worker processes and on a real Dask cluster; the pooled percentile; the cache; worker faults."""

from __future__ import annotations

import dataclasses
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from impplan_cli.api.errors import compute_errors
from impplan_cli.api.fleet import engine
from impplan_cli.api.fleet.errors import FleetErrors, compute_errors_many
from impplan_cli.errors import InputError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.naming import AXES
from tests.fleetbuilder import Cluster
from tests.logbuilder import trajectory, write_walk_log


def _single(logs: list[Path], **options: Any) -> list[dict[str, Any]]:
    return [compute_errors(log, **options).to_json() for log in logs]


def _numbers(result: FleetErrors) -> dict[str, Any]:
    """What must not depend on where the logs were read."""
    js = result.to_json()
    return {k: js[k] for k in ("x0_max", "xdot0_max", "t_peak", "worst_log", "samples", "logs")}


@pytest.fixture(scope="module")
def in_process(fleet: tuple[Path, list[Path]]) -> FleetErrors:
    return compute_errors_many([fleet[0]], jobs=1)


def test_the_envelope_is_the_maxima_of_the_single_log_results_in_every_format(
    fleet: tuple[Path, list[Path]], in_process: FleetErrors
) -> None:
    logs = fleet[1]
    single = _single(logs)
    assert in_process.where == "in this process"
    assert sorted(js["log"] for js in in_process.logs) == sorted(str(p) for p in logs)
    by_log = {js["log"]: js for js in in_process.logs}
    for js in single:  # each log's own result is the single-log command's, unchanged
        assert by_log[js["log"]] == js
    for key in ("x0_max", "xdot0_max"):
        table = np.array([[js[key][a] for a in AXES] for js in single])
        np.testing.assert_array_equal(getattr(in_process, key), table.max(axis=0))
        for j, axis in enumerate(AXES):
            worst = in_process.worst_log[key][j]
            assert by_log[worst][key][axis] == table[:, j].max()
            assert in_process.t_peak[key][j] == by_log[worst]["t_peak"][key][axis]
    assert in_process.samples == sum(js["samples"] for js in single)
    assert not in_process.failed


def test_local_processes_and_a_cluster_give_the_same_numbers(
    fleet: tuple[Path, list[Path]], in_process: FleetErrors, cluster: Cluster
) -> None:
    local = compute_errors_many([fleet[0]], jobs=2)
    assert local.where == "on 2 local worker processes"
    remote = compute_errors_many([fleet[0]], scheduler=cluster.address)
    assert cluster.address in remote.where
    assert _numbers(local) == _numbers(in_process)
    assert _numbers(remote) == _numbers(in_process)


def test_without_jobs_short_work_stays_in_this_process_and_long_work_goes_to_the_cores(
    fleet: tuple[Path, list[Path]], in_process: FleetErrors, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The default --jobs: a local cluster only for work estimated to outlast its start."""
    logs = fleet[1]
    size = sum(
        sum(f.stat().st_size for f in p.iterdir()) if p.is_dir() else p.stat().st_size for p in logs
    )
    estimate = engine.estimate_s(logs, "errors")
    per_log, per_mb = engine.WORK_S["errors"]
    assert estimate == pytest.approx(len(logs) * per_log + size / 1e6 * per_mb)
    assert engine.estimate_s([*logs, "s3://bucket/walk.mcap"], "errors") == float("inf")
    assert estimate < engine.PARALLEL_MIN_S  # short logs: no cluster is worth starting
    short = compute_errors_many([fleet[0]])
    assert short.where == "in this process"
    monkeypatch.setattr(engine, "PARALLEL_MIN_S", estimate / 2)
    long = compute_errors_many([fleet[0]])
    assert long.where == f"on {min(engine.default_jobs(), len(logs))} local worker processes"
    assert _numbers(long) == _numbers(short) == _numbers(in_process)


def test_the_pooled_percentile_is_numpys_over_every_logs_samples(
    fleet: tuple[Path, list[Path]], cluster: Cluster
) -> None:
    logs = fleet[1]
    pooled = {
        key: np.concatenate(
            [np.abs(getattr(r.data.errors, key)[r.data.valid]) for r in map(compute_errors, logs)]
        )
        for key in ("x", "xdot")
    }
    result = compute_errors_many(logs, percentile=99.0, scheduler=cluster.address)
    np.testing.assert_array_equal(result.x0_max, np.percentile(pooled["x"], 99.0, axis=0))
    np.testing.assert_array_equal(result.xdot0_max, np.percentile(pooled["xdot"], 99.0, axis=0))
    assert result.percentile == 99.0


def test_a_log_holding_most_of_the_largest_samples_is_read_again_for_enough(
    tmp_path: Path,
) -> None:
    """One log has ten times the errors of the others: its share of the pool's largest 20 %
    is all of them, more than it sends at first."""
    logs = []
    for i in range(4):
        traj = trajectory(300, seed=i)
        if i == 2:
            traj = dataclasses.replace(traj, x=traj.x * 10, xdot=traj.xdot * 10)
        logs.append(write_walk_log(tmp_path / f"w{i}.mcap", traj, LogFormat.MCAP))
    data = [compute_errors(p).data for p in logs]
    pooled = np.concatenate([np.abs(d.errors.x[d.valid]) for d in data])
    owner = np.concatenate([np.full(np.count_nonzero(d.valid), i) for i, d in enumerate(data)])
    result = compute_errors_many(logs, percentile=80.0, jobs=1)
    value = np.percentile(pooled, 80.0, axis=0)
    np.testing.assert_array_equal(result.x0_max, value)
    for j in range(len(AXES)):  # its log: that of the smallest sample at or above it
        at = np.argmin(np.where(pooled[:, j] >= value[j], pooled[:, j], np.inf))
        assert result.worst_log["x0_max"][j] == str(logs[owner[at]])


def test_a_cache_rereads_only_new_or_changed_logs_and_recomputes_on_a_changed_option(
    tmp_path: Path,
) -> None:
    folder = tmp_path / "logs"
    folder.mkdir()
    for i in range(3):
        write_walk_log(folder / f"w{i}.mcap", trajectory(200, seed=i), LogFormat.MCAP)
    cache = tmp_path / "cache"
    first = compute_errors_many([folder], jobs=1, cache=cache)
    assert first.cache == {"folder": str(cache), "hits": 0, "computed": 3}
    again = compute_errors_many([folder], jobs=1, cache=cache)
    assert again.cache == {"folder": str(cache), "hits": 3, "computed": 0}
    assert _numbers(again) == _numbers(first)
    write_walk_log(folder / "w3.mcap", trajectory(200, seed=3), LogFormat.MCAP)  # a new log
    os.remove(folder / "w0.mcap")  # a changed one: same name, other content
    write_walk_log(folder / "w0.mcap", trajectory(200, seed=9), LogFormat.MCAP)
    nightly = compute_errors_many([folder], jobs=1, cache=cache)
    assert nightly.cache == {"folder": str(cache), "hits": 2, "computed": 2}
    assert nightly.logs[0] == compute_errors(folder / "w0.mcap").to_json()
    windowed = compute_errors_many([folder], jobs=1, cache=cache, start_s=0.1)
    assert windowed.cache == {"folder": str(cache), "hits": 0, "computed": 4}
    assert windowed.logs[1] == compute_errors(folder / "w1.mcap", start_s=0.1).to_json()


def test_bad_logs_give_their_line_and_the_others_go_on(
    tmp_path: Path, fleet: tuple[Path, list[Path]]
) -> None:
    short = tmp_path / "cut.mcap"  # a log cut short: its first 300 bytes
    short.write_bytes(fleet[1][1].read_bytes()[:300])
    fake = tmp_path / "fake.bag"
    fake.write_text("not a bag\n")
    seen: list[str] = []
    result = compute_errors_many(
        [fleet[1][0], short, fake, tmp_path / "missing.mcap"],
        jobs=1,
        on_failed=lambda log, error: seen.append(log),
    )
    assert [js["log"] for js in result.logs] == [str(fleet[1][0])]
    failed = dict(result.failed)
    assert set(failed) == {str(short), str(fake), str(tmp_path / "missing.mcap")}
    for log, error in failed.items():
        assert error.startswith(log), error
        assert "\n" not in error
    assert sorted(seen) == sorted(failed)
    assert not result.internal
    with pytest.raises(InputError, match="none of the 1 logs gave a result"):
        compute_errors_many([short, fake], jobs=1)


def test_an_unreachable_scheduler_is_one_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 1.0)
    unreachable = r"cannot reach the Dask scheduler \(tcp://127.0.0.1:9"
    with (
        pytest.raises(InputError, match=unreachable),
        engine.open_pool(scheduler="tcp://127.0.0.1:9"),
    ):
        pass


def test_a_worker_killed_mid_run_has_its_logs_read_elsewhere_to_the_same_result(
    fleet: tuple[Path, list[Path]], in_process: FleetErrors, cluster: Cluster
) -> None:
    pids = cluster.worker_pids()
    killed: list[int] = []

    def kill_a_busy_worker() -> None:
        deadline = time.monotonic() + 30
        while not killed and time.monotonic() < deadline:
            busy = [w for w, keys in cluster.client.processing().items() if keys]
            for worker in busy:
                if worker in pids:
                    os.kill(pids[worker], signal.SIGKILL)
                    killed.append(pids[worker])
                    break
            time.sleep(0.002)

    killer = threading.Thread(target=kill_a_busy_worker, daemon=True)
    killer.start()
    result = compute_errors_many([fleet[0]], scheduler=cluster.address)
    killer.join(timeout=30)
    assert killed, "no worker was seen working"
    assert _numbers(result) == _numbers(in_process)
    assert not result.failed
    cluster.client.wait_for_workers(2, timeout=60)  # the nanny restarted it
    assert killed[0] not in cluster.worker_pids().values()


def test_a_log_cut_short_that_fails_on_a_worker_says_it_was_not_whole(
    tmp_path: Path, cluster: Cluster
) -> None:
    """Read on the cluster's workers, a log whose window lies past its cut fails with the
    cut in its line, as in this process."""
    mcap = Path(__file__).resolve().parents[3] / "sample_logs" / "walk-rough.mcap"
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap.read_bytes()[: int(mcap.stat().st_size * 0.3)])
    end = compute_errors(cut).window[1]
    result = compute_errors_many(
        [mcap, cut], start_s=end + 0.5, end_s=end + 1.5, scheduler=cluster.address
    )
    failed = dict(result.failed)
    assert set(failed) == {str(cut)}, failed
    assert "empty window" in failed[str(cut)]
    assert "Note: what was read of cut.mcap: truncated" in failed[str(cut)]
