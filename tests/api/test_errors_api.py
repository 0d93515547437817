"""``compute_errors`` on logs written by the real writers, for every format."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.errors import compute_errors
from impplan_cli.errors import ConfigError
from impplan_cli.logs.formats import LogFormat
from tests.logbuilder import ALL_FORMATS, FORMAT_IDS, trajectory, write_walk_log


@pytest.mark.parametrize(("fmt", "profile", "compression"), ALL_FORMATS, ids=FORMAT_IDS)
def test_known_maxima_every_format(
    tmp_path: Path, fmt: LogFormat, profile: str, compression: str | None
) -> None:
    traj = trajectory(300)
    path = write_walk_log(
        tmp_path / "walk",
        traj,
        fmt,
        mcap_profile=profile,
        compression=compression,  # type: ignore[arg-type]
    )
    result = compute_errors(path)
    np.testing.assert_allclose(result.x0_max, np.abs(traj.x).max(axis=0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.xdot0_max, np.abs(traj.xdot).max(axis=0), rtol=0, atol=1e-12)
    t = (traj.t_ns - traj.t_ns[0]) / 1e9
    np.testing.assert_array_equal(result.maxima.t_x0, t[np.abs(traj.x).argmax(axis=0)])
    assert result.maxima.samples == 300
    assert result.data.source["measured.pose"]["topic"] == "/odom"
    assert result.data.source["measured.twist"]["frame"] == "body"


def test_same_result_in_every_format(tmp_path: Path) -> None:
    traj = trajectory(200, seed=3)
    outputs = []
    for i, (fmt, profile, compression) in enumerate(ALL_FORMATS):
        path = write_walk_log(
            tmp_path / f"walk{i}", traj, fmt, mcap_profile=profile, compression=compression
        )
        js = compute_errors(path).to_json()
        js.pop("log")
        outputs.append(js)
    for other in outputs[1:]:
        assert other == outputs[0]


def test_a_short_window_is_warned_about(tmp_path: Path) -> None:
    path = write_walk_log(tmp_path / "walk.mcap", trajectory(800), LogFormat.MCAP)  # 2 s
    assert compute_errors(path).warnings == []
    assert compute_errors(path, start_s=0.5, end_s=1.5).warnings == []
    short = compute_errors(path, start_s=0.5, end_s=0.6)
    assert len(short.warnings) == 1
    assert "41 samples over 0.100 s" in short.warnings[0]
    assert short.to_json()["warnings"] == short.warnings


def test_an_unknown_frame_is_refused_before_reading(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="frame must be world, base or heading"):
        compute_errors(tmp_path / "not-read.mcap", frame="Base")  # type: ignore[arg-type]


def test_every_result_is_strict_json(tmp_path: Path) -> None:
    """Each result's to_json() is what json.dumps(allow_nan=False) takes: an infeasible plan's
    infinite d* included."""
    import json

    from impplan_cli.api.inspect import inspect_log
    from impplan_cli.api.plan import plan

    log = write_walk_log(tmp_path / "w.mcap", trajectory(200), LogFormat.MCAP)
    errors = compute_errors(log)
    infeasible = plan(
        x0_max=[0.05] * 6, xdot0_max=[0.2] * 6, inertia=[30, 30, 30, 1, 2, 2], b=[0.04] * 6
    )
    assert not infeasible.feasible
    for result in (errors, inspect_log(log), infeasible):
        json.dumps(result.to_json(), allow_nan=False)
