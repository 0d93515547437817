"""Logs that are not whole, built with the real writers and cut: what is read is exactly the
complete prefix, the errors equal those of that prefix, the input is never changed, and
``strict`` refuses them."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.errors import compute_errors
from impplan_cli.api.inspect import inspect_log
from impplan_cli.errors import LogError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.reader import RawMessage, open_log
from impplan_cli.logs.recover.ros2 import storage_files
from impplan_cli.logs.writers import LogWriter
from impplan_cli.signals import fastpath
from tests.filedigest import files_digest
from tests.logbuilder import trajectory, write_walk_log

TOPICS = {
    "/odom": "nav_msgs/msg/Odometry",
    "/base_ref/pose": "geometry_msgs/msg/PoseStamped",
    "/base_ref/twist": "geometry_msgs/msg/TwistStamped",
    "/diagnostics_text": "std_msgs/msg/String",
}


def _messages(path: Path, **kw: bool) -> tuple[list[RawMessage], list[str]]:
    with open_log(path, **kw) as log:
        return list(log.messages()), [r.note for r in log.recovered]


def _chunk_ends(path: Path, fmt: LogFormat) -> list[int]:
    """Per message of a whole log (in the order it is read), where its chunk's record ends."""
    import heapq

    with open_log(path) as log:
        if fmt is LogFormat.MCAP:
            from mcap.data_stream import ReadDataStream
            from mcap.records import Chunk, Message
            from mcap.stream_reader import breakup_chunk

            summary = log._reader.get_summary()
            keyed = []
            with path.open("rb") as f:
                for ci in summary.chunk_indexes:
                    f.seek(ci.chunk_start_offset + 9)
                    records = breakup_chunk(Chunk.read(ReadDataStream(f)))
                    end = ci.chunk_start_offset + ci.chunk_length
                    for k, r in enumerate(records):
                        if isinstance(r, Message):
                            keyed.append((r.log_time, ci.chunk_start_offset, k, end))
            return [end for *_, end in sorted(keyed)]
        reader = log._reader.readers[0]
        ends = {p: c.datapos + c.datasize for p, c in reader.chunks.items()}
        merged = heapq.merge(*(reader.indexes[c.id] for c in reader.connections))
        return [ends[e.chunk_pos] for e in merged]


def _complete(full: list[RawMessage], ends: list[int], cut: int) -> list[RawMessage]:
    """The messages whose chunks end at or before ``cut``, in the order they are read."""
    assert len(full) == len(ends)
    return [m for m, end in zip(full, ends, strict=True) if end <= cut]


def _write_prefix(path: Path, fmt: LogFormat, messages: list[RawMessage]) -> Path:
    """A whole log of ``messages`` (their bytes as read), written by the real writers."""
    with LogWriter(path, fmt) as log:
        handles = {t: log.add_topic(t, msgtype) for t, msgtype in TOPICS.items()}
        for msg in messages:
            log.write_raw(handles[msg.topic], msg.t_ns, msg.data)
    return path


