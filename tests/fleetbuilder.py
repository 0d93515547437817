"""A fleet of short logs in every format, and a real Dask cluster on 127.0.0.1 to read it
(the fixtures ``fleet`` and ``cluster`` are in tests/conftest.py, for every test folder)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from tests.logbuilder import ALL_FORMATS, trajectory, write_walk_log

ROOT = Path(__file__).resolve().parents[1]
START_TIMEOUT_S = 60.0


def write_fleet(folder: Path, n: int = 300) -> list[Path]:
    """A log per format of :data:`ALL_FORMATS` (different errors in each), in ``folder`` and a
    subfolder, beside files that are not logs."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "robot-b").mkdir()
    logs = []
    for i, (fmt, profile, compression) in enumerate(ALL_FORMATS):
        suffix = {"mcap": ".mcap", "ros1": ".bag"}.get(fmt.value, "")
        where = folder if i % 2 else folder / "robot-b"
        path = where / f"walk-{i}{suffix}"
        write_walk_log(
            path, trajectory(n, seed=10 + i), fmt, mcap_profile=profile, compression=compression
        )
        logs.append(path)
    (folder / "README.md").write_text("walking logs of two robots\n")
    (folder / "robot-b" / "notes.json").write_text("{}\n")
    return logs


class Cluster:
    """``dask scheduler`` and ``dask worker`` processes started as a user starts them."""

    def __init__(self, scratch: Path, workers: int = 2) -> None:
        self.file = scratch / "scheduler.json"
        env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
        py = [sys.executable, "-m"]
        self.procs = [
            subprocess.Popen(
                [
                    *py,
                    "distributed.cli.dask_scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--scheduler-file",
                    str(self.file),
                ],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        ]
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.file.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        for _ in range(workers):
            self.procs.append(
                subprocess.Popen(
                    [
                        *py,
                        "distributed.cli.dask_worker",
                        "--scheduler-file",
                        str(self.file),
                        "--nworkers",
                        "1",
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--host",
                        "127.0.0.1",
                    ],
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        import json

        self.address: str = json.loads(self.file.read_text())["address"]
        from distributed import Client

        self.client: Any = Client(self.address, timeout=START_TIMEOUT_S, set_as_default=False)
        self.client.wait_for_workers(workers, timeout=START_TIMEOUT_S)

    def worker_pids(self) -> dict[str, int]:
        """The worker processes' pids (the nannies' children), by worker address."""
        return dict(self.client.run(os.getpid))

    def close(self) -> None:
        self.client.close()
        for proc in reversed(self.procs):
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGTERM)
        for proc in self.procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)


def loaded_before_the_task(prefix: str) -> tuple[list[str], str]:
    """On a worker: the modules starting with ``prefix`` it had imported when its task began,
    and its parent process's command line (a forkserver's, when it was forked from one)."""
    import psutil

    modules = sorted(name for name in sys.modules if name.startswith(prefix))
    return modules, " ".join(psutil.Process(os.getppid()).cmdline())


def pid_after(seconds: float) -> int:
    """The process that ran it, after ``seconds`` of sleep (a task of known length)."""
    time.sleep(seconds)
    return os.getpid()
