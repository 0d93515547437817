"""Bulk serialisation is byte-identical to rosbags', in CDR and ROS 1; compressed ROS 2 bags."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from impplan_cli.errors import ConfigError
from impplan_cli.logs.fastwrite import CompressingLogWriter, probe, split
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.reader import open_log
from impplan_cli.logs.writers import LogWriter

ROLES: dict[str, tuple[str, int, bool]] = {
    "odometry": ("nav_msgs/msg/Odometry", 13, True),
    "pose": ("geometry_msgs/msg/PoseStamped", 7, True),
    "twist": ("geometry_msgs/msg/TwistStamped", 6, True),
    "gains": ("std_msgs/msg/Float64MultiArray", 12, False),
    "inertia": ("std_msgs/msg/Float64MultiArray", 6, False),
}


def builder(log: LogWriter, role: str) -> Callable[[int, Sequence[float]], bytes]:
    msgtype = ROLES[role][0]

    def make(t: int, v: Sequence[float]) -> Any:
        if role == "odometry":
            return log.odometry(t, "odom", "base_link", v[0:3], v[3:7], v[7:10], v[10:13])
        if role == "pose":
            return log.pose_stamped(t, "odom", v[0:3], v[3:7])
        if role == "twist":
            return log.twist_stamped(t, "odom", v[0:3], v[3:6])
        return log.float64_array(v)

    def build(t: int, v: Sequence[float]) -> bytes:
        msg = make(t, v)
        if log.ros_version == 1:
            return bytes(log.typestore.serialize_ros1(msg, msgtype))
        return bytes(log.typestore.serialize_cdr(msg, msgtype))

    return build


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.ROS1], ids=["cdr", "ros1"])
@pytest.mark.parametrize("role", ROLES)
def test_bulk_bytes_equal_rosbags(tmp_path: Path, fmt: LogFormat, role: str) -> None:
    log = LogWriter(tmp_path / "unused", fmt)
    build = builder(log, role)
    _, width, stamped = ROLES[role]
    layout = probe(build, width, stamped=stamped)
    assert layout is not None
    rng = np.random.default_rng(7)
    n = 200
    values = rng.normal(size=(n, width)) * 10.0 ** rng.integers(-8, 8, size=(n, 1))
    values[0] = [0.0, -0.0, np.inf, -np.inf, 1e-310, 1e308, *[np.pi] * (width - 6)]
    t_ns = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 2_500_000 + 999_999_999
    msgs = split(layout.pack(t_ns if stamped else None, values), layout.size)
    assert len(msgs) == n
    for i in range(n):
        assert msgs[i] == build(int(t_ns[i]), values[i].tolist())


def test_variable_layouts_are_refused(tmp_path: Path) -> None:
    log = LogWriter(tmp_path / "unused", LogFormat.MCAP)

    def text(t: int, v: Sequence[float]) -> bytes:
        return bytes(log.typestore.serialize_cdr(log.string(repr(v[0])), "std_msgs/msg/String"))

    assert probe(text, 1, stamped=False) is None


def test_pack_checks_its_input(tmp_path: Path) -> None:
    log = LogWriter(tmp_path / "unused", LogFormat.MCAP)
    layout = probe(builder(log, "pose"), 7)
    assert layout is not None
    with pytest.raises(ValueError, match="7 values"):
        layout.pack(np.zeros(2, dtype=np.int64), np.zeros((2, 6)))
    with pytest.raises(ValueError, match="stamps"):
        layout.pack(None, np.zeros((2, 7)))


@pytest.mark.parametrize("fmt", [LogFormat.ROS2_SQLITE3, LogFormat.ROS2_MCAP])
def test_compressed_ros2_bags_read_back(tmp_path: Path, fmt: LogFormat) -> None:
    path = tmp_path / "bag"
    with CompressingLogWriter(path, fmt, compression="zstd") as log:
        h = log.add_topic("/gains", "std_msgs/msg/Float64MultiArray")
        for i in range(50):
            log.write(h, 1000 + i, log.float64_array([float(i)] * 12))
    meta = (path / "metadata.yaml").read_text()
    if fmt is LogFormat.ROS2_SQLITE3:
        assert "compression_mode: file" in meta
        assert any(p.name.endswith(".db3.zstd") for p in path.iterdir())
    with open_log(path) as log2:
        assert log2.format is fmt
        got = [log2.decode("/gains", m.data).data[0] for m in log2.messages(["/gains"])]
    assert got == [float(i) for i in range(50)]


def test_ros2_compression_other_than_zstd_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="zstd only"):
        CompressingLogWriter(tmp_path / "bag", LogFormat.ROS2_SQLITE3, compression="lz4").open()
