"""The vectorised fast path gives bit-identical signals to the library path, or none at all."""

from __future__ import annotations

import struct
from collections.abc import Iterator, Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from impplan_cli.errors import SignalError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.reader import open_log
from impplan_cli.logs.writers import Compression, LogWriter, McapProfile
from impplan_cli.signals import fastpath
from impplan_cli.signals.extract import extract
from impplan_cli.signals.profile import SignalSpec, TimeSource
from impplan_cli.signals.series import Series
from tests.logbuilder import ALL_FORMATS, FORMAT_IDS, trajectory, write_walk_log

T0 = 1_700_000_000_000_000_000
STEP = 2_500_000
FRAMES = ["odom", "", "a", "map_frame_7", "xyz", "world_long_frame_name"]

SPECS = {
    "measured.pose": SignalSpec("/odom"),
    "measured.twist": SignalSpec("/odom", frame="body"),
    "reference.pose": SignalSpec("/ref/pose"),
    "reference.twist": SignalSpec("/ref/twist", frame="world"),
    "gains": SignalSpec("/impedance/gains"),
    "inertia": SignalSpec("/impedance/inertia"),
    "events": SignalSpec("/diagnostics_text"),
}


@pytest.fixture(autouse=True)
def _debug(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fast-path exceptions other than its own give-up signal fail the tests."""
    monkeypatch.setenv("IMPPLAN_DEBUG", "1")


def _small_chunks(log: LogWriter) -> None:
    """Make the writers cut chunks of a few kB, so logs have many chunks."""
    if log.format is LogFormat.MCAP:
        log._writer._Writer__chunk_size = 3000
    elif log.format is LogFormat.ROS1:
        log._writer.chunk_threshold = 3000


def _cut_chunk(log: LogWriter, i: int) -> None:
    if log.format is LogFormat.ROS2_MCAP and i % 7 == 6:
        log._writer.storage.close_chunk()


def write_mixed_log(
    path: Path,
    fmt: LogFormat,
    *,
    mcap_profile: McapProfile = "ros2",
    compression: Compression | None = None,
    n: int = 120,
    seed: int = 1,
    small_chunks: bool = True,
    t0: int = T0,
) -> Path:
    """Odometry, PoseStamped, TwistStamped, two Float64MultiArray and a String topic, interleaved.

    frame_id lengths change from message to message (CDR alignment), a few header
    stamps are zero (log time is used), a few log times repeat on a topic (ties),
    and the gains' layout has dimension labels of changing lengths.
    """
    rng = np.random.default_rng(seed)
    with LogWriter(path, fmt, mcap_profile=mcap_profile, compression=compression) as log:
        if small_chunks:
            _small_chunks(log)
        odom = log.add_topic("/odom", "nav_msgs/msg/Odometry")
        text = log.add_topic("/diagnostics_text", "std_msgs/msg/String")
        pose = log.add_topic("/ref/pose", "geometry_msgs/msg/PoseStamped")
        twist = log.add_topic("/ref/twist", "geometry_msgs/msg/TwistStamped")
        gains = log.add_topic("/impedance/gains", "std_msgs/msg/Float64MultiArray")
        inertia = log.add_topic("/impedance/inertia", "std_msgs/msg/Float64MultiArray")
        dim_type = "std_msgs/msg/MultiArrayDimension"
        for i in range(n):
            t = t0 + STEP * i - (STEP if i % 17 == 5 else 0)  # a repeated log time now and then
            stamp = 0 if i % 23 == 11 else t + 1000
            frame = FRAMES[i % len(FRAMES)]
            child = FRAMES[(i * 5 + 1) % len(FRAMES)]
            p, q, v, w = (
                rng.normal(size=3),
                rng.normal(size=4),
                rng.normal(size=3),
                rng.normal(size=3),
            )
            log.write(odom, t, log.odometry(stamp, frame, child, p, q, v, w))
            log.write(pose, t, log.pose_stamped(stamp, FRAMES[(i + 2) % 6], p + 1, q))
            if i % 9 == 4:
                log.write(text, t, log.string(f"event {'xé日'[i % 3] * (i % 5)}"))
            log.write(twist, t + 7, log.twist_stamped(stamp, FRAMES[(i + 3) % 6], v, w))
            if i % 10 == 0:
                msg = log.float64_array(rng.normal(size=12))
                labels = [log.msg(dim_type, label="k" * (i % 4), size=6, stride=12)] * (i % 3)
                msg.layout.dim = labels
                log.write(gains, t, msg)
                log.write(inertia, t, log.float64_array(rng.uniform(1, 20, size=6)))
            _cut_chunk(log, i)
    return path


def _reference(
    monkeypatch: pytest.MonkeyPatch, log: Any, specs: Mapping[str, SignalSpec], time: TimeSource
) -> dict[str, Series]:
    with monkeypatch.context() as m:
        m.setattr(fastpath, "extract_fast", lambda *a, **k: {})
        return extract(log, specs, time=time)


def assert_identical(a: Series, b: Series) -> None:
    """Same type, and every array field equal bit for bit with the same dtype."""
    assert type(a) is type(b)
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype, f.name
            assert x.shape == y.shape, f.name
            assert np.array_equal(x, y), f.name
            assert x.tobytes() == np.ascontiguousarray(y).tobytes(), f.name
        else:
            assert x == y, f.name


def _logs(
    tmp_path: Path, fmt: LogFormat, profile: McapProfile, comp: Compression | None, **kwargs: Any
) -> Path:
    name = "log.bag" if fmt is LogFormat.ROS1 else ("log.mcap" if fmt is LogFormat.MCAP else "bag")
    return write_mixed_log(tmp_path / name, fmt, mcap_profile=profile, compression=comp, **kwargs)


@pytest.mark.parametrize(("fmt", "profile", "comp"), ALL_FORMATS, ids=FORMAT_IDS)
@pytest.mark.parametrize("time", ["header", "log"])
def test_mixed_log_is_bit_identical(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    fmt: LogFormat,
    profile: McapProfile,
    comp: Compression | None,
    time: TimeSource,
) -> None:
    path = _logs(tmp_path, fmt, profile, comp)
    with open_log(path) as log:
        fast = fastpath.extract_fast(log, SPECS, time=time)
        want = _reference(monkeypatch, log, SPECS, time)
        got = extract(log, SPECS, time=time)
    if profile == "json":
        assert fast == {}  # JSON channels are the library's
    else:
        assert set(fast) == set(SPECS)
    assert set(got) == set(want)
    for key in SPECS:
        assert_identical(got[key], want[key])
        if key in fast:
            assert_identical(fast[key], want[key])


@pytest.mark.parametrize(("fmt", "profile", "comp"), ALL_FORMATS, ids=FORMAT_IDS)
def test_walk_log_poses_and_twists(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    fmt: LogFormat,
    profile: McapProfile,
    comp: Compression | None,
) -> None:
    name = "w.bag" if fmt is LogFormat.ROS1 else ("w.mcap" if fmt is LogFormat.MCAP else "wbag")
    path = write_walk_log(
        tmp_path / name,
        trajectory(300),
        fmt,
        mcap_profile=profile,
        compression=comp,
        measured="pose",
    )
    specs = {
        "measured.pose": SignalSpec("/state/pose"),
        "measured.twist": SignalSpec("/state/twist"),
        "reference.pose": SignalSpec("/base_ref/pose"),
        "reference.twist": SignalSpec("/base_ref/twist"),
    }
    with open_log(path) as log:
        fast = fastpath.extract_fast(log, specs, time="header")
        want = _reference(monkeypatch, log, specs, "header")
    assert set(fast) == (set() if profile == "json" else set(specs))
    for key, series in fast.items():
        assert_identical(series, want[key])


def test_multi_chunk_logs_have_many_chunks(tmp_path: Path) -> None:
    path = write_mixed_log(tmp_path / "m.mcap", LogFormat.MCAP, compression="zstd")
    with open_log(path) as log:
        assert len(log._reader.get_summary().chunk_indexes) > 20
    bag = write_mixed_log(tmp_path / "m.bag", LogFormat.ROS1, compression="bz2")
    with open_log(bag) as log:
        assert len(log._reader.readers[0].chunk_infos) > 20


def test_unrelated_and_unknown_topics_are_left_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _logs(tmp_path, LogFormat.MCAP, "ros2", "lz4")
    specs = {
        "measured.pose": SignalSpec("/odom"),
        "events": SignalSpec("/diagnostics_text"),
        "reference.pose": SignalSpec("/ref/pose", field="pose"),
        "inertia": SignalSpec("/odom", field="pose.covariance"),
    }
    with open_log(path) as log:
        fast = fastpath.extract_fast(log, specs, time="header")
        assert set(fast) == {"measured.pose", "events"}  # field paths are the library's
        got = extract(log, specs, time="header")
        want = _reference(monkeypatch, log, specs, "header")
    for key in specs:
        assert_identical(got[key], want[key])


def _corrupt_values(path: Path, fmt: LogFormat, kind: str) -> Path:
    """A log whose reference pose has a NaN, an infinity or a zero quaternion, or whose
    stamps go backwards."""
    rng = np.random.default_rng(3)
    with LogWriter(path, fmt) as log:
        pose = log.add_topic("/ref/pose", "geometry_msgs/msg/PoseStamped")
        for i in range(50):
            t = T0 + STEP * i
            stamp = t - 10 * STEP if (kind == "backwards" and i == 30) else t
            p = rng.normal(size=3)
            if kind == "nan" and i == 20:
                p[1] = np.nan
            if kind == "inf" and i == 20:
                p[2] = -np.inf
            q = rng.normal(size=4)
            if i == 20 and kind in ("zero", "huge"):
                q = np.zeros(4) if kind == "zero" else np.array([1e200, 1e200, 0.0, 0.0])
            log.write(pose, t, log.pose_stamped(stamp, "odom", p, q))
    return path


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.ROS1, LogFormat.ROS2_SQLITE3])
@pytest.mark.parametrize("kind", ["nan", "inf", "zero", "huge", "backwards"])
def test_bad_values_raise_the_library_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: LogFormat, kind: str
) -> None:
    name = {LogFormat.MCAP: "b.mcap", LogFormat.ROS1: "b.bag"}.get(fmt, "bag")
    path = _corrupt_values(tmp_path / name, fmt, kind)
    specs = {"reference.pose": SignalSpec("/ref/pose")}
    with open_log(path) as log:
        assert fastpath.extract_fast(log, specs, time="header") == {}
        with pytest.raises(SignalError) as fast_err:
            extract(log, specs, time="header")
        with monkeypatch.context() as m:
            m.setattr(fastpath, "extract_fast", lambda *a, **k: {})
            with pytest.raises(SignalError) as lib_err:
                extract(log, specs, time="header")
    assert str(fast_err.value) == str(lib_err.value)
    zero = "orientation of zero (or overflowing) norm"
    want = {"backwards": "backwards", "zero": zero, "huge": zero}.get(kind, "NaN or inf")
    assert want in str(fast_err.value)
    when = f"at t = {STEP * 20 / 1e9:.6f} s ({T0 + STEP * 20} ns)"
    assert when in str(fast_err.value) or kind == "backwards"
    # with log times, backwards header stamps do not matter
    if kind == "backwards":
        with open_log(path) as log:
            assert set(fastpath.extract_fast(log, specs, time="log")) == {"reference.pose"}


def test_changing_vector_length_is_left_to_the_library(tmp_path: Path) -> None:
    with LogWriter(tmp_path / "v.mcap", LogFormat.MCAP) as log:
        gains = log.add_topic("/impedance/gains", "std_msgs/msg/Float64MultiArray")
        for i in range(10):
            log.write(gains, T0 + i, log.float64_array(np.ones(12 if i < 5 else 6)))
    specs = {"gains": SignalSpec("/impedance/gains")}
    with open_log(tmp_path / "v.mcap") as log:
        assert fastpath.extract_fast(log, specs, time="header") == {}
        with pytest.raises(SignalError, match="change length"):
            extract(log, specs)


def test_custom_definition_under_a_standard_name_is_left_to_the_library(tmp_path: Path) -> None:
    """A bag whose PoseStamped is not the standard layout: the fast path must not guess."""
    from mcap.writer import Writer

    path = tmp_path / "custom.mcap"
    text = "std_msgs/Header header\nfloat64 x\n"
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("geometry_msgs/msg/PoseStamped", "ros2msg", text.encode())
        cid = w.register_channel("/ref/pose", "cdr", sid)
        for i in range(5):
            # CDR: encapsulation, stamp, frame_id "m" (length 2 with NUL), pad to 8, x
            data = struct.pack("<4siIi2s6xd", b"\x00\x01\x00\x00", 1, i, 2, b"m\x00", float(i))
            w.add_message(cid, log_time=T0 + i, data=data, publish_time=T0 + i)
        w.finish()
    with open_log(path) as log:
        assert fastpath.layout_for(log, "/ref/pose") is None
        assert fastpath.extract_fast(log, {"reference.pose": SignalSpec("/ref/pose")}) == {}


def _flip_byte(path: Path, at: int) -> None:
    data = bytearray(path.read_bytes())
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))


def test_sqlite_bag_is_not_modified(tmp_path: Path) -> None:
    bag = _logs(tmp_path, LogFormat.ROS2_SQLITE3, "ros2", None)
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in bag.iterdir()}
    with open_log(bag) as log:
        assert set(fastpath.extract_fast(log, SPECS, time="header")) == set(SPECS)
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in bag.iterdir()}
    assert after == before


def _iter_topic_parts(path: Path) -> Iterator[int]:
    with open_log(path) as log:
        for batch in fastpath.batches(log, ["/odom"]):
            yield len(batch.buf)


def test_batches_stream_in_bounded_pieces(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from impplan_cli.logs.fast import batch as fast_batch

    monkeypatch.setattr(fast_batch, "BATCH_BYTES", 10_000)
    monkeypatch.setattr(
        fast_batch.BatchBuilder.__init__, "__kwdefaults__", {"target": 10_000, "major": 0}
    )
    path = _logs(tmp_path, LogFormat.ROS1, "ros1", "lz4", n=400)
    sizes = list(_iter_topic_parts(path))
    assert len(sizes) > 10
    assert max(sizes) < 20_000


def _bursts(path: Path, compression: Compression | None) -> Path:
    """A ROS 1 bag whose chunks hold one topic each, in bursts: /a's chunks have /b's between."""
    rng = np.random.default_rng(5)
    with LogWriter(path, LogFormat.ROS1, compression=compression) as log:
        _small_chunks(log)
        a = log.add_topic("/a", "geometry_msgs/msg/PoseStamped")
        b = log.add_topic("/b", "geometry_msgs/msg/PoseStamped")
        for i in range(600):
            topic = a if (i // 40) % 3 else b  # two bursts of /a, then one of /b
            p, q = rng.normal(size=3), rng.normal(size=4)
            log.write(topic, T0 + STEP * i, log.pose_stamped(T0 + STEP * i, "odom", p, q))
    return path


@pytest.mark.parametrize("batch", [6_000, 40_000, 1 << 24])
@pytest.mark.parametrize("gap", [0, 1 << 16])
def test_ros1_chunks_read_in_runs_are_bit_identical(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, batch: int, gap: int
) -> None:
    """Nearby uncompressed chunks are read in one call, unwanted chunks between them read
    past or sought over; a compressed bag (one chunk at a time) gives the same."""
    from impplan_cli.logs.fast import batch as fast_batch
    from impplan_cli.logs.fast import ros1 as fast_ros1

    monkeypatch.setattr(fast_batch, "BATCH_BYTES", batch)
    monkeypatch.setattr(fast_ros1, "_GAP", gap)
    specs = {"measured.pose": SignalSpec("/a")}
    got = {}
    for comp in (None, "lz4"):
        path = _bursts(tmp_path / f"{comp}.bag", comp)
        with open_log(path) as log:
            reader = log._reader.readers[0]
            wanted = [
                i for i in reader.chunk_infos if reader.connections[0].id in i.connection_counts
            ]
            runs = fast_ros1._groups(reader, wanted)
            assert len(wanted) < len(reader.chunk_infos)  # some chunks are /b's alone
            if comp is None and batch > 6_000:
                assert max(map(len, runs)) > 1
            if comp is None and batch > 40_000:
                assert (len(runs) == 1) == (gap > 0)  # past the gaps, or sought over them
            if comp is not None:
                assert set(map(len, runs)) == {1}
            got[comp] = fastpath.extract_fast(log, specs, time="header")["measured.pose"]
            assert_identical(
                got[comp], _reference(monkeypatch, log, specs, "header")["measured.pose"]
            )
    assert_identical(got[None], got["lz4"])


@pytest.mark.parametrize(("fmt", "profile", "comp"), ALL_FORMATS, ids=FORMAT_IDS)
def test_single_message_and_header_time_choice(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    fmt: LogFormat,
    profile: McapProfile,
    comp: Compression | None,
) -> None:
    path = _logs(tmp_path, fmt, profile, comp, n=1, small_chunks=False)
    specs = {key: spec for key, spec in SPECS.items() if key != "events"}  # none in one step
    with open_log(path) as log:
        for time in ("header", "log"):
            want = _reference(monkeypatch, log, specs, time)  # type: ignore[arg-type]
            for key, series in fastpath.extract_fast(log, specs, time=time).items():  # type: ignore[arg-type]
                assert_identical(series, want[key])


def _two_sources_one_topic(path: Path, fmt: LogFormat) -> Path:
    """One topic fed by two connections (ROS 1) or two channels (MCAP), with tied log times."""
    rng = np.random.default_rng(5)
    with LogWriter(path, fmt) as log:
        _small_chunks(log)
        first = log.add_topic("/ref/pose", "geometry_msgs/msg/PoseStamped")
        if fmt is LogFormat.ROS1:
            conn = log._writer.add_connection(
                "/ref/pose", "geometry_msgs/msg/PoseStamped", typestore=log.typestore, callerid="/b"
            )
            log._handles.append((conn, "geometry_msgs/msg/PoseStamped"))
        else:
            channel, _ = log._handles[first]
            schema_id = log._writer._Writer__channels[channel].schema_id  # type: ignore[attr-defined]
            second = log._writer.register_channel("/ref/pose", "cdr", schema_id)
            log._handles.append((second, "geometry_msgs/msg/PoseStamped"))
        handles = [first, len(log._handles) - 1]
        for i in range(150):
            t = T0 + STEP * (i // 3)  # three messages per log time
            h = handles[(i * 7 // 3) % 2]
            log.write(h, t, log.pose_stamped(t, FRAMES[i % 6], rng.normal(size=3), [0, 0, 0, 1]))
    return path


@pytest.mark.parametrize("fmt", [LogFormat.ROS1, LogFormat.MCAP])
def test_several_sources_on_one_topic_keep_the_library_order(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: LogFormat
) -> None:
    name = "two.bag" if fmt is LogFormat.ROS1 else "two.mcap"
    path = _two_sources_one_topic(tmp_path / name, fmt)
    specs = {"reference.pose": SignalSpec("/ref/pose")}
    with open_log(path) as log:
        assert len(log._connections.get("/ref/pose", [])) == 2 or fmt is LogFormat.MCAP
        fast = fastpath.extract_fast(log, specs, time="log")
        want = _reference(monkeypatch, log, specs, "log")
    assert set(fast) == set(specs)
    assert_identical(fast["reference.pose"], want["reference.pose"])


def _split_bag(tmp_path: Path, fmt: LogFormat) -> Path:
    """A ROS 2 bag of two storage files (as `ros2 bag record --max-bag-size` writes)."""
    import yaml

    halves = []
    for k in range(2):
        path = tmp_path / f"half{k}"
        write_mixed_log(path, fmt, n=60, seed=10 + k, small_chunks=False, t0=T0 + k * 70 * STEP)
        halves.append(path)
    meta_a = yaml.safe_load((halves[0] / "metadata.yaml").read_text())
    meta_b = yaml.safe_load((halves[1] / "metadata.yaml").read_text())
    info_a, info_b = meta_a["rosbag2_bagfile_information"], meta_b["rosbag2_bagfile_information"]
    (file_b,) = info_b["relative_file_paths"]
    renamed = "second_" + file_b
    (halves[1] / file_b).rename(halves[0] / renamed)
    info_a["relative_file_paths"].append(renamed)
    info_a["message_count"] += info_b["message_count"]
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info_b["topics_with_message_count"]
    }
    for topic in info_a["topics_with_message_count"]:
        topic["message_count"] += counts[topic["topic_metadata"]["name"]]
    info_a["files"] = info_a.get("files", []) + info_b.get("files", [])
    (halves[0] / "metadata.yaml").write_text(yaml.safe_dump(meta_a))
    return halves[0]


@pytest.mark.parametrize("fmt", [LogFormat.ROS2_SQLITE3, LogFormat.ROS2_MCAP])
def test_split_bags_read_file_after_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: LogFormat
) -> None:
    bag = _split_bag(tmp_path, fmt)
    with open_log(bag) as log:
        assert len(log._reader.readers[0].storage.storages) == 2
        fast = fastpath.extract_fast(log, SPECS, time="log")
        want = _reference(monkeypatch, log, SPECS, "log")
    assert set(fast) == set(SPECS)
    for key in SPECS:
        assert_identical(fast[key], want[key])
    assert len(want["measured.pose"].t_ns) == 120


def test_sqlite_without_timestamp_index_uses_rows_in_query_order(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sqlite3

    bag = _logs(tmp_path, LogFormat.ROS2_SQLITE3, "ros2", None)
    (db,) = bag.glob("*.db3")
    with sqlite3.connect(db) as con:  # the test's own copy: made to lack the index
        con.execute("DROP INDEX timestamp_idx")
    calls: list[int] = []
    from impplan_cli.logs.fast import sqlite as fast_sqlite

    original = fast_sqlite._batch
    monkeypatch.setattr(fast_sqlite, "_batch", lambda *a: calls.append(1) or original(*a))
    with open_log(bag) as log:
        fast = fastpath.extract_fast(log, SPECS, time="header")
        want = _reference(monkeypatch, log, SPECS, "header")
    assert calls  # the row-by-row reader, not the aggregate one
    assert set(fast) == set(SPECS)
    for key in SPECS:
        assert_identical(fast[key], want[key])


@pytest.mark.parametrize(
    ("fmt", "comp"),
    [
        (LogFormat.MCAP, "none"),  # only the chunk's CRC tells
        (LogFormat.MCAP, "zstd"),
        (LogFormat.MCAP, "lz4"),
        (LogFormat.ROS1, "bz2"),
        (LogFormat.ROS1, "lz4"),
        (LogFormat.ROS2_MCAP, None),
    ],
)
def test_corrupt_chunk_gives_the_library_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: LogFormat, comp: Compression | None
) -> None:
    path = _logs(tmp_path, fmt, "ros1" if fmt is LogFormat.ROS1 else "ros2", comp)
    target = next(path.glob("*.mcap")) if path.is_dir() else path
    size = target.stat().st_size
    _flip_byte(target, size // 3)
    _flip_byte(target, size // 3 + 1)
    outcomes = []
    for use_fast in (True, False):
        with monkeypatch.context() as m:
            if not use_fast:
                m.setattr(fastpath, "extract_fast", lambda *a, **k: {})
            try:
                with open_log(path) as log:
                    got = extract(log, SPECS, time="header")
                outcomes.append(("ok", {k: v.t_ns.tobytes() for k, v in got.items()}))
            except Exception as err:  # compare whatever the library does
                outcomes.append((type(err).__name__, str(err)))
    assert outcomes[0] == outcomes[1]


def test_chunk_crc_is_zlibs() -> None:
    import zlib

    from impplan_cli.logs.fast.mcap import crc32

    data = np.random.default_rng(3).integers(0, 256, 3 << 20, dtype=np.uint8).tobytes()
    for piece in (b"", data[:1], data[:4097], data):
        assert crc32(piece) == zlib.crc32(piece)


def _ros1_bags(tmp_path: Path) -> list[Path]:
    bags = [
        write_mixed_log(tmp_path / f"m_{c}.bag", LogFormat.ROS1, compression=c)
        for c in ("none", "bz2", "lz4")
    ]
    bags.append(_two_sources_one_topic(tmp_path / "two.bag", LogFormat.ROS1))
    return bags


def test_lazy_index_reader_matches_rosbags(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    from impplan_cli.logs.fast.ros1 import lazy_index_reader_class

    lazy_cls = lazy_index_reader_class()
    for bag in _ros1_bags(tmp_path):
        with AnyReader([bag]) as plain:
            lazy = AnyReader([bag])
            lazy.readers = [lazy_cls(bag)]
            with lazy:
                inner = lazy.readers[0]
                assert inner._pending is not None  # nothing built yet
                assert [c[:-1] for c in lazy.connections] == [c[:-1] for c in plain.connections]
                assert inner.chunk_infos == plain.readers[0].chunk_infos
                assert (lazy.start_time, lazy.end_time) == (plain.start_time, plain.end_time)
                assert {k: v[:3] for k, v in lazy.topics.items()} == {
                    k: v[:3] for k, v in plain.topics.items()
                }
                want = [(c.id, t, bytes(d)) for c, t, d in plain.messages()]
                assert [(c.id, t, bytes(d)) for c, t, d in lazy.messages()] == want
                assert inner.indexes == plain.readers[0].indexes
                conns = [c for c in lazy.connections if c.topic == "/ref/pose"]
                got = [(c.id, t) for c, t, _ in lazy.messages(connections=conns)]
                assert got == [(c.id, t) for c, t, _ in plain.messages(connections=conns)]


def test_fast_path_does_not_build_the_lazy_index(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rosbags.highlevel import AnyReader

    from impplan_cli.logs.fast.ros1 import lazy_index_reader_class

    lazy_cls = lazy_index_reader_class()
    original_open = AnyReader.open

    def open_lazily(self: Any) -> None:
        self.readers = [lazy_cls(p) for p in self.paths]
        original_open(self)

    bag = write_mixed_log(tmp_path / "lazy.bag", LogFormat.ROS1, compression="lz4")
    with open_log(bag) as log:
        want = _reference(monkeypatch, log, SPECS, "header")
    monkeypatch.setattr(AnyReader, "open", open_lazily)
    with open_log(bag) as log:
        assert isinstance(log._reader.readers[0], lazy_cls)
        fast = fastpath.extract_fast(log, SPECS, time="header")
        assert log._reader.readers[0]._pending is not None
    assert set(fast) == set(SPECS)
    for key in SPECS:
        assert_identical(fast[key], want[key])


@pytest.mark.parametrize(("fmt", "profile", "comp"), ALL_FORMATS, ids=FORMAT_IDS)
def test_inspect_is_identical_with_bulk_log_times(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    fmt: LogFormat,
    profile: McapProfile,
    comp: Compression | None,
) -> None:
    from impplan_cli.api import inspect as inspect_api

    path = _logs(tmp_path, fmt, profile, comp)
    with open_log(path) as log:
        times = fastpath.topic_log_times(log)
        assert times is not None
        for topic, info in log.topics.items():
            assert times[topic].dtype == np.int64
            want = [m.t_ns for m in log.messages([topic])]
            assert times[topic].tolist() == want
            assert len(want) == info.count
    fast = inspect_api.inspect_log(path).to_json()
    monkeypatch.setattr(inspect_api, "topic_log_times", lambda log: None)
    assert inspect_api.inspect_log(path).to_json() == fast


def test_unexpected_fast_path_errors_fall_back_to_the_library(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _logs(tmp_path, LogFormat.MCAP, "ros2", "zstd")
    monkeypatch.setattr(fastpath, "decode", lambda *a, **k: 1 / 0)
    with open_log(path) as log:
        with pytest.raises(ZeroDivisionError):
            fastpath.extract_fast(log, SPECS, time="header")
        monkeypatch.delenv("IMPPLAN_DEBUG")
        assert fastpath.extract_fast(log, SPECS, time="header") == {}
        assert set(extract(log, SPECS)) == set(SPECS)


def _random_messages(
    enc: str, msgtype: str, n: int, rng: np.random.Generator, *, same_frames: bool
) -> tuple[list[bytes], list[Any]]:
    """``n`` random messages of ``msgtype`` (stamps, frames, values), serialised by rosbags."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if enc == "ros1" else Stores.ROS2_HUMBLE)
    t = store.types
    specials = np.array([0.0, -0.0, 5e-324, -1e308, np.pi])
    datas, objs = [], []
    for i in range(n):
        sec = int(rng.integers(-(2**31), 2**31)) if enc == "cdr" else int(rng.integers(0, 2**31))
        stamp = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(rng.integers(0, 10**9)))
        frame = "f" * (3 if same_frames else int(rng.integers(0, 12)))
        kw: dict[str, Any] = {"stamp": stamp, "frame_id": frame}
        if enc == "ros1":
            kw["seq"] = i
        header = t["std_msgs/msg/Header"](**kw)
        v = rng.normal(size=13)
        v[rng.integers(0, 13)] = specials[i % len(specials)]
        point = t["geometry_msgs/msg/Point"](x=v[0], y=v[1], z=v[2])
        quat = t["geometry_msgs/msg/Quaternion"](x=v[3], y=v[4], z=v[5], w=v[6])
        pose = t["geometry_msgs/msg/Pose"](position=point, orientation=quat)
        vec = t["geometry_msgs/msg/Vector3"]
        twist = t["geometry_msgs/msg/Twist"](linear=vec(*v[7:10]), angular=vec(*v[10:13]))
        if msgtype.endswith("PoseStamped"):
            msg = t[msgtype](header=header, pose=pose)
        elif msgtype.endswith("TwistStamped"):
            msg = t[msgtype](header=header, twist=twist)
        elif msgtype.endswith("Odometry"):
            cov = rng.normal(size=36)
            msg = t[msgtype](
                header=header,
                child_frame_id="c" * (2 if same_frames else int(rng.integers(0, 9))),
                pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
            )
        elif msgtype.endswith("String"):
            msg = t[msgtype](data="".join(rng.choice(list("ab é日\n{}"), int(rng.integers(0, 9)))))
        else:
            dim = t["std_msgs/msg/MultiArrayDimension"]
            dims = [dim(label="l" * int(rng.integers(0, 5)), size=1, stride=1)] * (i % 3)
            layout = t["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0)
            msg = t[msgtype](layout=layout, data=v[:7].copy())
        raw = (
            store.serialize_ros1(msg, msgtype)
            if enc == "ros1"
            else store.serialize_cdr(msg, msgtype)
        )
        datas.append(bytes(raw))
        objs.append(
            store.deserialize_ros1(raw, msgtype)
            if enc == "ros1"
            else store.deserialize_cdr(raw, msgtype)
        )
    return datas, objs


@pytest.mark.parametrize("enc", ["cdr", "ros1"])
@pytest.mark.parametrize(
    "msgtype",
    [
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/TwistStamped",
        "nav_msgs/msg/Odometry",
        "std_msgs/msg/Float64MultiArray",
        "std_msgs/msg/String",
    ],
)
@pytest.mark.parametrize("same_frames", [True, False])
def test_layout_decoder_matches_rosbags_bit_for_bit(
    enc: str, msgtype: str, same_frames: bool
) -> None:
    from impplan_cli.logs.fast.layout import Layout, decode
    from impplan_cli.signals.messages import (
        header_stamp_ns,
        pose_values,
        text_value,
        twist_values,
        vector_values,
    )

    rng = np.random.default_rng(11)
    datas, objs = _random_messages(enc, msgtype, 300, rng, same_frames=same_frames)
    pads = [bytes(int(k)) for k in rng.integers(0, 9, size=len(datas))]
    blob = b"".join(p + d for p, d in zip(pads, datas, strict=True))
    length = np.array([len(d) for d in datas])
    start = np.cumsum([len(p) + len(d) for p, d in zip(pads, datas, strict=True)]) - length
    cols = decode(np.frombuffer(blob, np.uint8), start, length, Layout(msgtype, enc))  # type: ignore[arg-type]
    assert cols is not None
    if cols.stamp_ns is not None:
        assert cols.stamp_ns.tolist() == [header_stamp_ns(m) for m in objs]
    pairs = [(cols.pose, pose_values), (cols.twist, twist_values), (cols.vector, vector_values)]
    for got, values in pairs:
        if got is not None:
            want = np.array([values(m) for m in objs], dtype=np.float64)
            assert got.dtype == np.float64
            assert got.tobytes() == want.tobytes()
    if cols.text is not None:
        assert cols.text.tolist() == [text_value(m) for m in objs]
    # one byte short or three too many: the library decoder would refuse, so must the fast path
    short = decode(np.frombuffer(blob, np.uint8), start, length - 1, Layout(msgtype, enc))  # type: ignore[arg-type]
    assert short is None


def test_progress_is_reported_per_batch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from impplan_cli.logs.fast import mcap as fast_mcap

    monkeypatch.setattr(fast_mcap, "BATCH_BYTES", 5000)
    path = _logs(tmp_path, LogFormat.MCAP, "ros2", "zstd", n=300)
    calls: list[tuple[int, int]] = []
    with open_log(path) as log:
        fast = fastpath.extract_fast(
            log, SPECS, time="header", progress=lambda d, t: calls.append((d, t))
        )
        total = sum(
            log.topics[s.topic].count for s in {s.topic: s for s in SPECS.values()}.values()
        )
    assert set(fast) == set(SPECS)
    assert len(calls) > 5
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)
    assert calls[-1] == (total, total)


