"""The reading layer: every format, third-party files, and bad input."""

from __future__ import annotations

import hashlib
import itertools
import shutil
from pathlib import Path
from typing import Any

import pytest

from impplan_cli.api.errors import compute_errors
from impplan_cli.api.inspect import inspect_log
from impplan_cli.errors import ConfigError, LogError, SignalError
from impplan_cli.logs.formats import LogFormat, detect_format
from impplan_cli.logs.reader import open_log
from impplan_cli.logs.typestores import default_typestore, msg_dir_types
from impplan_cli.logs.writers import LogWriter
from tests.logbuilder import ALL_FORMATS, FORMAT_IDS, trajectory, write_walk_log


def _digest(folder: Path) -> dict[str, tuple[str, float]]:
    return {
        f.name: (hashlib.sha256(f.read_bytes()).hexdigest(), f.stat().st_mtime)
        for f in sorted(folder.iterdir())
    }


def test_kleinkram_ros1_profile_mcap(realworld: Path) -> None:
    result = inspect_log(realworld / "leggedrobotics_kleinkram" / "test_small.mcap")
    assert result.format == "mcap"
    assert result.profile == "ros1"
    topics = {t.name: (t.msgtype, t.count) for t in result.topics}
    assert topics == {"/sensors/imu": ("sensor_msgs/msg/Imu", 17029)}
    rate = result.topics[0].rate_hz
    assert rate is not None
    assert 380 < rate < 420
    assert result.duration_s == pytest.approx(42.6, abs=0.1)


def test_kleinkram_decodes_with_mcap_ros1(realworld: Path) -> None:
    with open_log(realworld / "leggedrobotics_kleinkram" / "test_small.mcap") as log:
        msg = next(log.messages(["/sensors/imu"]))
        imu = log.decode(msg.topic, msg.data)
    assert imu.header.frame_id == "imu_link"
    assert imu.orientation.w == 1.0


def test_bz2_ros1_bag(realworld: Path) -> None:
    result = inspect_log(realworld / "cruise-automation_rosbag.js" / "example-bz2.bag")
    topics = {t.name: (t.msgtype, t.count) for t in result.topics}
    assert result.format == "ros1"
    assert topics["/tf"] == ("tf/msg/tfMessage", 2688)
    assert topics["/tf_static"][1] == 1
    assert topics["/turtle1/pose"] == ("turtlesim/msg/Pose", 1344)
    assert topics["/turtle2/pose"] == ("turtlesim/msg/Pose", 1344)
    assert topics["/turtle1/cmd_vel"] == ("geometry_msgs/msg/Twist", 357)
    assert topics["/turtle2/cmd_vel"][1] == 208
    assert result.duration_s == pytest.approx(21.7, abs=0.1)
    with open_log(realworld / "cruise-automation_rosbag.js" / "example-bz2.bag") as log:
        msg = next(log.messages(["/tf"]))
        tf = log.decode(msg.topic, msg.data)
    assert tf.transforms[0].child_frame_id


@pytest.mark.parametrize("fmt", [LogFormat.ROS1, LogFormat.ROS2_SQLITE3, LogFormat.ROS2_MCAP])
def test_bags_with_definitions_do_not_build_the_default_store(
    tmp_path: Path, fmt: LogFormat
) -> None:
    traj = trajectory(50)
    path = write_walk_log(tmp_path / ("walk.bag" if fmt is LogFormat.ROS1 else "walk"), traj, fmt)
    with open_log(path) as log:
        assert not log._reader.default_typestore.built
        msg = next(log.messages(["/odom"]))
        assert log.decode("/odom", msg.data).pose.pose.position.x == traj.p_meas[0, 0]
        assert not log._reader.default_typestore.built
    with pytest.raises(ConfigError, match="unknown ROS distribution"):
        open_log(path, distro="rolling2")


