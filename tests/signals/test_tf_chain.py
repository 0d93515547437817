"""Transforms that are not one stored pair: inverted, chained, and through static links,
against scipy's rotations as the oracle."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from impplan_cli.api.errors import compute_errors
from impplan_cli.errors import SignalError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.reader import open_log
from impplan_cli.logs.writers import LogWriter
from impplan_cli.signals.extract import extract
from impplan_cli.signals.profile import parse_signal_option

T0 = 1_700_000_000_000_000_000
N = 60


def _motion(seed: int) -> tuple[np.ndarray, Rotation]:
    rng = np.random.default_rng(seed)
    p = np.cumsum(rng.normal(scale=0.01, size=(N, 3)), axis=0) + rng.normal(size=3)
    r = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.05, size=(N, 3)), axis=0))
    return p, r


P_OB, R_OB = _motion(1)  # odom -> base_link, moving
P_MO, R_MO = _motion(2)  # map -> odom, moving (the same messages)
P_BI, R_BI = np.array([0.1, 0.0, 0.3]), Rotation.from_euler("xyz", [0.0, 0.2, 1.0])  # static


def _tf(log: LogWriter, t: int, parent: str, child: str, p: np.ndarray, r: Rotation) -> object:
    x, y, z, w = r.as_quat()
    return log.msg(
        "geometry_msgs/msg/TransformStamped",
        header=log.header(t, parent),
        child_frame_id=child,
        transform=log.msg(
            "geometry_msgs/msg/Transform",
            translation=log.msg("geometry_msgs/msg/Vector3", x=p[0], y=p[1], z=p[2]),
            rotation=log.msg("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w),
        ),
    )


@pytest.fixture(scope="module")
def tf_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("tf") / "tf.mcap"
    with LogWriter(path, LogFormat.MCAP) as log:
        tf = log.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        static = log.add_topic("/tf_static", "tf2_msgs/msg/TFMessage")
        ref = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        log.write(
            static,
            T0,
            log.msg(
                "tf2_msgs/msg/TFMessage",
                transforms=[_tf(log, T0, "base_link", "imu", P_BI, R_BI)],
            ),
        )
        for i in range(N):
            t = T0 + i * 2_500_000
            both = [
                _tf(log, t, "odom", "base_link", P_OB[i], R_OB[i]),
                _tf(log, t, "map", "odom", P_MO[i], R_MO[i]),
            ]
            log.write(tf, t, log.msg("tf2_msgs/msg/TFMessage", transforms=both))
            log.write(ref, t, log.pose_stamped(t, "odom", [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]))
    return path


def _read(path: Path, text: str) -> tuple[np.ndarray, Rotation, str | None]:
    key, spec = parse_signal_option(text)
    with open_log(path) as log:
        poses = extract(log, {key: spec})[key]
    return poses.position, Rotation.from_quat(poses.quat), poses.via


def _close(r: Rotation, s: Rotation) -> bool:
    return bool(np.all((r * s.inv()).magnitude() < 1e-12))


def test_an_inverted_pair(tf_log: Path) -> None:
    p, r, via = _read(tf_log, "measured.pose=/tf@base_link,odom")
    inv = R_OB.inv()
    np.testing.assert_allclose(p, -inv.apply(P_OB), atol=1e-12)
    assert _close(r, inv)
    assert via == "base_link -> odom"


def test_a_chain_of_moving_links(tf_log: Path) -> None:
    p, r, via = _read(tf_log, "measured.pose=/tf@map,base_link")
    np.testing.assert_allclose(p, P_MO + R_MO.apply(P_OB), atol=1e-12)
    assert _close(r, R_MO * R_OB)
    assert via == "map -> odom -> base_link"


def test_a_chain_through_a_static_link_and_an_inversion(tf_log: Path) -> None:
    p, r, via = _read(tf_log, "measured.pose=/tf@imu,map")
    # map -> imu is map -> odom -> base_link -> imu; the signal is its inverse.
    r_mi = R_MO * R_OB * R_BI
    p_mi = P_MO + R_MO.apply(P_OB + R_OB.apply(P_BI))
    np.testing.assert_allclose(p, -r_mi.inv().apply(p_mi), atol=1e-12)
    assert _close(r, r_mi.inv())
    assert via == "imu -> base_link -> odom -> map"


def test_a_direct_pair_is_read_as_it_is_and_the_path_is_in_the_output(tf_log: Path) -> None:
    _, _, via = _read(tf_log, "measured.pose=/tf@odom,base_link")
    assert via is None
    ref = parse_signal_option("reference.pose=/base_ref/pose")
    result = compute_errors(
        tf_log, overrides=[parse_signal_option("measured.pose=/tf@map,base_link"), ref]
    )
    assert result.to_json()["signals"]["measured.pose"]["via"] == "map -> odom -> base_link"


def test_frames_no_path_joins_list_the_pairs(tf_log: Path) -> None:
    with pytest.raises(SignalError, match="no transform map -> lidar") as err:
        _read(tf_log, "measured.pose=/tf@map,lidar")
    assert "map -> odom" in str(err.value)


def test_a_real_bag_chained_through_the_world_frame(realworld: Path) -> None:
    """turtlesim's /tf holds world -> turtle1 and world -> turtle2 in separate messages: the
    pose of turtle2 seen from turtle1 is sampled on the more frequent link, the other
    interpolated (scipy's Slerp as the oracle), as tf2 looks a chain up."""
    from scipy.spatial.transform import Slerp

    bag = realworld / "cruise-automation_rosbag.js" / "example-bz2.bag"
    key, spec = parse_signal_option("measured.pose=/tf@turtle1,turtle2")
    with open_log(bag) as log:
        chained = extract(log, {key: spec})[key]
        k1, s1 = parse_signal_option("measured.pose=/tf@world,turtle1")
        k2, s2 = parse_signal_option("reference.pose=/tf@world,turtle2")
        both = extract(log, {k1: s1, k2: s2})
    assert chained.via == "turtle1 -> world -> turtle2"
    one, two = both[k1], both[k2]
    driver = one if len(one.t_ns) >= len(two.t_ns) else two
    t = chained.t_ns
    assert set(t.tolist()) <= set(driver.t_ns.tolist())
    assert len(t) > 0.9 * len(driver.t_ns)
    assert np.all(np.diff(t) >= 0)

    def at(series: object, times: np.ndarray) -> tuple[np.ndarray, Rotation]:
        ts = (series.t_ns - t[0]).astype(float)
        keep = np.r_[np.diff(ts) > 0, True]
        ts = ts[keep]
        pos = series.position[keep]
        rot = Rotation.from_quat(series.quat[keep])
        td = (times - t[0]).astype(float)
        p = np.column_stack([np.interp(td, ts, pos[:, j]) for j in range(3)])
        return p, Slerp(ts, rot)(td)

    p1, r1 = at(one, t)
    p2, r2 = at(two, t)
    np.testing.assert_allclose(chained.position, r1.inv().apply(p2 - p1), atol=1e-9)
    assert _close(Rotation.from_quat(chained.quat), r1.inv() * r2)


def _two_rate_log(path: Path, *, reparent: bool = False) -> Path:
    """odom -> base at 400 Hz and map -> odom at 10 Hz stamped 0.1 s ahead (amcl's
    transform_tolerance), in separate messages; /robot2/tf_static holds another base -> imu."""
    with LogWriter(path, LogFormat.MCAP) as log:
        tf = log.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        other = log.add_topic("/robot2/tf_static", "tf2_msgs/msg/TFMessage")
        static = log.add_topic("/tf_static", "tf2_msgs/msg/TFMessage")
        lone = Rotation.identity()
        log.write(
            static,
            T0,
            log.msg(
                "tf2_msgs/msg/TFMessage",
                transforms=[_tf(log, T0, "base", "imu", np.array([0, 0, 1.0]), lone)],
            ),
        )
        log.write(
            other,
            T0,
            log.msg(
                "tf2_msgs/msg/TFMessage",
                transforms=[_tf(log, T0, "base", "imu", np.array([0, 0, 5.0]), lone)],
            ),
        )
        for i in range(800):
            t = T0 + i * 2_500_000
            odom = _tf(log, t, "odom", "base", np.array([0.001 * i, 0, 0]), lone)
            log.write(tf, t, log.msg("tf2_msgs/msg/TFMessage", transforms=[odom]))
            if i % 40 == 0:
                parent = "map2" if reparent and i >= 400 else "map"
                ahead = t + 100_000_000
                shift = _tf(log, ahead, parent, "odom", np.array([0, 0.01 * i, 0]), lone)
                log.write(tf, t, log.msg("tf2_msgs/msg/TFMessage", transforms=[shift]))
    return path


def test_links_at_two_rates_are_sampled_on_the_faster(tmp_path: Path) -> None:
    path = _two_rate_log(tmp_path / "two.mcap")
    p, _, via = _read(path, "measured.pose=/tf@map,imu")
    assert via == "map -> odom -> base -> imu"
    assert len(p) > 700  # the 400 Hz link's samples inside the 10 Hz link's span
    np.testing.assert_allclose(p[:, 2], 1.0)  # /tf_static, not /robot2/tf_static
    # map -> odom is interpolated: y = 0.01 i at t_i + 0.1 s, so 0.01 (i_t - 40) at base sample i_t
    x = p[:, 0] / 0.001
    np.testing.assert_allclose(p[:, 1], 0.01 * (x - 40), atol=1e-9)


def test_a_frame_that_changes_its_parent_is_refused(tmp_path: Path) -> None:
    path = _two_rate_log(tmp_path / "reparent.mcap", reparent=True)
    with pytest.raises(SignalError, match="frame odom changes its parent from map to map2"):
        _read(path, "measured.pose=/tf@map,base")


def test_a_path_of_static_links_only_is_refused(tf_log: Path) -> None:
    with pytest.raises(SignalError, match="holds static transforms only"):
        _read(tf_log, "measured.pose=/tf@imu,base_link")


def test_a_link_whose_stamps_go_backwards_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "back.mcap"
    with LogWriter(path, LogFormat.MCAP) as log:
        tf = log.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        for i in range(20):
            t = T0 + i * 2_500_000
            stamp = t - 10_000_000 if i == 10 else t  # an estimator's restart
            link = _tf(log, stamp, "odom", "base", np.array([0.0, 0, 0]), Rotation.identity())
            log.write(tf, t, log.msg("tf2_msgs/msg/TFMessage", transforms=[link]))
    with pytest.raises(SignalError) as err:
        _read(path, "measured.pose=/tf@base,odom")
    text = str(err.value)
    assert "timestamps go backwards on /tf (base -> odom), in odom -> base" in text
    assert "t = 0.022500 s then 0.015000 s" in text
