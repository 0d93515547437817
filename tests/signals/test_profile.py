"""Profiles, detection, field paths, and bad signals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from impplan_cli.api.errors import compute_errors
from impplan_cli.errors import ConfigError, InputError, SignalError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.writers import LogWriter
from impplan_cli.signals.load import load_tracking
from impplan_cli.signals.profile import (
    SIGNAL_KEYS,
    load_profile,
    parse_profile,
    parse_signal_option,
)
from tests.logbuilder import trajectory, write_walk_log


def test_parse_profile_and_errors() -> None:
    prof = parse_profile(
        {
            "measured": {"pose": {"topic": "/odom"}, "twist": {"topic": "/odom", "frame": "body"}},
            "reference": {"pose": "/ref"},
            "gains": {"topic": "/g"},
            "time": "log",
        }
    )
    assert prof.time == "log"
    spec = prof.get("measured.twist")
    assert spec is not None
    assert spec.frame == "body"
    with pytest.raises(ConfigError, match="unknown profile key"):
        parse_profile({"measurd": {}})
    with pytest.raises(ConfigError, match="unknown key in profile entry"):
        parse_profile({"gains": {"topic": "/g", "frame": "body"}})
    with pytest.raises(ConfigError, match="body or world"):
        parse_profile({"measured": {"twist": {"topic": "/t", "frame": "base"}}})
    with pytest.raises(ConfigError, match="header or log"):
        parse_profile({"time": "wall"})
    key, override = parse_signal_option("reference.twist=/ref/twist@body")
    assert key == "reference.twist"
    assert (override.topic, override.frame) == ("/ref/twist", "body")
    with pytest.raises(ConfigError, match="KEY=TOPIC"):
        parse_signal_option("nonsense")


def test_profile_file_with_pose_and_twist_topics(tmp_path: Path) -> None:
    traj = trajectory(120)
    log = write_walk_log(tmp_path / "w.mcap", traj, LogFormat.MCAP, measured="split")
    profile = tmp_path / "p.yaml"
    profile.write_text(
        "measured:\n  pose: {topic: /state/pose}\n  twist: {topic: /state/twist, frame: world}\n"
        "reference:\n  pose: {topic: /base_ref/pose}\n  twist: {topic: /base_ref/twist}\n"
    )
    result = compute_errors(log, profile=profile)
    np.testing.assert_allclose(result.x0_max, np.abs(traj.x).max(axis=0), atol=1e-12)
    np.testing.assert_allclose(result.xdot0_max, np.abs(traj.xdot).max(axis=0), atol=1e-12)
    (tmp_path / "bad.yaml").write_text("measured: [\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_profile(tmp_path / "bad.yaml")


def test_profile_names_a_missing_topic(tmp_path: Path) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(50), LogFormat.MCAP)
    profile = tmp_path / "p.yaml"
    profile.write_text("measured:\n  pose: {topic: /nope}\n")
    with pytest.raises(
        SignalError, match=r"topic not in log \(/nope\); topics are: /base_ref/pose"
    ):
        compute_errors(log, profile=profile)


def test_wrong_type(tmp_path: Path) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(50), LogFormat.MCAP)
    with pytest.raises(SignalError, match=r"wrong type.*std_msgs/msg/String"):
        compute_errors(log, overrides=[parse_signal_option("measured.pose=/diagnostics_text")])


def test_ambiguous_detection_lists_candidates(tmp_path: Path) -> None:
    traj = trajectory(50)
    path = tmp_path / "w.mcap"
    with LogWriter(path, LogFormat.MCAP) as log:
        a = log.add_topic("/state/pose", "geometry_msgs/msg/PoseStamped")
        b = log.add_topic("/mocap/pose", "geometry_msgs/msg/PoseStamped")
        r = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        for i, t in enumerate(traj.t_ns.tolist()):
            for h in (a, b, r):
                log.write(h, t, log.pose_stamped(t, "odom", traj.p_ref[i], traj.q_ref[i]))
    with pytest.raises(SignalError, match=r"several topics.*/mocap/pose, /state/pose"):
        compute_errors(path)
    result = compute_errors(path, overrides=[parse_signal_option("measured.pose=/mocap/pose")])
    assert result.data.source["measured.twist"] == {"derived": "differentiated from measured.pose"}
    np.testing.assert_allclose(result.x0_max, 0.0, atol=1e-15)


def _write_custom(
    path: Path, traj_n: int, *, bad_value: bool = False, backwards: bool = False
) -> None:
    traj = trajectory(traj_n)
    with LogWriter(path, LogFormat.ROS2_SQLITE3) as log:
        from rosbags.typesys import get_types_from_msg

        log.typestore.register(
            get_types_from_msg(
                "std_msgs/Header header\ngeometry_msgs/Pose base_pose\nfloat64[] joints\n",
                "my_robot_msgs/msg/RobotState",
            )
        )
        state = log.add_topic("/robot_state", "my_robot_msgs/msg/RobotState")
        ref = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        for i, t in enumerate(traj.t_ns.tolist()):
            p = list(traj.p_meas[i])
            if bad_value and i == 7:
                p[1] = float("nan")
            stamp = t - 10_000_000 if backwards and i == 5 else t
            msg = log.msg(
                "my_robot_msgs/msg/RobotState",
                header=log.header(stamp, "odom"),
                base_pose=log.pose(p, traj.q_meas[i]),
                joints=np.zeros(12),
            )
            log.write(state, t, msg)
            log.write(ref, t, log.pose_stamped(t, "odom", traj.p_ref[i], traj.q_ref[i]))


def test_custom_message_field_path(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    _write_custom(path, 80)
    profile = tmp_path / "p.yaml"
    profile.write_text(
        "measured:\n  pose: {topic: /robot_state, field: base_pose}\n"
        "reference:\n  pose: {topic: /base_ref/pose}\n"
    )
    data = load_tracking(path, profile=profile)
    traj = trajectory(80)
    np.testing.assert_allclose(data.x[:, :3], traj.x[:, :3], atol=1e-12)
    profile.write_text(
        "measured:\n  pose: {topic: /robot_state, field: base.pose}\n"
        "reference:\n  pose: {topic: /base_ref/pose}\n"
    )
    with pytest.raises(SignalError, match=r"field base.pose not found") as err:
        load_tracking(path, profile=profile)
    assert "the fields there are header, base_pose, joints" in str(err.value)
    profile.write_text(
        "measured:\n  pose: {topic: /robot_state, field: base_pose.posn}\n"
        "reference:\n  pose: {topic: /base_ref/pose}\n"
    )
    with pytest.raises(SignalError, match=r"the fields there are position, orientation"):
        load_tracking(path, profile=profile)


def test_nan_and_backwards_stamps(tmp_path: Path) -> None:
    profile = tmp_path / "p.yaml"
    profile.write_text(
        "measured:\n  pose: {topic: /robot_state, field: base_pose}\n"
        "reference:\n  pose: {topic: /base_ref/pose}\n"
    )
    _write_custom(tmp_path / "nan", 30, bad_value=True)
    with pytest.raises(SignalError, match="NaN or inf"):
        load_tracking(tmp_path / "nan", profile=profile)
    _write_custom(tmp_path / "back", 30, backwards=True)
    with pytest.raises(SignalError, match="timestamps go backwards"):
        load_tracking(tmp_path / "back", profile=profile)
    # With the log's receive times the same log reads.
    profile.write_text(profile.read_text() + "time: log\n")
    assert len(load_tracking(tmp_path / "back", profile=profile).t) == 30


def test_empty_window_and_gaps(tmp_path: Path) -> None:
    traj = trajectory(400)
    keep = np.ones(400, dtype=bool)
    keep[100:140] = False  # a 0.1 s hole in the measured stream
    path = tmp_path / "gap.mcap"
    with LogWriter(path, LogFormat.MCAP) as log:
        odom = log.add_topic("/odom", "nav_msgs/msg/Odometry")
        ref = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        for i, t in enumerate(traj.t_ns.tolist()):
            if keep[i]:
                log.write(
                    odom,
                    t,
                    log.odometry(t, "o", "b", traj.p_meas[i], traj.q_meas[i], [0, 0, 0], [0, 0, 0]),
                )
            if not 200 <= i < 260:
                log.write(ref, t, log.pose_stamped(t, "o", traj.p_ref[i], traj.q_ref[i]))
    result = compute_errors(path)
    gaps = {g.signal: g for g in result.data.gaps}
    assert gaps["measured.pose"].t0 == pytest.approx(99 / 400)
    assert gaps["reference.pose"].duration == pytest.approx(61 / 400)
    t = result.data.t
    inside = (t > 199 / 400) & (t < 260 / 400)
    assert inside.sum() == 60
    assert not result.data.valid[inside].any()
    # The reference twist is differentiated from the reference pose, so the two samples at the
    # edges of its gap (whose central differences span it) are excluded too.
    assert result.data.source["reference.twist"]["derived"].startswith("differentiated")
    assert result.maxima.samples == 360 - 60 - 2
    with pytest.raises(SignalError, match="empty window"):
        compute_errors(path, start_s=50.0, end_s=60.0)
    with pytest.raises(ConfigError, match="after --start"):
        compute_errors(path, start_s=0.5, end_s=0.2)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("inertia: {topic: /base_ref/pose}\n", "wrong type for the inertia signal"),
        (
            "measured:\n  pose: {topic: /odom, parent: world, child: base}\n",
            "parent: and child: apply to tf topics only, and /odom is not one",
        ),
    ],
)
def test_entries_errors_does_not_read_are_checked_too(
    tmp_path: Path, text: str, message: str
) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(50), LogFormat.MCAP)
    profile = tmp_path / "p.yaml"
    profile.write_text(text)
    with pytest.raises(SignalError, match=message):
        compute_errors(log, profile=profile)


def test_entries_a_command_does_not_need_may_name_absent_topics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """One robot profile serves walking and identification logs: errors warns about the events
    topic a walking log lacks; identify, which needs it, refuses the log."""
    from impplan_cli.api.identify import identify
    from impplan_cli.cli import main

    log = write_walk_log(tmp_path / "w.mcap", trajectory(50), LogFormat.MCAP)
    profile = tmp_path / "p.yaml"
    profile.write_text("gains: {topic: /nope}\nevents: {topic: /experiment/event}\n")
    result = compute_errors(log, profile=profile)
    assert result.data.source["events"] == {
        "topic": "/experiment/event",
        "derived": "profile",
        "not_in_log": True,
    }
    assert [w for w in result.warnings if "not needed here" in w] == [
        "the profile's gains entry names /nope, which this log does not have (not needed here)",
        "the profile's events entry names /experiment/event, which this log does not have "
        "(not needed here)",
    ]
    with pytest.raises(SystemExit) as exit_:
        main(["errors", str(log), "--profile", str(profile)])
    assert exit_.value.code == 0
    assert "names /experiment/event, which this log does not have" in capsys.readouterr().err
    with pytest.raises(SignalError, match=r"topic not in log \(/nope\)"):
        identify(log, profile=profile)
    # A --signal names its topic on purpose: a missing one stays an error.
    with pytest.raises(SignalError, match=r"topic not in log \(/impedance/gainz\)"):
        compute_errors(log, overrides=[parse_signal_option("gains=/impedance/gainz")])


def test_plan_and_replay_do_without_the_events_topic_a_walking_log_lacks(tmp_path: Path) -> None:
    """The shared profile of docs/profiles.md names the events topic of identification logs:
    plan --inertia-log (events only for bounds events) and replay (events only mark the
    report) note it on a walking log, as errors does; --bounds LOG, which needs them, refuses."""
    from impplan_cli.api.plan import plan
    from impplan_cli.api.plan.options import LogOptions
    from impplan_cli.api.replay import replay_log
    from impplan_cli.api.simulate import simulate

    log = tmp_path / "walk.mcap"
    simulate("walk-rough", log, duration_s=1.0)
    profile = tmp_path / "p.yaml"
    profile.write_text(
        "inertia: {topic: /impedance/inertia}\ngains: {topic: /impedance/gains}\n"
        "events: {topic: /experiment/event}\n"
    )
    note = (
        "the profile's events entry names /experiment/event, which this log does not have "
        "(not needed here)"
    )
    six = {
        "x0_max": [0.02, 0.015, 0.007, 0.015, 0.01, 0.01],
        "xdot0_max": [0.2, 0.14, 0.07, 0.4, 0.14, 0.14],
        "b": [0.04, 0.04, 0.04, 0.5236, 0.5236, 0.5236],
    }
    options = LogOptions(profile=profile)
    planned = plan(inertia_log=log, log_options=options, **six)  # type: ignore[arg-type]
    assert f"walk.mcap: {note}" in planned.warnings
    assert len(planned.schedule.t) > 1  # the inertia was read from the log
    replayed = replay_log(log, planned.schedule, profile=profile)
    assert note in replayed.warnings
    assert replayed.data.source["events"]["not_in_log"] is True
    with pytest.raises(SignalError, match=r"topic not in log \(/experiment/event\)"):
        plan(
            x0_max=six["x0_max"],
            xdot0_max=six["xdot0_max"],
            inertia_log=log,
            bounds=log,
            log_options=options,
        )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("measured.pose=/odom:", "a field after ':'"),
        ("measured.pose=:pose", "needs a topic"),
        ("inertia=/m@body", r"a frame \(@...\) applies to twists and tf poses only"),
        ("measured.pose=/tf@world", r"a frame \(@world\) applies to twists only"),
        ("measured.pose=/tf@world,", "must be TOPIC@PARENT,CHILD"),
        ("measured.pose=@world,base", "must be TOPIC@PARENT,CHILD"),
        ("measured.pose=/tf@a,b,c", "must be TOPIC@PARENT,CHILD"),
        ("measured.pose=/odom@body", r"a frame \(@body\) applies to twists only"),
        ("measured.pose=/state:pose@body", r"e\.g\. measured\.pose=/state:pose \(a pose on a tf"),
        ("measured.twist=/tf@odom,base", "a twist is not read from a tf transform"),
        ("measured.twist=/tf@odom,base", r"give the transform as measured\.pose=/tf@odom,base"),
        ("measured.pose=/tf:transforms@odom,base", "names a tf transform, which takes no field"),
    ],
)
def test_bad_signal_options(text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_signal_option(text)


def test_a_tf_transform_on_the_command_line() -> None:
    key, spec = parse_signal_option("reference.pose=/tf@ world , turtle2")
    assert (key, spec.topic, spec.parent, spec.child, spec.field) == (
        "reference.pose",
        "/tf",
        "world",
        "turtle2",
        None,
    )


def test_a_signal_given_twice_is_refused(tmp_path: Path) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(50), LogFormat.MCAP)
    twice = [parse_signal_option("measured.pose=/odom"), parse_signal_option("measured.pose=/x")]
    with pytest.raises(ConfigError, match=r"--signal measured\.pose is given twice"):
        compute_errors(log, overrides=twice)


def test_a_tf_pair_that_is_not_there_lists_the_pairs_that_are(
    tmp_path: Path, realworld: Path
) -> None:
    bag = realworld / "cruise-automation_rosbag.js" / "example-bz2.bag"
    profile = tmp_path / "tf.yaml"
    profile.write_text(
        "measured:\n  pose: {topic: /tf, parent: world, child: turtle9}\n"
        "reference:\n  pose: {topic: /tf, parent: world, child: turtle2}\n"
    )
    with pytest.raises(SignalError, match=r"no transform world -> turtle9") as err:
        compute_errors(bag, profile=profile)
    assert "it holds world -> turtle1, world -> turtle2" in str(err.value)
    profile.write_text(profile.read_text().replace("turtle9", "turtle1"))
    result = compute_errors(bag, profile=profile)
    assert result.maxima.samples > 0
    given = [
        parse_signal_option("measured.pose=/tf@world,turtle1"),
        parse_signal_option("reference.pose=/tf@/world,turtle2"),  # ROS 1's leading slash
    ]
    same = compute_errors(bag, overrides=given)
    assert same.to_json()["x0_max"] == result.to_json()["x0_max"]


def test_a_tf_topic_without_its_transform_lists_its_pairs(realworld: Path) -> None:
    bag = realworld / "cruise-automation_rosbag.js" / "example-bz2.bag"
    ref = parse_signal_option("reference.pose=/tf@world,turtle2")
    with pytest.raises(SignalError, match=r"one candidate is /tf, a tf topic") as err:
        compute_errors(bag, overrides=[ref])  # detection: /tf_static is not a candidate
    text = str(err.value)
    assert "pairs on /tf: world -> turtle1, world -> turtle2" in text
    assert "--signal measured.pose=/tf@world,turtle1" in text
    named = parse_signal_option("measured.pose=/tf")
    with pytest.raises(SignalError, match=r"on /tf needs parent and child frames") as err:
        compute_errors(bag, overrides=[named, ref])
    assert "pairs on /tf: world -> turtle1, world -> turtle2" in str(err.value)


def test_a_field_path_to_the_wrong_thing_names_its_type(tmp_path: Path) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(50), LogFormat.MCAP)
    spec = parse_signal_option("measured.pose=/odom:pose.pose.position")
    with pytest.raises(SignalError, match=r"have no pose for the measured\.pose signal") as err:
        compute_errors(log, overrides=[spec])
    assert "field pose.pose.position is a geometry_msgs/msg/Point, which holds none" in str(
        err.value
    )
    assert "__" not in str(err.value)


def test_an_odometry_twist_is_not_paired_with_another_topics_pose(tmp_path: Path) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(50), LogFormat.MCAP)
    swapped = [  # the measured pose from a PoseStamped topic, not from /odom
        parse_signal_option("measured.pose=/base_ref/pose"),
        parse_signal_option("reference.pose=/odom"),
    ]
    result = compute_errors(log, overrides=swapped)
    assert result.data.source["measured.twist"] == {"derived": "differentiated from measured.pose"}
    detected = compute_errors(log)  # /odom's pose: then its own twist
    assert detected.data.source["measured.twist"]["topic"] == "/odom"


def test_a_twist_given_without_a_frame_is_world_and_says_so(tmp_path: Path) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(50), LogFormat.MCAP)
    given = parse_signal_option("reference.twist=/base_ref/twist")
    result = compute_errors(log, overrides=[given])
    assert result.data.source["reference.twist"]["frame"] == "world"
    odom = compute_errors(log, overrides=[parse_signal_option("measured.twist=/odom")])
    assert odom.data.source["measured.twist"]["frame"] == "body"


def test_the_same_signal_as_measured_and_reference_is_refused(tmp_path: Path) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(50), LogFormat.MCAP)
    same = [parse_signal_option("reference.pose=/odom")]
    with pytest.raises(ConfigError, match="the same signal, so every error is zero"):
        compute_errors(log, overrides=same)
    other_field = [  # one topic, two fields of it: fine
        parse_signal_option("measured.pose=/odom:pose.pose"),
        parse_signal_option("reference.pose=/odom"),
    ]
    assert compute_errors(log, overrides=other_field).maxima.samples == 50


def test_a_ros1_message_type_is_named_as_ros_names_it(realworld: Path) -> None:
    """mcap's ROS 1 decoder builds classes called ``_geometry_msgs__Quaternion``."""
    log = realworld / "leggedrobotics_kleinkram" / "test_small.mcap"
    specs = [
        parse_signal_option("measured.pose=/sensors/imu:orientation"),
        parse_signal_option("reference.pose=/sensors/imu:angular_velocity"),
    ]
    with pytest.raises(SignalError, match="have no pose") as err:
        compute_errors(log, overrides=specs)
    assert "is a geometry_msgs/msg/Quaternion, which holds none" in str(err.value)