def test_early_rosbag2_without_definitions(realworld: Path, tmp_path: Path) -> None:
    # Work on a writable copy, so that a write by the reader would be noticed.
    bag = tmp_path / "rosbag2_test"
    shutil.copytree(realworld / "facontidavide_PlotJuggler" / "rosbag2_test", bag)
    before = _digest(bag)
    result = inspect_log(bag, distro="foxy")
    topics = {t.name: (t.msgtype, t.count) for t in result.topics}
    assert topics == {
        "/pose": ("geometry_msgs/msg/PoseStamped", 1565),
        "/imu": ("sensor_msgs/msg/Imu", 1565),
        "/battery": ("sensor_msgs/msg/BatteryState", 1565),
        "/parameter_events": ("rcl_interfaces/msg/ParameterEvent", 0),
        "/rosout": ("rcl_interfaces/msg/Log", 0),
    }
    with open_log(bag, distro="foxy") as log:
        assert log._reader.default_typestore.built  # the bag's types came from it
        msg = next(log.messages(["/pose"]))
        pose = log.decode("/pose", msg.data)
    assert pose.header.stamp.sec > 1_500_000_000
    assert _digest(bag) == before
    assert detect_format(bag / "rosbag2_test_0.db3") is LogFormat.ROS2_SQLITE3


@pytest.mark.parametrize(("fmt", "profile", "compression"), ALL_FORMATS, ids=FORMAT_IDS)
def test_inspect_counts_every_format(
    tmp_path: Path, fmt: LogFormat, profile: str, compression: str | None
) -> None:
    path = write_walk_log(
        tmp_path / "walk",
        trajectory(250),
        fmt,
        mcap_profile=profile,  # type: ignore[arg-type]
        compression=compression,  # type: ignore[arg-type]
    )
    result = inspect_log(path)
    counts = {t.name: t.count for t in result.topics}
    assert counts == {
        "/odom": 250,
        "/base_ref/pose": 250,
        "/base_ref/twist": 250,
        "/diagnostics_text": 3,
    }
    assert result.format == fmt.value
    assert result.topics[0].rate_hz == pytest.approx(400.0)
    assert result.detected["measured.pose"]["topic"] == "/odom"
    assert result.detected["reference.pose"]["topic"] == "/base_ref/pose"


def _cut_offsets(size: int) -> list[int]:
    return sorted({16, 64, size // 4, size // 2, size - 200, size - 30, size - 1})


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.ROS1])
def test_strict_refuses_truncated_files_with_one_clear_error(
    tmp_path: Path, fmt: LogFormat
) -> None:
    good = write_walk_log(tmp_path / "good", trajectory(2000), fmt)
    data = good.read_bytes()
    for cut in _cut_offsets(len(data)):
        bad = tmp_path / f"cut{cut}"
        bad.write_bytes(data[:cut])
        with pytest.raises(
            LogError,
            match=r"truncated or corrupt|no summary|not indexed|not a log|no messages"
            r"|inside its header",
        ) as err:
            inspect_log(bad, strict=True)
        if "truncated or corrupt" in str(err.value):
            assert ("mcap recover" if fmt is LogFormat.MCAP else "rosbag reindex") in str(err.value)