def _errors_json(path: Path) -> dict[str, object]:
    out = compute_errors(path).to_json()
    for key in ("log", "warnings", "recovered"):
        out.pop(key)
    return out


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory) -> dict[LogFormat, Path]:
    """A walking log per format, in chunks of 16 kB: many chunks to cut between."""
    work = tmp_path_factory.mktemp("whole")
    traj = trajectory(1200)
    return {
        fmt: write_walk_log(work / f"walk{ext}", traj, fmt, compression=comp, chunk_bytes=16384)
        for fmt, ext, comp in [(LogFormat.MCAP, ".mcap", None), (LogFormat.ROS1, ".bag", "lz4")]
    }


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.ROS1])
def test_cut_anywhere_reads_the_complete_prefix(
    tmp_path: Path, whole: dict[LogFormat, Path], fmt: LogFormat
) -> None:
    good = whole[fmt]
    data = good.read_bytes()
    full, _ = _messages(good)
    ends = _chunk_ends(good, fmt)
    assert len(set(ends)) > 20
    for frac in np.linspace(0.05, 0.999, 15):
        cut = int(len(data) * frac)
        bad = tmp_path / f"cut{cut}{good.suffix}"
        bad.write_bytes(data[:cut])
        before = files_digest(bad)
        expected = _complete(full, ends, cut)
        if not expected:
            with pytest.raises(LogError, match="no messages"):
                open_log(bad)
            continue
        got, notes = _messages(bad)
        assert got == expected, f"cut at {cut}"
        assert got == full[: len(got)]  # (chunks in time order: a prefix of the whole log)
        (note,) = notes
        assert f"read {len(expected):,} messages by scanning".replace(",", " ") in note
        assert "up to t = " in note
        assert files_digest(bad) == before  # never modified
        with pytest.raises(LogError, match=r"--strict|truncated or corrupt"):
            open_log(bad, strict=True)


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.ROS1])
def test_errors_of_a_cut_log_are_those_of_its_prefix(
    tmp_path: Path, whole: dict[LogFormat, Path], fmt: LogFormat, monkeypatch: pytest.MonkeyPatch
) -> None:
    data = whole[fmt].read_bytes()
    bad = tmp_path / f"cut{whole[fmt].suffix}"
    bad.write_bytes(data[: int(len(data) * 0.7)])
    got, _ = _messages(bad)
    prefix = _write_prefix(tmp_path / f"prefix{whole[fmt].suffix}", fmt, got)
    fast = _errors_json(bad)
    assert fast == _errors_json(prefix)
    result = compute_errors(bad)
    assert result.warnings[0].startswith("truncated (cut short at byte")
    (entry,) = result.to_json()["recovered"]
    assert entry["kind"] == "truncated"
    assert entry["messages"] == len(got)
    monkeypatch.setattr(fastpath, "extract_fast", lambda *a, **k: {})  # the library path
    assert _errors_json(bad) == fast


def _unclose_ros1(src: Path, dst: Path) -> None:
    """A ROS 1 bag as its recorder leaves it when killed: index_pos 0, no index records."""
    data = bytearray(src.read_bytes())
    at = data.index(b"index_pos=") + len("index_pos=")
    (index_pos,) = struct.unpack_from("<Q", data, at)
    struct.pack_into("<Q", data, at, 0)
    dst.write_bytes(bytes(data[:index_pos]))


def test_ros1_bag_never_closed(tmp_path: Path, whole: dict[LogFormat, Path]) -> None:
    bag = tmp_path / "unclosed.bag"
    _unclose_ros1(whole[LogFormat.ROS1], bag)
    full, _ = _messages(whole[LogFormat.ROS1])
    got, notes = _messages(bag)
    assert got == full
    n = f"{len(full):,}".replace(",", " ")
    assert notes == [f"not indexed: read {n} messages by scanning, up to t = 3.0 s"]
    assert _errors_json(bag) == _errors_json(whole[LogFormat.ROS1])
    with pytest.raises(LogError, match="not indexed"):
        open_log(bag, strict=True)


def test_mcap_chunk_whose_crc_fails_is_skipped(
    tmp_path: Path, whole: dict[LogFormat, Path]
) -> None:
    good = whole[LogFormat.MCAP]
    data = bytearray(good.read_bytes())
    with open_log(good) as log:
        chunk = log._reader.get_summary().chunk_indexes[5]
        t0 = log.start_ns
    data[chunk.chunk_start_offset + 200 : chunk.chunk_start_offset + 264] = b"\xff" * 64
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    full, _ = _messages(good)
    ends = _chunk_ends(good, LogFormat.MCAP)
    end = chunk.chunk_start_offset + chunk.chunk_length
    got, notes = _messages(bad)
    assert got == [m for m, e in zip(full, ends, strict=True) if e != end]
    (note,) = notes
    lo = (chunk.message_start_time - t0) / 1e9
    assert note.startswith(f"corrupt chunk at byte {chunk.chunk_start_offset:,}".replace(",", " "))
    assert f"between t = {lo:.1f} s" in note
    result = compute_errors(bad)
    (entry,) = result.to_json()["recovered"]
    assert entry["lost"][0] == pytest.approx(lo)
    with pytest.raises(LogError, match="truncated or corrupt"):
        compute_errors(bad, strict=True)