@pytest.mark.parametrize(("fmt", "profile", "comp"), ALL_FORMATS, ids=FORMAT_IDS)
def test_messages_written_out_of_time_order_come_out_sorted(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    fmt: LogFormat,
    profile: McapProfile,
    comp: Compression | None,
) -> None:
    """The library sorts by log time; the fast path sorts too (in a second pass for the keys)."""
    rng = np.random.default_rng(8)
    name = "o.bag" if fmt is LogFormat.ROS1 else ("o.mcap" if fmt is LogFormat.MCAP else "obag")
    with LogWriter(tmp_path / name, fmt, mcap_profile=profile, compression=comp) as log:
        _small_chunks(log)
        pose = log.add_topic("/ref/pose", "geometry_msgs/msg/PoseStamped")
        order = rng.permutation(200)
        order[50:60] = order[50]  # and some ties
        for i, k in enumerate(order):
            t = T0 + STEP * int(k)
            log.write(pose, t, log.pose_stamped(t, FRAMES[i % 6], rng.normal(size=3), [0, 0, 0, 1]))
    specs = {"reference.pose": SignalSpec("/ref/pose")}
    calls: list[str] = []
    original = fastpath._order_keys
    monkeypatch.setattr(fastpath, "_order_keys", lambda lg, t: calls.append(t) or original(lg, t))
    with open_log(tmp_path / name) as log:
        fast = fastpath.extract_fast(log, specs, time="header")
        want = _reference(monkeypatch, log, specs, "header")
    if profile == "json":
        assert fast == {}
        return
    assert calls == ["/ref/pose"]
    assert_identical(fast["reference.pose"], want["reference.pose"])


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.ROS2_SQLITE3, LogFormat.ROS2_MCAP])
def test_topic_without_messages_gives_the_library_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: LogFormat
) -> None:
    name = "e.mcap" if fmt is LogFormat.MCAP else "ebag"
    with LogWriter(tmp_path / name, fmt) as log:
        log.add_topic("/odom", "nav_msgs/msg/Odometry")
        pose = log.add_topic("/ref/pose", "geometry_msgs/msg/PoseStamped")
        for i in range(5):
            log.write(pose, T0 + i, log.pose_stamped(T0 + i, "m", [i, 0, 0], [0, 0, 0, 1]))
    specs = {"measured.pose": SignalSpec("/odom"), "reference.pose": SignalSpec("/ref/pose")}
    with open_log(tmp_path / name) as log:
        assert set(fastpath.extract_fast(log, specs, time="header")) == {"reference.pose"}
        with pytest.raises(SignalError, match="no samples") as fast_err:
            extract(log, specs)
        with monkeypatch.context() as m:
            m.setattr(fastpath, "extract_fast", lambda *a, **k: {})
            with pytest.raises(SignalError) as lib_err:
                extract(log, specs)
    assert str(fast_err.value) == str(lib_err.value)