def test_corrupt_sqlite_bag_is_an_error(tmp_path: Path) -> None:
    good = write_walk_log(tmp_path / "good", trajectory(2000), LogFormat.ROS2_SQLITE3)
    db = next(good.glob("*.db3"))
    data = bytearray(db.read_bytes())
    data[4096 : 6 * 4096] = b"\xff" * (5 * 4096)  # the small tables' pages, same size
    bag = tmp_path / "corrupt"
    shutil.copytree(good, bag)
    (bag / db.name).write_bytes(bytes(data))
    with pytest.raises(LogError, match="truncated or corrupt") as err:
        inspect_log(bag)
    assert "PRAGMA integrity_check" in str(err.value)  # what to do, for this format
    (bag / db.name).write_bytes(
        bytes(data[: len(data) // 2])
    )  # cut short: read (test_recover_sqlite)
    with pytest.raises(LogError, match=r"cut short .*--strict"):
        inspect_log(bag, strict=True)


def test_corrupt_mcap_chunk_with_strict(tmp_path: Path) -> None:
    good = write_walk_log(tmp_path / "good", trajectory(2000), LogFormat.MCAP)
    data = bytearray(good.read_bytes())
    inside_first_chunk = 2000  # the first chunk starts right after the header and is ~170 kB
    data[inside_first_chunk : inside_first_chunk + 64] = b"\xff" * 64
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(LogError, match="truncated or corrupt") as err:
        inspect_log(bad, strict=True)
    assert "`mcap recover LOG -o FIXED.mcap`" in str(err.value)
    assert "corrupt chunk at byte" in inspect_log(bad).warnings[0]


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.ROS1, LogFormat.ROS2_SQLITE3])
def test_log_with_no_messages(tmp_path: Path, fmt: LogFormat) -> None:
    path = tmp_path / "empty"
    with LogWriter(path, fmt) as log:
        log.add_topic("/odom", "nav_msgs/msg/Odometry")
    with pytest.raises(LogError, match="no messages"):
        open_log(path)


def test_missing_path_and_not_a_log(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="no such file"):
        open_log(tmp_path / "nope.mcap")
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.raises(LogError, match="not a log"):
        open_log(text)
    with pytest.raises(LogError, match="not a ROS 2 bag"):
        open_log(tmp_path)


def test_unknown_type_on_unneeded_topic(tmp_path: Path) -> None:
    # A protobuf camera topic no decoder knows, beside the walking topics.
    traj = trajectory(100)
    with LogWriter(tmp_path / "mixed.mcap", LogFormat.MCAP) as log:
        raw = log._writer
        schema = raw.register_schema("vendor.CameraFrame", "protobuf", b"\x00\x01")
        channel = raw.register_channel("/camera", "protobuf", schema)
        odom = log.add_topic("/odom", "nav_msgs/msg/Odometry")
        ref = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        for i, t in enumerate(traj.t_ns.tolist()):
            raw.add_message(channel, log_time=t, data=b"\x08\x01", publish_time=t)
            log.write(
                odom,
                t,
                log.odometry(
                    t, "odom", "base", traj.p_meas[i], traj.q_meas[i], [0, 0, 0], [0, 0, 0]
                ),
            )
            log.write(ref, t, log.pose_stamped(t, "odom", traj.p_ref[i], traj.q_ref[i]))
    result = compute_errors(tmp_path / "mixed.mcap")
    assert result.maxima.samples == 100
    with open_log(tmp_path / "mixed.mcap") as log, pytest.raises(SignalError, match="no decoder"):
        log.decoder("/camera")


def test_msg_dir_custom_types(tmp_path: Path) -> None:
    pkg = tmp_path / "msgs" / "my_robot_msgs" / "msg"
    pkg.mkdir(parents=True)
    (pkg / "BaseState.msg").write_text(
        "std_msgs/Header header\ngeometry_msgs/Pose pose\ngeometry_msgs/Twist twist\n"
    )
    types = msg_dir_types([tmp_path / "msgs"])
    assert "my_robot_msgs/msg/BaseState" in types
    store = default_typestore("humble", [tmp_path / "msgs"])
    assert "my_robot_msgs/msg/BaseState" in store.types
    bad = tmp_path / "bad" / "pkg" / "msg"
    bad.mkdir(parents=True)
    (bad / "Broken.msg").write_text("int32[ x\n")
    with pytest.raises(ConfigError, match="cannot parse message definition") as err:
        msg_dir_types([tmp_path / "bad"])
    assert "\n" not in err.value.message