def test_ros1_chunk_that_does_not_decompress_is_skipped(
    tmp_path: Path, whole: dict[LogFormat, Path]
) -> None:
    # an indexed bag (closed by its recorder) whose compressed chunk was damaged later: the
    # other chunks are read, the chunk's span of log time is noted as lost
    good = whole[LogFormat.ROS1]  # lz4 chunks
    with open_log(good) as log:
        sub = log._reader.readers[0]
        info = sub.chunk_infos[5]
        chunk = sub.chunks[info.pos]
        t0 = log.start_ns
    data = bytearray(good.read_bytes())
    data[chunk.datapos + 100 : chunk.datapos + 164] = b"\xff" * 64  # the lz4 frame's bytes
    bad = tmp_path / "bad.bag"
    bad.write_bytes(bytes(data))
    before = files_digest(bad)
    full, _ = _messages(good)
    ends = _chunk_ends(good, LogFormat.ROS1)
    got, notes = _messages(bad)
    assert got == [
        m for m, e in zip(full, ends, strict=True) if e != chunk.datapos + chunk.datasize
    ]
    assert len(full) - len(got) > 50
    (note,) = notes
    lo = (info.start_time - t0) / 1e9
    assert note.startswith(f"corrupt chunk at byte {info.pos:,} skipped".replace(",", " "))
    assert "(it does not decompress)" in note
    assert f"between t = {lo:.1f} s" in note
    result = compute_errors(bad)  # the fast path gives up on the chunk: the library path
    (entry,) = result.to_json()["recovered"]
    assert entry["kind"] == "corrupt-chunk"
    assert entry["lost"][0] == pytest.approx(lo)
    assert inspect_log(bad).recovered[0].kind == "corrupt-chunk"
    with pytest.raises(LogError, match="truncated or corrupt"):
        compute_errors(bad, strict=True)
    assert files_digest(bad) == before