def test_ros1_index_pointing_at_connection_records_is_walked_as_rosbags_does(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """rosbags skips connection records at an indexed offset; the fast path walks them too."""
    import struct as st

    bag = write_mixed_log(tmp_path / "w.bag", LogFormat.ROS1, compression="none")
    with open_log(bag) as log:
        reader = log._reader.readers[0]
        first = reader.chunk_infos[0]
        chunk = reader.chunks[first.pos]
        conn = log._connections["/odom"][0].id
    data = bytearray(bag.read_bytes())
    at = chunk.datapos + chunk.datasize
    for _ in range(len(first.connection_counts)):  # find /odom's index data after the chunk
        (hsize,) = st.unpack_from("<I", data, at)
        header = bytes(data[at + 4 : at + 4 + hsize])
        entries = at + 8 + hsize
        (dsize,) = st.unpack_from("<I", data, at + 4 + hsize)
        if b"conn=" + st.pack("<I", conn) in header:
            st.pack_into("<I", data, entries + 8, 0)  # the first entry now points at offset 0
            break
        at = entries + dsize
    else:
        raise AssertionError("no index data for /odom")
    bag.write_bytes(bytes(data))
    from impplan_cli.logs.fast import ros1 as fast_ros1

    walks: list[int] = []
    original = fast_ros1._walk
    monkeypatch.setattr(fast_ros1, "_walk", lambda *a: walks.append(a[1]) or original(*a))
    with open_log(bag) as log:
        want = _reference(monkeypatch, log, SPECS, "header")
        fast = fastpath.extract_fast(log, SPECS, time="header")
    assert walks == [0]
    assert set(fast) == set(SPECS)
    for key in SPECS:
        assert_identical(fast[key], want[key])


@pytest.mark.parametrize("enc", ["cdr", "ros1"])
def test_string_bytes_the_library_would_not_read_are_left_to_it(enc: str) -> None:
    from impplan_cli.logs.fast.layout import Layout, decode

    def one(raw: bytes) -> Any:
        arr = np.frombuffer(raw, np.uint8)
        return decode(arr, np.array([0]), np.array([len(raw)]), Layout(STRING, enc))  # type: ignore[arg-type]

    head = b"\x00\x01\x00\x00" if enc == "cdr" else b""
    nul = b"\x00" if enc == "cdr" else b""

    def msg(text: bytes, extra: int = 0) -> bytes:
        return head + struct.pack("<I", len(text) + len(nul) + extra) + text + nul

    assert one(msg("héllo".encode())).text.tolist() == ["héllo"]
    assert one(msg(b"\xff\xfe")) is None  # not UTF-8
    assert one(msg(b"abc", extra=1)) is None  # length past the end
    assert one(msg(b"abc") + b"\x00" * 4) is None  # trailing bytes
    assert one(b"\x00\x01") is None  # shorter than its header
    if enc == "cdr":
        assert one(b"\x01\x01\x00\x00" + msg(b"abc")[4:]) is None  # big-endian CDR
        assert one(head + struct.pack("<I", 3) + b"abc") is None  # no terminating NUL


STRING = "std_msgs/msg/String"


@pytest.mark.parametrize("enc", ["cdr", "ros1"])
def test_float64_arrays_without_dimensions_are_read_as_one_column(enc: str) -> None:
    from rosbags.typesys import Stores, get_typestore

    from impplan_cli.logs.fast.layout import FLOAT64_ARRAY, Layout, decode

    store = get_typestore(Stores.ROS1_NOETIC if enc == "ros1" else Stores.ROS2_HUMBLE)
    t = store.types
    rng = np.random.default_rng(12)
    values = rng.normal(size=(200, 12))
    values[::7, 3] = [np.nan, -0.0, 5e-324, np.inf, -np.inf, 1e308, np.pi][0]
    layout = t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    serialize = store.serialize_ros1 if enc == "ros1" else store.serialize_cdr
    datas = [
        bytes(serialize(t[FLOAT64_ARRAY](layout=layout, data=v), FLOAT64_ARRAY)) for v in values
    ]
    blob = np.frombuffer(b"".join(datas), np.uint8)
    length = np.array([len(d) for d in datas])
    start = np.cumsum(length) - length
    cols = decode(blob, start, length, Layout(FLOAT64_ARRAY, enc))  # type: ignore[arg-type]
    assert cols is not None
    assert cols.vector is not None
    assert cols.vector.tobytes() == values.tobytes()
    # A count that disagrees with the size: the library would refuse it, so the fast path does.
    bad = bytearray(b"".join(datas))
    at = int(start[5]) + (12 if enc == "cdr" else 8)
    bad[at : at + 4] = (11).to_bytes(4, "little")
    arr = np.frombuffer(bytes(bad), np.uint8)
    assert decode(arr, start, length, Layout(FLOAT64_ARRAY, enc)) is None  # type: ignore[arg-type]


def _step_log(path: Path, fmt: LogFormat, profile: McapProfile, n: int) -> Path:
    """Gains that hold for runs of samples (and change in one value, or its sign of zero)."""
    rng = np.random.default_rng(4)
    base = rng.normal(size=12)
    with LogWriter(path, fmt, mcap_profile=profile) as log:
        _small_chunks(log)
        gains = log.add_topic("/impedance/gains", "std_msgs/msg/Float64MultiArray")
        for i in range(n):
            values = base.copy()
            values[i // 37 % 12] += i // 37  # runs of 37 samples, across chunk boundaries
            values[11] = -0.0 if i // 53 % 2 else 0.0
            log.write(gains, T0 + STEP * i, log.float64_array(values))
    return path


def _hold(series: Series, t_ns: np.ndarray) -> np.ndarray:
    idx = np.searchsorted(series.t_ns, t_ns, side="right") - 1  # type: ignore[attr-defined]
    return series.values[np.clip(idx, 0, None)]  # type: ignore[attr-defined,no-any-return]


@pytest.mark.parametrize(("fmt", "profile", "comp"), ALL_FORMATS, ids=FORMAT_IDS)
def test_held_signals_keep_the_first_sample_of_each_run(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    fmt: LogFormat,
    profile: McapProfile,
    comp: Compression | None,
) -> None:
    name = "h.bag" if fmt is LogFormat.ROS1 else ("h.mcap" if fmt is LogFormat.MCAP else "hbag")
    n = 500
    path = _step_log(tmp_path / name, fmt, profile, n)
    specs = {"gains": SignalSpec("/impedance/gains")}
    with open_log(path) as log:
        held = extract(log, specs, time="log", held=("gains",))["gains"]
        every = _reference(monkeypatch, log, specs, "log")["gains"]
    full = every.values  # type: ignore[attr-defined]
    first_of_run = np.concatenate([[True], np.any(full[1:] != full[:-1], axis=1)])
    first_of_run[1:] |= np.signbit(full[1:, 11]) != np.signbit(full[:-1, 11])
    if profile == "json":  # the library's: every sample
        assert_identical(held, every)
        return
    assert len(held.t_ns) == int(first_of_run.sum()) < n // 10  # type: ignore[attr-defined]
    np.testing.assert_array_equal(held.t_ns, every.t_ns[first_of_run])  # type: ignore[attr-defined]
    queries = T0 + np.sort(np.random.default_rng(1).integers(-STEP, STEP * (n + 5), 3000))
    got, want = _hold(held, queries), _hold(every, queries)
    assert got.tobytes() == want.tobytes()  # bit for bit, signs of zero included


def test_held_signal_with_stamps_going_back_is_the_library_s(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "back.mcap"
    rng = np.random.default_rng(2)
    with LogWriter(path, LogFormat.MCAP) as log:
        pose = log.add_topic("/ref/pose", "geometry_msgs/msg/PoseStamped")
        for i in range(300):
            stamp = T0 + STEP * (i - 40 if i == 200 else i)  # one header stamp goes back
            log.write(
                pose, T0 + STEP * i, log.pose_stamped(stamp, "m", rng.normal(size=3), [0, 0, 0, 1])
            )
    specs = {"reference.pose": SignalSpec("/ref/pose")}
    with open_log(path) as log, pytest.raises(SignalError, match="backwards"):
        extract(log, specs, time="header", held=("reference.pose",))


@pytest.mark.parametrize("enc", ["cdr", "ros1"])
@pytest.mark.parametrize("labels", [[""], ["joints"], ["k", "axis"], ["é"]])
def test_float64_arrays_of_one_layout_are_read_as_one_column(enc: str, labels: list[str]) -> None:
    """Dimensions the same in every message (as our writers and most publishers make them):
    the numbers sit at one offset; a message whose layout differs is left to the decoder."""
    from rosbags.typesys import Stores, get_typestore

    from impplan_cli.logs.fast import layout as fast_layout
    from impplan_cli.logs.fast.layout import FLOAT64_ARRAY, Layout, decode

    store = get_typestore(Stores.ROS1_NOETIC if enc == "ros1" else Stores.ROS2_HUMBLE)
    t = store.types
    values = np.random.default_rng(13).normal(size=(120, 6))
    serialize = store.serialize_ros1 if enc == "ros1" else store.serialize_cdr

    def message(v: np.ndarray, names: list[str]) -> bytes:
        dims = [t["std_msgs/msg/MultiArrayDimension"](label=x, size=6, stride=6) for x in names]
        layout = t["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0)
        return bytes(serialize(t[FLOAT64_ARRAY](layout=layout, data=v), FLOAT64_ARRAY))

    datas = [message(v, labels) for v in values]
    length = np.array([len(d) for d in datas])
    start = np.cumsum(length) - length
    blob = np.frombuffer(b"".join(datas), np.uint8)
    layout = Layout(FLOAT64_ARRAY, enc)  # type: ignore[arg-type]
    one = fast_layout._decode_fixed_vector(blob, start, int(length[0]), layout, None)
    ascii_only = all(x.isascii() for x in labels)
    assert (
        one is not None
    ) == ascii_only  # (rosbags reads labels as UTF-8; the layout wants ASCII)
    cols = decode(blob, start, length, layout)
    if cols is not None:
        assert cols.vector is not None
        assert cols.vector.tobytes() == values.tobytes()
    # Another label of the same length in one message: not one layout, decoded one by one.
    if labels[0]:
        other = [*labels]
        other[0] = "x" * len(other[0].encode())
        mixed = [*datas[:50], message(values[50], other), *datas[51:]]
        blob = np.frombuffer(b"".join(mixed), np.uint8)
        assert fast_layout._decode_fixed_vector(blob, start, int(length[0]), layout, None) is None
        cols = decode(blob, start, length, layout)
        if cols is not None:
            assert cols.vector is not None
            assert cols.vector.tobytes() == values.tobytes()


@pytest.mark.parametrize("varied", [False, True])  # one size (copied out), or sizes that vary
def test_a_cdr_string_without_its_nul_is_left_to_the_library(varied: bool) -> None:
    from rosbags.typesys import Stores, get_typestore

    from impplan_cli.logs.fast.layout import POSE_STAMPED, Layout, decode

    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types

    def message(frame: str) -> bytes:
        header = t["std_msgs/msg/Header"](t["builtin_interfaces/msg/Time"](1, 2), frame)
        point, quat = t["geometry_msgs/msg/Point"](1, 2, 3), t["geometry_msgs/msg/Quaternion"]
        pose = t["geometry_msgs/msg/Pose"](point, quat(0, 0, 0, 1))
        return bytes(store.serialize_cdr(t[POSE_STAMPED](header, pose), POSE_STAMPED))

    datas = [message("w" * (1 + (i % 5 if varied else 0))) for i in range(80)]
    length = np.array([len(d) for d in datas])
    start = np.cumsum(length) - length
    layout = Layout(POSE_STAMPED, "cdr")
    assert decode(np.frombuffer(b"".join(datas), np.uint8), start, length, layout) is not None
    bad = bytearray(datas[30])
    bad[bad.index(b"w\x00") + 1] = ord("x")  # the length still counts the NUL's place
    with pytest.raises(Exception, match="terminator"):
        store.deserialize_cdr(bytes(bad), POSE_STAMPED)
    datas[30] = bytes(bad)
    assert decode(np.frombuffer(b"".join(datas), np.uint8), start, length, layout) is None


def test_a_schema_the_distributions_store_conflicts_with_is_refused_as_by_the_library(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A ROS 2 MCAP read with --distro noetic: the library cannot register its Header (ROS 1's
    has a sequence number), and the fast path must not read what the library refuses."""
    path = write_walk_log(tmp_path / "w.mcap", trajectory(100), LogFormat.MCAP, extra_topics=False)
    specs = {"measured.pose": SignalSpec("/odom")}
    with open_log(path, distro="noetic") as log:
        assert fastpath.layout_for(log, "/odom") is None
        with pytest.raises(SignalError, match="already present with different definition"):
            extract(log, specs, time="header")
    with open_log(path) as log:  # humble: the schema alone is the standard one
        assert fastpath.layout_for(log, "/odom") is not None


def test_a_standard_mcap_is_read_without_a_distributions_store(tmp_path: Path) -> None:
    import subprocess
    import sys

    path = write_walk_log(tmp_path / "w.mcap", trajectory(100), LogFormat.MCAP)
    code = (
        "import sys\n"
        "from impplan_cli.api.errors import compute_errors\n"
        f"compute_errors({str(path)!r})\n"
        "print(sorted(m for m in sys.modules if m.startswith('rosbags.typesys.stores.')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_ros1_record_with_another_header_size_is_walked() -> None:
    """A record whose header is longer than the template's, with op, conn and time where the
    template has them, is still found by its own header size (its data starts later)."""
    import struct as st

    from impplan_cli.logs.fast import ros1 as fast_ros1

    def field(name: bytes, value: bytes) -> bytes:
        return st.pack("<I", len(name) + 1 + len(value)) + name + b"=" + value

    def record(extra: bytes, data: bytes) -> bytes:
        head = field(b"op", b"\x02") + field(b"conn", st.pack("<I", 3))
        head += field(b"time", st.pack("<II", 5, 7)) + extra
        return st.pack("<I", len(head)) + head + st.pack("<I", len(data)) + data

    plain = record(b"", b"A" * 24)
    longer = record(field(b"x", b"\x00" * 4), b"B" * 24)
    buf = np.frombuffer(plain + longer, np.uint8)
    template = fast_ros1._template(plain, 0)
    offsets = np.array([0, len(plain)], np.int64)
    times = np.full(2, 5 * 1_000_000_000 + 7, np.int64)
    bounds = np.array([[0, len(buf)]], np.int64)
    part = fast_ros1._messages(buf, times, offsets, bounds, [2], 3, 0, {3: template})
    got = [bytes(buf[s : s + n]) for s, n in zip(part.start, part.length, strict=True)]
    assert got == [b"A" * 24, b"B" * 24]