def test_ros2_bag_custom_data_is_metadata(tmp_path: Path) -> None:
    from impplan_cli.signals.load import load_tracking

    path = write_walk_log(tmp_path / "bag", trajectory(50), LogFormat.ROS2_SQLITE3)
    shutil.rmtree(path)
    traj = trajectory(50)
    with LogWriter(path, LogFormat.ROS2_SQLITE3) as log:
        odom = log.add_topic("/odom", "nav_msgs/msg/Odometry")
        ref = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        log.add_topic("/experiment/event", "std_msgs/msg/String")  # no messages
        for i, t in enumerate(traj.t_ns.tolist()):
            log.write(
                odom,
                t,
                log.odometry(t, "o", "b", traj.p_meas[i], traj.q_meas[i], [0, 0, 0], [0, 0, 0]),
            )
            log.write(ref, t, log.pose_stamped(t, "o", traj.p_ref[i], traj.q_ref[i]))
        log.add_metadata("impplan_truth", {"json": '{"scenario": "test"}'})
    with open_log(path) as opened:
        assert opened.metadata == {"impplan_truth": {"json": '{"scenario": "test"}'}}
    data = load_tracking(path)  # the empty, detected events topic is skipped
    assert data.truth == {"scenario": "test"}
    assert data.events == ()


def test_clashing_definition_in_bare_mcap_is_a_signal_error(tmp_path: Path) -> None:
    path = tmp_path / "clash.mcap"
    with LogWriter(path, LogFormat.MCAP) as log:
        raw = log._writer
        schema = raw.register_schema("geometry_msgs/msg/Point", "ros2msg", b"int32 x\n")
        channel = raw.register_channel("/point", "cdr", schema)
        raw.add_message(
            channel, log_time=1, data=b"\x00\x01\x00\x00\x05\x00\x00\x00", publish_time=1
        )
    with (
        open_log(path) as opened,
        pytest.raises(SignalError, match="cannot use the message definition"),
    ):
        opened.decoder("/point")


def _plain_and_countless(path: Path) -> tuple[Any, Any]:
    """rosbags' own view of a sqlite3 bag, and ours (without the message-count scan)."""
    from rosbags.highlevel import AnyReader

    from impplan_cli.logs.fast.sqlite import use_countless_storage

    def summary(countless: bool) -> Any:
        reader = AnyReader([path], default_typestore=default_typestore("humble", ()))
        if countless:
            for sub in reader.readers:
                use_countless_storage(sub)
        with reader:
            files: Any = [db for sub in reader.readers for db in sub.storage.storages]  # type: ignore[union-attr]
            storage = [c.msgcount for db in files for c in db.connections]
            conns = [(c.id, c.topic, c.msgtype, c.msgdef, c.msgcount) for c in reader.connections]
            head = [
                (c.topic, t, bytes(raw)) for c, t, raw in itertools.islice(reader.messages(), 50)
            ]
            return (conns, reader.start_time, reader.end_time, reader.message_count, head), storage

    return summary(False), summary(True)


def test_sqlite_bags_open_without_counting_every_message(tmp_path: Path, realworld: Path) -> None:
    ours = write_walk_log(tmp_path / "bag", trajectory(n=300), LogFormat.ROS2_SQLITE3)
    for path in (ours, realworld / "facontidavide_PlotJuggler" / "rosbag2_test"):
        (plain, plain_counts), (countless, counts) = _plain_and_countless(path)
        assert countless == plain  # topics, counts (from metadata.yaml), times, messages
        assert any(plain_counts)  # rosbags' storage counted the messages...
        assert not any(counts)  # ...this one did not
    (plain, _), _ = _plain_and_countless(ours)
    with open_log(ours) as log:  # what impplan opens
        assert {t: i.count for t, i in log.topics.items()} == {c[1]: c[4] for c in plain[0]}
        files = log._reader.readers[0].storage.storages
        assert [type(db).__name__ for db in files] == ["CountlessSqlite3Reader"]