def test_same_signal_spelt_two_ways(tmp_path: Path, realworld: Path) -> None:
    bag = realworld / "cruise-automation_rosbag.js" / "example-bz2.bag"
    slashes = [
        parse_signal_option("measured.pose=/tf@/world,/turtle1"),
        parse_signal_option("reference.pose=/tf@world,turtle1"),
    ]
    with pytest.raises(ConfigError, match="the same signal"):
        compute_errors(bag, overrides=slashes)
    log = write_walk_log(tmp_path / "w.mcap", trajectory(50), LogFormat.MCAP)
    # /odom's pose by a field path: not caught by name, but by the numbers
    result = compute_errors(log, overrides=[parse_signal_option("reference.pose=/odom:pose.pose")])
    assert result.warnings[-1].startswith("every position and orientation error is zero")
    assert not any("is zero" in w for w in compute_errors(log).warnings)


@settings(max_examples=300, deadline=None)
@given(
    key=st.sampled_from(SIGNAL_KEYS),
    rest=st.text(st.sampled_from(list("/@:,=. abtfodmx_0")), max_size=20),
)
def test_any_signal_option_parses_or_is_one_config_error(key: str, rest: str) -> None:
    """Whatever is typed after KEY=, the parser gives a spec or a ConfigError, never a crash."""
    try:
        got, spec = parse_signal_option(f"{key}={rest}")
    except ConfigError:
        return
    assert got == key
    assert spec.topic


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (b"", "the profile is empty"),
        (b"# only a comment\n", "the profile is empty"),
        (b"\x00\xff\xfe", "cannot read the file (not UTF-8 text)"),
        (
            b"measured:\n  pose: /odom\nmeasured:\n  pose: /other\n",
            "line 3: the key 'measured' is given twice",
        ),
        (b"measured: {pose: /odom, pose: /x}\n", "line 1: the key 'pose' is given twice"),
        (b"measured:\n  pose: {topic: /odom, field: ''}\n", "field must be a non-empty text"),
        (b"measured:\n  pose: {topic: /odom, field: 3}\n", "field must be a non-empty text"),
        (b"measured:\n  pose: {topic: ' '}\n", "has an empty topic"),
        (b"measured:\n  pose: {topic: /tf, parent: '', child: b}\n", "parent must be a non-empty"),
        (b"measured: {pose: [\n", "profile is not valid YAML (line 2:"),
    ],
)
def test_bad_profile_files(tmp_path: Path, text: bytes, message: str) -> None:
    path = tmp_path / "p.yaml"
    path.write_bytes(text)
    with pytest.raises((ConfigError, InputError)) as err:
        load_profile(path)
    assert message in str(err.value)
    assert str(path) in str(err.value)


