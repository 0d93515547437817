"""Shared fixtures."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

REALWORLD = Path(__file__).resolve().parents[1].parent / "shared" / "realworld"

GROUPS = {
    "report/test_chain_report.py": "chain",
    "report/test_report_browser.py": "chain",
    "api/fleet/": "fleet",
    "cli/test_fleet_cmd.py": "fleet",
    "logs/test_discover.py": "fleet",
}
"""Test files that share an expensive session fixture (the chain's outputs, the fleet of logs
and the Dask cluster): with ``-n`` they run in one worker process, so it is built once."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Slow tests first, the longest (``@pytest.mark.slow(seconds=...)``, an estimate) before the
    others, so that with ``-n`` none is left running alone at the end; the groups above."""
    tests = Path(__file__).resolve().parent
    for item in items:
        rel = item.path.resolve().relative_to(tests).as_posix()
        group = next((g for prefix, g in GROUPS.items() if rel.startswith(prefix)), None)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))

    def seconds(item: pytest.Item) -> float:
        slow = item.get_closest_marker("slow")
        return 0.0 if slow is None else float(slow.kwargs.get("seconds", 10.0))

    items.sort(key=seconds, reverse=True)


@pytest.fixture(autouse=True)
def _console_width(monkeypatch: pytest.MonkeyPatch) -> None:
    """Outputs not on a terminal are 120 columns wide unless ``COLUMNS`` says otherwise; the
    test runner's own workers may set it, so each test starts without it (the tests of
    narrow terminals set it themselves)."""
    monkeypatch.delenv("COLUMNS", raising=False)


@pytest.fixture
def realworld() -> Path:
    """The third-party logs in ../shared/realworld (skipped when absent)."""
    if not REALWORLD.is_dir():
        pytest.skip(f"third-party logs not present at {REALWORLD}")
    return REALWORLD


@pytest.fixture(scope="session")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    """A folder of 8 short logs in every format (and files that are not logs), and the logs."""
    from tests.fleetbuilder import write_fleet

    folder = tmp_path_factory.mktemp("fleet") / "logs"
    return folder, write_fleet(folder)


@pytest.fixture(scope="session")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """A Dask scheduler and two single-threaded workers on 127.0.0.1 (the dask CLI's)."""
    from tests.fleetbuilder import Cluster

    running = Cluster(tmp_path_factory.mktemp("dask"))
    try:
        yield running
    finally:
        running.close()
