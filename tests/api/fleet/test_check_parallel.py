"""``impplan check`` with its steps on a Dask cluster: the same figures as one by one."""

from __future__ import annotations

from pathlib import Path

import pytest

from impplan_cli.api.check import check
from impplan_cli.errors import LogError
from tests.fleetbuilder import Cluster

SHIPPED = Path(__file__).resolve().parents[3] / "sample_logs" / "expected" / "sample_logs.json"


def test_the_chain_on_workers_gives_every_recorded_figure_exactly(cluster: Cluster) -> None:
    result = check(SHIPPED, scheduler=cluster.address)
    assert result.passed
    assert result.changed == ()  # not a figure differs from the one recorded step by step
    assert len(result.actual) > 200


def test_a_bad_step_on_a_worker_is_its_own_error(cluster: Cluster, tmp_path: Path) -> None:
    spec = tmp_path / "check.json"
    spec.write_text(
        '{"chain": {"errors": {"log": "missing.mcap"}, "identify": {"logs": ["gone.mcap"]}}}'
    )
    with pytest.raises(LogError, match=r"missing\.mcap: no such file"):  # exit 2, its line
        check(spec, scheduler=cluster.address)