@pytest.mark.parametrize("damage", ["record", "index entry"])
def test_a_ros1_message_that_cannot_be_read_is_skipped_alone(tmp_path: Path, damage: str) -> None:
    """In an uncompressed chunk each message is found by its own index entry: a damaged
    record header, or an index entry pointing nowhere, loses that message, not the chunk."""
    import struct

    good = write_walk_log(
        tmp_path / "plain.bag", trajectory(1200), LogFormat.ROS1, chunk_bytes=16384
    )
    with open_log(good) as log:
        sub = log._reader.readers[0]
        info = sub.chunk_infos[5]
        chunk = sub.chunks[info.pos]
        odom = next(c for c in sub.connections if c.topic == "/odom")
        entries = [e for e in sub.indexes[odom.id] if e.chunk_pos == info.pos]
        entry = entries[len(entries) // 2]
        t0 = log.start_ns
    data = bytearray(good.read_bytes())
    if damage == "record":  # its header's length: the header does not parse
        at = chunk.datapos + entry.offset
        data[at : at + 4] = b"\xff" * 4
    else:  # the entry's offset, in the index data record after the chunk
        row = struct.pack("<III", *divmod(entry.time, 1_000_000_000), entry.offset)
        at = data.index(row, chunk.datapos + chunk.datasize)
        struct.pack_into("<I", data, at + 8, 0xFFFFFF00)
    bad = tmp_path / "bad.bag"
    bad.write_bytes(bytes(data))
    before = files_digest(bad)
    full, _ = _messages(good)
    got, notes = _messages(bad)
    lost = [m for m in full if m.topic == "/odom" and m.t_ns == entry.time]
    assert len(lost) == 1
    assert got == [m for m in full if m != lost[0]]
    lo, hi = (info.start_time - t0) / 1e9, (info.end_time - 1 - t0) / 1e9
    assert notes == [
        f"1 message of the chunk at byte {info.pos:,} (t = {lo:.1f} s to {hi:.1f} s) cannot be "
        "read (a record or its index entry is damaged): skipped; the chunk's other messages "
        "are read".replace(",", " ")
    ]
    result = compute_errors(bad)  # /odom is needed: the fast path gives up, the library path
    (entry_json,) = result.to_json()["recovered"]
    assert entry_json["kind"] == "corrupt-record"
    assert entry_json["note"] == notes[0]
    assert result.data.t.size == compute_errors(good).data.t.size - 1
    with pytest.raises(LogError, match="truncated or corrupt"):
        compute_errors(bad, strict=True)
    assert files_digest(bad) == before


@pytest.mark.parametrize("fmt", [LogFormat.ROS2_SQLITE3, LogFormat.ROS2_MCAP])
def test_ros2_metadata_cut_or_not_utf8_reads_the_storage_files(
    tmp_path: Path, fmt: LogFormat
) -> None:
    # a metadata.yaml cut short (lacking keys rosbags needs) or with a byte that is not
    # UTF-8: the storage files are read directly, with a warning, never refused
    good = write_walk_log(tmp_path / "good", trajectory(300), fmt)
    full, _ = _messages(good)
    meta = (good / "metadata.yaml").read_bytes()
    lines = meta.splitlines(keepends=True)
    damaged = [b"".join(lines[:k]) for k in range(1, len(lines), max(1, len(lines) // 12))]
    damaged.append(meta[: len(meta) // 2] + b"\xff" + meta[len(meta) // 2 + 1 :])
    for i, text in enumerate(damaged):
        bag = tmp_path / f"bag{i}"
        shutil.copytree(good, bag)
        (bag / "metadata.yaml").write_bytes(text)
        before = files_digest(bag)
        got, notes = _messages(bag)
        assert got == full, f"metadata.yaml {text[-60:]!r}"
        if text.endswith(b"\n") and len(text) < len(meta) * 0.9:  # a cut that loses keys
            (note,) = notes
            assert "storage file directly" in note
        assert files_digest(bag) == before
    assert "not a ROS 2 bag's metadata" in notes[0]  # (the byte that is not UTF-8)


@pytest.mark.parametrize("fmt", [LogFormat.ROS2_SQLITE3, LogFormat.ROS2_MCAP])
def test_ros2_folder_with_an_empty_storage_file(
    tmp_path: Path, fmt: LogFormat, capsys: pytest.CaptureFixture[str]
) -> None:
    # the recorder killed just after it opened the next split file: that file is empty, the
    # others are read; a bag whose only storage file is empty is one line, exit 2
    from tests.clirun import run_cli

    good = write_walk_log(tmp_path / "good", trajectory(300), fmt)
    full, _ = _messages(good)
    (store,) = storage_files(good)
    bag = tmp_path / "bag"
    shutil.copytree(good, bag)
    (bag / f"bag_1{store.suffix}").write_bytes(b"")
    before = files_digest(bag)
    got, notes = _messages(bag)
    assert got == full
    (note,) = notes
    assert f"does not list bag_1{store.suffix}" in note
    assert files_digest(bag) == before
    (bag / f"bag_1{store.suffix}").unlink()
    (bag / store.name).write_bytes(b"")
    code, _, err = run_cli(["inspect", str(bag)], capsys)
    assert code == 2, err
    assert err.count("\n") == 1
    assert str(bag) in err
    assert f"{store.name} is empty (0 bytes)" in err
    assert "impplan-" not in err  # (no scratch folder's path)


@pytest.mark.parametrize(
    ("fmt", "zstd"),
    [
        (LogFormat.ROS2_SQLITE3, False),
        (LogFormat.ROS2_MCAP, False),
        (LogFormat.ROS2_SQLITE3, True),  # the whole file compressed: .db3.zstd
        (LogFormat.ROS2_MCAP, True),  # each chunk compressed
    ],
)
def test_ros2_folder_without_metadata(
    tmp_path: Path, fmt: LogFormat, zstd: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    if zstd:
        from impplan_cli.logs.fastwrite import CompressingLogWriter
        from tests import logbuilder

        monkeypatch.setattr(logbuilder, "LogWriter", CompressingLogWriter)
    good = write_walk_log(
        tmp_path / "good", trajectory(600), fmt, compression="zstd" if zstd else None
    )
    bag = tmp_path / "killed"
    shutil.copytree(good, bag)
    (bag / "metadata.yaml").unlink()
    before = files_digest(bag)
    full, _ = _messages(good)
    got, notes = _messages(bag)
    assert got == full
    n = f"{len(full):,}".replace(",", " ")
    assert notes == [f"no metadata.yaml: read {n} messages from its 1 storage file directly"]
    assert _errors_json(bag) == _errors_json(good)
    assert files_digest(bag) == before
    assert sorted(p.name for p in bag.iterdir()) == sorted(
        p.name for p in good.iterdir() if p.name != "metadata.yaml"
    )
    with pytest.raises(LogError, match=r"no metadata\.yaml"):
        open_log(bag, strict=True)


def test_ros2_mcap_storage_cut_short(tmp_path: Path) -> None:
    # rosbags' mcap storage writes chunks of 1 MiB: 4 of them
    good = write_walk_log(tmp_path / "good", trajectory(5000), LogFormat.ROS2_MCAP)
    (storage,) = good.glob("*.mcap")
    bag = tmp_path / "cut"
    shutil.copytree(good, bag)
    (bag / "metadata.yaml").unlink()
    data = storage.read_bytes()
    (bag / storage.name).write_bytes(data[: len(data) * 2 // 3])
    full, _ = _messages(good)
    got, notes = _messages(bag)
    assert 0 < len(got) < len(full)
    assert got == full[: len(got)]
    assert any("cut short at byte" in n for n in notes)


def test_ros2_mcap_storage_file_compressed_and_cut_short(tmp_path: Path) -> None:
    """rosbags' Writer with file compression (``.mcap.zstd``, as rosbag2 compresses a split
    when it closes), the compressed file cut: the whole chunks of its decompressed part are
    read, with one note; strict refuses; the input is left as it was."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    plain = write_walk_log(tmp_path / "plain", trajectory(5000), LogFormat.ROS2_MCAP)
    full, _ = _messages(plain)
    writer = Writer(tmp_path / "good", version=8, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
    with writer:
        conns = {t: writer.add_connection(t, TOPICS[t], typestore=store) for t in TOPICS}
        for msg in full:
            writer.write(conns[msg.topic], msg.t_ns, msg.data)
    (packed,) = (tmp_path / "good").glob("*.mcap.zstd")
    bag = tmp_path / "cut"
    shutil.copytree(tmp_path / "good", bag)
    data = packed.read_bytes()
    (bag / packed.name).write_bytes(data[: len(data) * 2 // 3])
    before = files_digest(bag)
    got, notes = _messages(bag)
    assert 0 < len(got) < len(full)
    assert sorted(got, key=lambda m: (m.t_ns, m.topic)) == sorted(
        full[: len(got)], key=lambda m: (m.t_ns, m.topic)
    )
    (note,) = notes
    assert "cut short at byte" in note
    with pytest.raises(LogError, match="zstd stream ends before its frame"):
        open_log(bag, strict=True)
    assert files_digest(bag) == before


def test_ros2_metadata_naming_a_compression_it_does_not_use(tmp_path: Path) -> None:
    good = write_walk_log(tmp_path / "good", trajectory(300), LogFormat.ROS2_SQLITE3)
    bag = tmp_path / "wrong"
    shutil.copytree(good, bag)
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    assert "compression_mode: ''" in text
    meta.write_text(
        text.replace("compression_mode: ''", "compression_mode: file").replace(
            "compression_format: ''", "compression_format: zstd"
        )
    )
    full, _ = _messages(good)
    got, notes = _messages(bag)
    assert got == full
    assert notes[0].startswith("metadata.yaml names zstd file compression, but")
    with pytest.raises(LogError, match="zstd file compression"):
        open_log(bag, strict=True)


def test_ros2_metadata_listing_a_missing_file(tmp_path: Path) -> None:
    good = write_walk_log(tmp_path / "good", trajectory(300), LogFormat.ROS2_SQLITE3)
    bag = tmp_path / "wrong"
    shutil.copytree(good, bag)
    (db,) = bag.glob("*.db3")
    db.rename(bag / "renamed_0.db3")
    got, notes = _messages(bag)
    assert got == _messages(good)[0]
    assert "which is not in the folder" in notes[0]


@pytest.mark.parametrize(
    ("name", "fmt"),
    [
        ("cruise-automation_rosbag.js/example-bz2.bag", LogFormat.ROS1),
        ("leggedrobotics_kleinkram/test_small.mcap", LogFormat.MCAP),
    ],
)
def test_third_party_logs_cut_short(
    tmp_path: Path, realworld: Path, name: str, fmt: LogFormat
) -> None:
    src = realworld / name
    good = tmp_path / src.name
    shutil.copyfile(src, good)
    data = good.read_bytes()
    full, _ = _messages(good)
    ends = _chunk_ends(good, fmt)
    for frac in (0.2, 0.5, 0.7, 0.95):
        cut = int(len(data) * frac)
        bad = tmp_path / f"cut{cut}{good.suffix}"
        bad.write_bytes(data[:cut])
        expected = _complete(full, ends, cut)
        if not expected:
            with pytest.raises(LogError, match="no messages"):
                inspect_log(bad)
            continue
        got, notes = _messages(bad)
        assert got == expected, f"cut at {cut}"
        assert "cut short at byte" in notes[0]


@pytest.fixture(scope="module")
def message_compressed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Path]]:
    """A walking log, and its messages written again by rosbags' Writer in rosbag2's message
    compression mode (each message's data zstd-compressed), per storage."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    work = tmp_path_factory.mktemp("message_compressed")
    plain = write_walk_log(work / "plain.mcap", trajectory(600), LogFormat.MCAP)
    with open_log(plain) as log:
        messages = list(log.messages())
        types = {t: info.msgtype for t, info in log.topics.items()}
    store = get_typestore(Stores.ROS2_HUMBLE)
    out = {}
    for name, plugin in (("sqlite3", StoragePlugin.SQLITE3), ("mcap", StoragePlugin.MCAP)):
        writer = Writer(work / name, version=8, storage_plugin=plugin)
        writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
        with writer:
            conns = {t: writer.add_connection(t, m, typestore=store) for t, m in types.items()}
            for msg in messages:
                writer.write(conns[msg.topic], msg.t_ns, msg.data)
        out[name] = (plain, work / name)
    return out


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_message_compressed_folder_without_metadata(
    tmp_path: Path, message_compressed: dict[str, tuple[Path, Path]], storage: str
) -> None:
    plain, good = message_compressed[storage]
    (stored,) = (p for p in good.iterdir() if p.name != "metadata.yaml")
    with stored.open("rb") as f:
        assert f.read(4) != b"\x28\xb5\x2f\xfd"  # (the file itself is not compressed)
    full, _ = _messages(plain)
    assert _messages(good) == (full, [])
    bag = tmp_path / "killed"
    shutil.copytree(good, bag)
    (bag / "metadata.yaml").unlink()
    got, notes = _messages(bag)
    assert got == full  # (decompressed, as with the metadata)
    assert notes == [
        f"no metadata.yaml: read {len(full):,} messages from its 1 storage file directly".replace(
            ",", " "
        )
    ]
    assert _errors_json(bag) == _errors_json(plain)
    wrong = tmp_path / "wrong"
    shutil.copytree(good, wrong)
    meta = wrong / "metadata.yaml"
    meta.write_text(meta.read_text().replace("compression_mode: message", "compression_mode: ''"))
    got, notes = _messages(wrong)
    assert got == full
    assert notes[0].startswith("metadata.yaml names no compression, but ")


def test_message_compressed_db3_cut_short_without_metadata(
    tmp_path: Path, message_compressed: dict[str, tuple[Path, Path]]
) -> None:
    plain, good = message_compressed["sqlite3"]
    (db3,) = good.glob("*.db3")
    bag = tmp_path / "cut"
    bag.mkdir()
    data = db3.read_bytes()
    (bag / db3.name).write_bytes(data[: len(data) * 6 // 10])
    full, _ = _messages(plain)
    got, notes = _messages(bag)
    assert 0 < len(got) < len(full)
    assert got == full[: len(got)]
    (note,) = notes
    assert note.startswith(f"no metadata.yaml; {db3.name} truncated at 60 % of its ")


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.ROS1])
def test_a_log_cut_inside_its_header_says_so(
    tmp_path: Path, whole: dict[LogFormat, Path], fmt: LogFormat
) -> None:
    """Cut inside its magic or its header record (the MCAP header, the ROS 1 bag header):
    nothing of it can be read, and the error says it was cut, with its size, not what the
    library tripped on."""
    from impplan_cli.logs.formats import MCAP_MAGIC, ROS1_MAGIC

    data = whole[fmt].read_bytes()
    magic = MCAP_MAGIC if fmt is LogFormat.MCAP else ROS1_MAGIC
    header_end = len(magic) + 9 + struct.unpack_from("<Q", data, len(magic) + 1)[0]
    if fmt is LogFormat.ROS1:
        (hlen,) = struct.unpack_from("<I", data, len(magic))
        (dlen,) = struct.unpack_from("<I", data, len(magic) + 4 + hlen)
        header_end = len(magic) + 8 + hlen + dlen
    for size in (1, len(magic) - 1, len(magic), len(magic) + 3, header_end - 1):
        bad = tmp_path / f"cut{size}{whole[fmt].suffix}"
        bad.write_bytes(data[:size])
        with pytest.raises(LogError) as caught:
            open_log(bad)
        n = f"{size:,}".replace(",", " ")
        assert caught.value.message == (
            f"{bad}: log cut short inside its header: nothing of it can be read ({n} bytes); "
            "copy the log again from where it was recorded (is this copy whole?)"
        ), size
    just_past = tmp_path / f"header{whole[fmt].suffix}"
    just_past.write_bytes(data[:header_end])
    with pytest.raises(LogError) as caught:  # the header is whole: read as far as it goes
        open_log(just_past)
    assert "inside its header" not in caught.value.message
    assert "copy the log again" in caught.value.message