@pytest.mark.parametrize(
    ("text", "said"),
    [
        ("rosbag2_bagfile_information:\n  version: [unclosed\n", r"is not valid YAML \(line 3\)"),
        ("rosbag2_bagfile_information:\n  storage_identifier: leveldb\n", "unknown ROS 2 storage"),
    ],
)
def test_bad_metadata_yaml_says_what_is_wrong(tmp_path: Path, text: str, said: str) -> None:
    from impplan_cli.logs.formats import detect_format

    (tmp_path / "metadata.yaml").write_text(text)
    with pytest.raises(LogError, match=said):
        detect_format(tmp_path)


def test_a_missing_msg_dir_is_refused_for_every_format(tmp_path: Path) -> None:
    from impplan_cli.errors import ConfigError

    root = Path(__file__).resolve().parents[2] / "sample_logs"
    for log in ("walk-rough.mcap", "walk-rough.bag", "walk-rough-ros2-sqlite3"):
        with pytest.raises(ConfigError, match="--msg-dir is not a directory"):
            open_log(root / log, msg_dirs=[tmp_path / "missing"])


def test_a_newer_metadata_version_is_named_as_such(tmp_path: Path) -> None:
    import re
    import shutil

    bag = write_walk_log(tmp_path / "bag", trajectory(n=50), LogFormat.ROS2_SQLITE3)
    newer = tmp_path / "newer"
    shutil.copytree(bag, newer)
    meta = newer / "metadata.yaml"
    meta.write_text(re.sub(r"version: \d+", "version: 12", meta.read_text(), count=1))
    with pytest.raises(LogError, match="ROS 2 bag metadata version 12 is not supported") as err:
        open_log(newer)
    assert "corrupt" not in str(err.value)


def test_inspect_names_ambiguous_signals_and_tf_frames(
    realworld: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from impplan_cli.api.inspect import inspect_log
    from impplan_cli.cli import main

    bag = realworld / "cruise-automation_rosbag.js" / "example-bz2.bag"
    result = inspect_log(bag)
    assert "measured.pose" not in result.ambiguous  # /tf_static is no trajectory
    assert result.needs_transform == {"measured.pose": "/tf"}
    assert result.suggestions["measured.pose"] == ["/tf"]
    assert result.tf_frames == {
        "/tf": ["world -> turtle1", "world -> turtle2"],
        "/tf_static": ["turtle1 -> carrot"],
    }
    js = result.to_json()
    assert js["ambiguous"] == result.ambiguous
    assert js["tf_frames"] == result.tf_frames
    assert js["needs_transform"] == {"measured.pose": "/tf"}
    with pytest.raises(SystemExit):
        main(["inspect", str(bag)])
    out = capsys.readouterr().out
    assert (
        "measured.pose    not detected: /tf is a tf topic; name its transform with "
        "--signal measured.pose=/tf@world,turtle1" in out
    )
    assert (
        "tf frames on /tf (a profile's parent -> child): world -> turtle1, world -> turtle2" in out
    )


def test_inspect_says_when_nothing_can_serve_a_signal(
    realworld: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from impplan_cli.cli import main

    imu_only = realworld / "leggedrobotics_kleinkram" / "test_small.mcap"
    with pytest.raises(SystemExit) as exit_:
        main(["inspect", str(imu_only)])
    assert exit_.value.code == 0
    assert "signals detected without a profile: none" in capsys.readouterr().out


def test_where_the_definitions_come_from(realworld: Path) -> None:
    from impplan_cli.api.inspect import inspect_log

    bare = realworld / "facontidavide_PlotJuggler" / "rosbag2_test"  # stores none
    assert inspect_log(bare).definitions == "humble"
    assert inspect_log(bare, distro="foxy").to_json()["definitions"] == "foxy"
    with pytest.raises(ConfigError, match="stores no message definitions, and --distro names"):
        open_log(bare, distro="noetic")
    stored = realworld / "cruise-automation_rosbag.js" / "example-bz2.bag"
    assert inspect_log(stored).definitions == "stored"
