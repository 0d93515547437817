"""Build small logs with known trajectories through the real writers, for the tests."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.writers import Compression, LogWriter, McapProfile

FloatArray = NDArray[np.float64]

ALL_FORMATS: list[tuple[LogFormat, McapProfile, Compression | None]] = [
    (LogFormat.MCAP, "ros2", None),
    (LogFormat.MCAP, "ros1", "lz4"),
    (LogFormat.MCAP, "json", "none"),
    (LogFormat.ROS1, "ros1", None),
    (LogFormat.ROS1, "ros1", "bz2"),
    (LogFormat.ROS1, "ros1", "lz4"),
    (LogFormat.ROS2_SQLITE3, "ros2", None),
    (LogFormat.ROS2_MCAP, "ros2", None),
]
FORMAT_IDS = [f"{f.value}-{p}-{c or 'default'}" for f, p, c in ALL_FORMATS]


@dataclass(frozen=True)
class Trajectory:
    """A known walking-like trajectory and its errors (world frame)."""

    t_ns: NDArray[np.int64]
    p_ref: FloatArray
    q_ref: FloatArray
    v_ref: FloatArray
    w_ref: FloatArray
    x: FloatArray  # (N, 6) errors
    xdot: FloatArray  # (N, 6) error rates

    @property
    def p_meas(self) -> FloatArray:
        return self.p_ref + self.x[:, :3]

    @property
    def q_meas(self) -> FloatArray:
        rot = Rotation.from_rotvec(self.x[:, 3:]) * Rotation.from_quat(self.q_ref)
        return np.asarray(rot.as_quat())

    @property
    def v_meas(self) -> FloatArray:
        return self.v_ref + self.xdot[:, :3]

    @property
    def w_meas(self) -> FloatArray:
        return self.w_ref + self.xdot[:, 3:]


def trajectory(n: int = 400, *, rate_hz: float = 400.0, seed: int = 0) -> Trajectory:
    """A trajectory of ``n`` samples with random but known errors."""
    rng = np.random.default_rng(seed)
    t0 = 1_700_000_000_000_000_000
    step = round(1e9 / rate_hz)
    t_ns = t0 + step * np.arange(n, dtype=np.int64)
    t = (t_ns - t0) / 1e9
    yaw = 0.3 * np.sin(0.5 * t)
    p_ref = np.column_stack(
        [0.5 * t, 0.02 * np.sin(2 * np.pi * t), 0.45 + 0.01 * np.cos(4 * np.pi * t)]
    )
    v_ref = np.column_stack(
        [0.5 + 0 * t, 0.04 * np.pi * np.cos(2 * np.pi * t), -0.04 * np.pi * np.sin(4 * np.pi * t)]
    )
    q_ref = Rotation.from_euler("Z", yaw[:, None]).as_quat()
    w_ref = np.column_stack([0 * t, 0 * t, 0.15 * np.cos(0.5 * t)])
    x = rng.normal(scale=[0.01, 0.01, 0.005, 0.02, 0.01, 0.03], size=(n, 6))
    xdot = rng.normal(scale=[0.1, 0.1, 0.05, 0.3, 0.2, 0.1], size=(n, 6))
    return Trajectory(t_ns, p_ref, q_ref, v_ref, w_ref, x, xdot)


def write_walk_log(
    path: Path,
    traj: Trajectory,
    fmt: LogFormat,
    *,
    mcap_profile: McapProfile = "ros2",
    compression: Compression | None = None,
    measured: str = "odometry",
    extra_topics: bool = True,
    chunk_bytes: int | None = None,
) -> Path:
    """Write ``traj`` as measured ``/odom`` (or PoseStamped+TwistStamped) and reference topics."""
    with LogWriter(
        path, fmt, mcap_profile=mcap_profile, compression=compression, chunk_bytes=chunk_bytes
    ) as log:
        if measured == "odometry":
            odom = log.add_topic("/odom", "nav_msgs/msg/Odometry")
        else:
            mpose = log.add_topic("/state/pose", "geometry_msgs/msg/PoseStamped")
            mtwist = log.add_topic("/state/twist", "geometry_msgs/msg/TwistStamped")
        rpose = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        rtwist = log.add_topic("/base_ref/twist", "geometry_msgs/msg/TwistStamped")
        if extra_topics:
            other = log.add_topic("/diagnostics_text", "std_msgs/msg/String")
        p_m, q_m, v_m, w_m = traj.p_meas, traj.q_meas, traj.v_meas, traj.w_meas
        rot_m = Rotation.from_quat(q_m)
        v_body = rot_m.apply(v_m, inverse=True)
        w_body = rot_m.apply(w_m, inverse=True)
        for i, t in enumerate(traj.t_ns.tolist()):
            if measured == "odometry":
                log.write(
                    odom, t, log.odometry(t, "odom", "base", p_m[i], q_m[i], v_body[i], w_body[i])
                )
            else:
                log.write(mpose, t, log.pose_stamped(t, "odom", p_m[i], q_m[i]))
                log.write(mtwist, t, log.twist_stamped(t, "odom", v_m[i], w_m[i]))
            log.write(rpose, t, log.pose_stamped(t, "odom", traj.p_ref[i], traj.q_ref[i]))
            log.write(rtwist, t, log.twist_stamped(t, "odom", traj.v_ref[i], traj.w_ref[i]))
            if extra_topics and i % 100 == 0:
                log.write(other, t, log.string(f"sample {i}"))
    return path