def test_inspect_finds_the_poses_in_a_custom_type(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A custom type's poses and twists are listed by field path, and a --signal that names
    the topic without one says which field to give."""
    from impplan_cli.api.inspect import inspect_log
    from impplan_cli.logs.reader import Log
    from tests.clirun import run_cli as run

    path = tmp_path / "bag"
    _write_custom(path, 30)
    result = inspect_log(path)
    assert result.fields == {"/robot_state": {"pose": ["base_pose"]}}
    assert result.to_json()["fields"] == result.fields
    code, out, _ = run(["inspect", str(path)], capsys)
    assert code == 0
    assert "pose at :base_pose" in out
    assert "--signal measured.pose=/robot_state:base_pose" in out
    with pytest.raises(SignalError) as err:
        load_tracking(path, overrides=[parse_signal_option("measured.pose=/robot_state")])
    text = str(err.value)
    assert "its messages hold a pose at field base_pose" in text
    assert "--signal measured.pose=/robot_state:base_pose, or field: base_pose" in text
    # Without its definition a custom topic is said to be undecodable.
    real = Log.decode

    def no_definition(self: Log, topic: str, data: bytes) -> object:
        if topic == "/robot_state":
            raise KeyError("my_robot_msgs/msg/RobotState")
        return real(self, topic, data)

    monkeypatch.setattr(Log, "decode", no_definition)
    result = inspect_log(path)
    assert result.undecodable == ("/robot_state",)
    assert result.fields == {}
    code, out, _ = run(["inspect", str(path)], capsys)
    assert "cannot decode /robot_state: no definition" in out
    assert "--msg-dir" in out


def test_entries_a_command_does_not_read_are_checked_on_their_first_message(
    tmp_path: Path,
) -> None:
    """A wrong field path, or a vector of the wrong width, in an entry `errors` does not read
    shows in `errors`, not later in `replay` or `plan`."""
    path = tmp_path / "bag"
    _write_custom(path, 30)
    base = (
        "measured:\n  pose: {topic: /robot_state, field: base_pose}\n"
        "reference:\n  pose: /base_ref/pose\n"
    )
    profile = tmp_path / "p.yaml"
    for extra, message in (
        ("gains: {topic: /robot_state, field: joint}\n", "field joint not found"),
        ("gains: {topic: /robot_state, field: base_pose}\n", "have no vector for the gains"),
        ("inertia: {topic: /robot_state, field: joints}\n", "has 12 values per message, not 6"),
    ):
        profile.write_text(base + extra)
        with pytest.raises(SignalError, match=message):
            compute_errors(path, profile=profile)
    profile.write_text(base + "gains: {topic: /robot_state, field: joints}\n")
    assert compute_errors(path, profile=profile).x0_max.shape == (6,)  # a right entry passes


def test_a_vector_read_with_the_wrong_width_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    _write_custom(path, 30)
    profile = tmp_path / "p.yaml"
    profile.write_text(
        "measured:\n  pose: {topic: /robot_state, field: base_pose}\n"
        "reference:\n  pose: /base_ref/pose\n"
        "inertia: {topic: /robot_state, field: joints}\n"
    )
    with pytest.raises(SignalError, match="the inertia signal on /robot_state has 12 values"):
        load_tracking(path, profile=profile)  # reads the inertia (replay does)


def test_msg_dir_messages_name_the_missing_definition(tmp_path: Path) -> None:
    """A bag without stored definitions: a --msg-dir without the type, or whose .msg file uses a
    type none defines, says which definition is missing."""
    import sqlite3

    path = tmp_path / "bag"
    _write_custom(path, 30)
    db = next(path.glob("*.db3"))
    with sqlite3.connect(db) as conn:
        conn.execute("delete from message_definitions")
    empty = tmp_path / "empty"
    empty.mkdir()
    spec = [parse_signal_option("measured.pose=/robot_state:base_pose")]
    with pytest.raises(SignalError) as err:
        load_tracking(path, overrides=spec, msg_dirs=[empty])
    assert f"no --msg-dir folder ({empty}) defines my_robot_msgs/msg/RobotState" in str(err.value)
    assert "add my_robot_msgs/msg/RobotState.msg to one" in str(err.value)
    msgs = tmp_path / "msgs" / "my_robot_msgs" / "msg"
    msgs.mkdir(parents=True)
    (msgs / "RobotState.msg").write_text(
        "std_msgs/Header header\ngeometry_msgs/Pose base_pose\nmy_robot_msgs/Joints joints\n"
    )
    with pytest.raises(SignalError) as err:
        load_tracking(path, overrides=spec, msg_dirs=[tmp_path / "msgs"])
    assert "defines my_robot_msgs/msg/Joints, which my_robot_msgs/msg/RobotState uses" in str(
        err.value
    )
    (msgs / "RobotState.msg").write_text(
        "std_msgs/Header header\ngeometry_msgs/Pose base_pose\nfloat64[] joints\n"
    )
    assert len(load_tracking(path, overrides=spec, msg_dirs=[tmp_path / "msgs"]).t) == 30


def test_an_acceleration_is_not_offered_as_a_twist(tmp_path: Path) -> None:
    from impplan_cli.api.inspect import inspect_log

    path = tmp_path / "accel.mcap"
    with LogWriter(path, LogFormat.MCAP) as log:
        topic = log.add_topic("/accel", "geometry_msgs/msg/AccelStamped")
        v = log.msg("geometry_msgs/msg/Vector3", x=0.0, y=0.0, z=9.8)
        accel = log.msg("geometry_msgs/msg/Accel", linear=v, angular=v)
        for i in range(3):
            t = 1_700_000_000_000_000_000 + i * 2_500_000
            log.write(
                topic,
                t,
                log.msg("geometry_msgs/msg/AccelStamped", header=log.header(t, "b"), accel=accel),
            )
    assert inspect_log(path).fields == {}


def test_an_optional_vector_of_the_wrong_width_is_not_checked(tmp_path: Path) -> None:
    """identify given --trials needs no gains: a detected gains topic of another width is
    no error there."""
    traj = trajectory(40)
    with LogWriter(tmp_path / "g.mcap", LogFormat.MCAP) as log:
        odom = log.add_topic("/odom", "nav_msgs/msg/Odometry")
        ref = log.add_topic("/base_ref/pose", "geometry_msgs/msg/PoseStamped")
        gains = log.add_topic("/impedance/gains", "std_msgs/msg/Float64MultiArray")
        zero = [0.0, 0.0, 0.0]
        for i, t in enumerate(traj.t_ns.tolist()):
            log.write(
                odom, t, log.odometry(t, "o", "b", traj.p_meas[i], traj.q_meas[i], zero, zero)
            )
            log.write(ref, t, log.pose_stamped(t, "o", traj.p_ref[i], traj.q_ref[i]))
            log.write(gains, t, log.float64_array([1.0] * 24))
    load_tracking(tmp_path / "g.mcap", extras=("gains",), optional=("gains",))
    with pytest.raises(SignalError, match="has 24 values per message, not 12"):
        load_tracking(tmp_path / "g.mcap", extras=("gains",))
