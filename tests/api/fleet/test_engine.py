"""How local workers start: forked from a forkserver that imported the work's modules."""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys

import pytest

from tests.fleetbuilder import ROOT

SCRIPT = """
import json, sys
from impplan_cli.api.fleet.engine import open_pool
from tests.fleetbuilder import loaded_before_the_task

if __name__ == "__main__":
    assert "impplan_cli.api.errors" not in sys.modules
    with open_pool(jobs=2, items=2, preload=("impplan_cli.api.errors",)) as pool:
        pool.wait()
        print(json.dumps([r for _, r in pool.run(loaded_before_the_task, ["impplan_cli."] * 2)]))
"""


@pytest.mark.skipif(
    "forkserver" not in multiprocessing.get_all_start_methods(), reason="no forkserver here"
)
def test_local_workers_are_forked_with_the_works_modules_already_imported() -> None:
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    results = json.loads(done.stdout)
    assert len(results) == 2
    for modules, parent in results:
        assert "forkserver" in parent
        for module in ("impplan_cli.api.errors", "impplan_cli.api.fleet.jobs"):
            assert module in modules


def test_while_local_workers_start_the_items_run_here_then_on_them() -> None:
    from impplan_cli.api.fleet import engine
    from tests.fleetbuilder import pid_after

    with engine.open_pool(jobs=2, items=24) as pool:
        assert isinstance(pool, engine.StartingPool)
        ran = dict(pool.run(pid_after, [0.25] * 24))
    assert sorted(ran) == list(range(24))
    here = sorted(i for i, pid in ran.items() if pid == os.getpid())
    assert here, "nothing ran while the workers started"
    assert here == list(range(len(here)))  # the first items, in order
    assert len(set(ran.values()) - {os.getpid()}) == 2  # the rest on both workers
