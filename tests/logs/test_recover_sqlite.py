"""ROS 2 sqlite3 storage files cut short (the recorder killed, the disk full), built with the
real writers (rosbags' Writer, ``impplan simulate``) and a third party's bag, cut at many
offsets: what is read is exactly the longest run of rows the whole pages hold (told by
sqlite's own ``dbstat`` on the whole file), the errors equal those of that prefix, the
input is never changed, ``strict`` refuses, and a cut where nothing can be read is one
line and exit 2."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import apsw
import numpy as np
import pytest
import yaml

from impplan_cli.api.errors import compute_errors
from impplan_cli.errors import LogError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.reader import RawMessage, open_log
from impplan_cli.logs.writers import LogWriter
from impplan_cli.signals import fastpath
from tests.clirun import run_cli
from tests.filedigest import files_digest
from tests.logbuilder import trajectory, write_walk_log

TOPICS = {
    "/odom": "nav_msgs/msg/Odometry",
    "/base_ref/pose": "geometry_msgs/msg/PoseStamped",
    "/base_ref/twist": "geometry_msgs/msg/TwistStamped",
    "/diagnostics_text": "std_msgs/msg/String",
}


def _db(path: Path) -> apsw.Connection:
    return apsw.Connection(
        f"{path.resolve().as_uri()}?immutable=1",
        flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI,
    )


def _rows_and_pages(db3: Path) -> tuple[list[RawMessage], list[int], int]:
    """The whole file's messages in rowid order, the last page each needs (its leaf page,
    its overflow pages), from sqlite's ``dbstat``; and the page size."""
    db = _db(db3)
    topics = dict(db.execute("SELECT id, name FROM topics"))
    rows = [
        RawMessage(topics[tid], t, bytes(data))
        for tid, t, data in db.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id")
    ]
    stat = list(
        db.execute(
            "SELECT path, pageno, pagetype, ncell FROM dbstat WHERE name = 'messages' ORDER BY path"
        )
    )
    need: list[int] = []
    cell: dict[tuple[str, int], int] = {}
    for path, pgno, kind, ncell in stat:  # leaves in key order: their cells are the rows
        if kind == "leaf":
            for c in range(ncell):
                cell[(path, c)] = len(need)
                need.append(pgno)
    for path, pgno, kind, _ in stat:  # overflow pages: '<leaf path><cell>+<k>'
        if kind == "overflow":
            leaf, _, tail = path.rpartition("/")
            k = cell[(f"{leaf}/", int(tail.split("+")[0], 16))]
            need[k] = max(need[k], pgno)
    ((page_size,),) = db.execute("PRAGMA page_size")
    db.close()
    assert len(need) == len(rows)
    return rows, need, int(page_size)


def _expected(rows: list[RawMessage], need: list[int], whole_pages: int) -> list[RawMessage]:
    """The rows up to the first whose pages are not all whole, in the reader's order (log
    time, ties in rowid order)."""
    k = next((i for i, pgno in enumerate(need) if pgno > whole_pages), len(need))
    order = sorted(range(k), key=lambda i: (rows[i].t_ns, i))
    return [rows[i] for i in order]


def _overflow_bag(path: Path) -> Path:
    """A bag of rosbags' Writer whose messages span 1 to 4 pages (overflow chains)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    string = store.types["std_msgs/msg/String"]
    rng = np.random.default_rng(3)
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = [writer.add_connection(t, "std_msgs/msg/String", typestore=store) for t in "ab"]
        for i in range(400):
            n = int(rng.choice([10, 300, 5000, 12000]))
            data = store.serialize_cdr(string(chr(97 + i % 26) * n), "std_msgs/msg/String")
            writer.write(conns[i % 2], 1_000_000_000 + i * 10_000_000, data)
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A walking log (rosbags' Writer, through impplan's LogWriter; its messages table three
    levels deep, so that a cut can take interior pages), and a bag with overflow pages."""
    work = tmp_path_factory.mktemp("sqlite")
    return {
        "walk": write_walk_log(work / "walk", trajectory(2500), LogFormat.ROS2_SQLITE3),
        "overflow": _overflow_bag(work / "overflow"),
    }


def _cut_folder(src: Path, dst: Path, cut: int, *, metadata: bool) -> Path:
    dst.mkdir()
    (db3,) = src.glob("*.db3")
    (dst / db3.name).write_bytes(db3.read_bytes()[:cut])
    if metadata:
        shutil.copyfile(src / "metadata.yaml", dst / "metadata.yaml")
    return dst


def _offsets(size: int, page: int, n: int) -> list[int]:
    special = [0, 10, 99, 100, 500, page - 1, page, page + 7, 3 * page, 7 * page + 100]
    fractions = [int(size * f) for f in np.linspace(0.02, 0.995, n)]
    return sorted({c for c in special + fractions if c < size})


def _check_cuts(src: Path, tmp_path: Path, n: int, *, sorted_in_rowid_order: bool = True) -> int:
    """Cut ``src``'s storage file at many offsets; return how many cuts read messages."""
    (db3,) = src.glob("*.db3")
    rows, need, page = _rows_and_pages(db3)
    with open_log(src) as log:
        full = list(log.messages())
    read = 0
    for i, cut in enumerate(_offsets(db3.stat().st_size, page, n)):
        bag = _cut_folder(src, tmp_path / f"cut{cut}", cut, metadata=i % 2 == 0)
        before = files_digest(bag)
        expected = _expected(rows, need, cut // page)
        if not expected:
            with pytest.raises(LogError, match=r"cut short|no messages|cannot be read"):
                open_log(bag)
        else:
            with open_log(bag) as log:
                got = list(log.messages())
                notes = [r.note for r in log.recovered]
                kinds = [r.kind for r in log.recovered]
            assert got == expected, f"cut at {cut}"
            if sorted_in_rowid_order:
                assert got == full[: len(got)]
            (note,) = notes
            assert kinds == ["truncated"]
            assert f"{db3.name} truncated at " in note
            assert f"read {len(got):,} messages up to t = ".replace(",", " ") in note
            assert note.startswith("no metadata.yaml; ") == (i % 2 == 1)
            read += 1
        assert files_digest(bag) == before  # never modified
        assert sorted(p.name for p in bag.iterdir()) == sorted(
            [db3.name] + (["metadata.yaml"] if i % 2 == 0 else [])
        )
        with pytest.raises(LogError, match=r"--strict|cut short|no metadata"):
            open_log(bag, strict=True)
    return read


@pytest.mark.parametrize("name", ["walk", "overflow"])
def test_cut_db3_reads_the_longest_prefix_its_pages_hold(
    tmp_path: Path, bags: dict[str, Path], name: str
) -> None:
    assert _check_cuts(bags[name], tmp_path, 14) >= 12


def test_third_party_db3_cut_short(tmp_path: Path, realworld: Path) -> None:
    # rosbag2's own recorder (C++), WAL mode: PlotJuggler's test bag
    src = realworld / "facontidavide_PlotJuggler" / "rosbag2_test"
    bag = tmp_path / "rosbag2_test"
    bag.mkdir()
    for name in ("metadata.yaml", "rosbag2_test_0.db3"):
        shutil.copyfile(src / name, bag / name)
    assert _check_cuts(bag, tmp_path, 6, sorted_in_rowid_order=False) >= 5


def test_cut_below_a_lost_interior_page(tmp_path: Path, bags: dict[str, Path]) -> None:
    """Cut before the interior page that the root points to: sqlite alone reads nothing,
    the leaves below it are read all the same."""
    (db3,) = bags["walk"].glob("*.db3")
    rows, need, page = _rows_and_pages(db3)
    db = _db(db3)
    interior = sorted(
        pgno
        for (pgno,) in db.execute(
            "SELECT pageno FROM dbstat WHERE name = 'messages' AND pagetype = 'internal' "
            "AND path != '/'"
        )
    )
    db.close()
    cut = (interior[0] - 1) * page
    bag = _cut_folder(bags["walk"], tmp_path / "cut", cut, metadata=True)
    expected = _expected(rows, need, cut // page)
    assert len(expected) > 1000
    with open_log(bag) as log:
        assert list(log.messages()) == expected


def _write_prefix(path: Path, messages: list[RawMessage]) -> Path:
    with LogWriter(path, LogFormat.ROS2_SQLITE3) as log:
        handles = {t: log.add_topic(t, msgtype) for t, msgtype in TOPICS.items()}
        for msg in messages:
            log.write_raw(handles[msg.topic], msg.t_ns, msg.data)
    return path


def _errors_json(path: Path) -> dict[str, object]:
    out = compute_errors(path).to_json()
    for key in ("log", "warnings", "recovered"):
        out.pop(key)
    return out


@pytest.mark.parametrize("metadata", [True, False])
def test_errors_of_a_cut_db3_are_those_of_its_prefix(
    tmp_path: Path, bags: dict[str, Path], metadata: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    (db3,) = bags["walk"].glob("*.db3")
    bag = _cut_folder(
        bags["walk"], tmp_path / "cut", db3.stat().st_size * 7 // 10, metadata=metadata
    )
    with open_log(bag) as log:
        got = list(log.messages())
    prefix = _write_prefix(tmp_path / "prefix", got)
    fast = _errors_json(bag)
    assert fast == _errors_json(prefix)
    result = compute_errors(bag)
    (warning,) = [w for w in result.warnings if "truncated" in w]
    assert "walk.db3 truncated at 70 % of its" in warning
    (entry,) = result.to_json()["recovered"]
    assert entry["kind"] == "truncated"
    assert entry["messages"] == len(got)
    monkeypatch.setattr(fastpath, "extract_fast", lambda *a, **k: {})  # the library path
    assert _errors_json(bag) == fast


def test_simulated_db3_cut_on_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "w"
    code, _, err = run_cli(
        ["simulate", "walk-rough", "-o", str(log), "--format", "ros2-sqlite3", "--duration", "3"],
        capsys,
    )
    assert code == 0, err
    (db3,) = log.glob("*.db3")
    data = db3.read_bytes()
    rows, need, page = _rows_and_pages(db3)
    for cut in (len(data) // 2, len(data) * 9 // 10):
        bag = tmp_path / f"cut{cut}"
        bag.mkdir()
        (bag / db3.name).write_bytes(data[:cut])
        code, out, err = run_cli(["errors", str(bag), "--json"], capsys)
        assert code == 0, err
        result = json.loads(out)
        (entry,) = result["recovered"]
        assert entry["kind"] == "truncated"
        assert entry["messages"] == len(_expected(rows, need, cut // page))
        assert sum("w.db3 truncated at" in w for w in result["warnings"]) == 1
        code, _, err = run_cli(["errors", str(bag)], capsys)
        assert code == 0, err
        assert err.count("warning: no metadata.yaml; w.db3 truncated at") == 1, err
        code, _, err = run_cli(["errors", str(bag), "--strict"], capsys)
        assert code == 2
        assert len(err.strip().splitlines()) == 1
        assert "cut short" in err
    for cut in (0, 16, 60, 100, 2000, page, 2 * page + 1):  # nothing readable: one line
        bag = tmp_path / f"cut{cut}"
        bag.mkdir()
        (bag / db3.name).write_bytes(data[:cut])
        code, _, err = run_cli(["errors", str(bag)], capsys)
        assert code == 2, (cut, err)
        assert err.startswith("Error: "), err
        assert len(err.strip().splitlines()) == 1, err


# -- a file-compressed bag (.db3.zstd) cut short --------------------------------------------


def _zstd_bag(src: Path, dst: Path) -> Path:
    """``src``'s messages written anew by rosbags' Writer with file compression (zstd): the
    storage file is compressed as a whole when the writer closes, as rosbag2's is."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    with open_log(src) as log:
        messages = list(log.messages())
        types = {t: info.msgtype for t, info in log.topics.items()}
    writer = Writer(dst, version=8)
    writer.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
    with writer:
        conns = {t: writer.add_connection(t, types[t], typestore=store) for t in sorted(types)}
        for msg in messages:
            writer.write(conns[msg.topic], msg.t_ns, msg.data)
    return dst


def _inflated_prefix(data: bytes) -> int:
    """How many bytes of the file a cut zstd stream holds, told by another decompressor
    (backports.zstd, the one rosbags uses) than the reader's (zstandard)."""
    from backports.zstd import ZstdDecompressor

    return len(ZstdDecompressor().decompress(data))


@pytest.mark.parametrize("writer", ["rosbags", "impplan"])
def test_cut_db3_zstd_reads_the_longest_prefix_its_pages_hold(
    tmp_path: Path, bags: dict[str, Path], writer: str, capsys: pytest.CaptureFixture[str]
) -> None:
    if writer == "rosbags":
        src = _zstd_bag(bags["walk"], tmp_path / "zstd")
    else:
        src = tmp_path / "zstd"
        code, _, err = run_cli(
            ["simulate", "walk-rough", "-o", str(src), "--format", "ros2-sqlite3",
             "--compression", "zstd", "--duration", "3"],
            capsys,
        )  # fmt: skip
        assert code == 0, err
    (packed,) = src.glob("*.db3.zstd")
    whole = tmp_path / "whole.db3"
    from backports.zstd import ZstdDecompressor

    whole.write_bytes(ZstdDecompressor().decompress(packed.read_bytes()))
    rows, need, page = _rows_and_pages(whole)
    data = packed.read_bytes()
    read = 0
    for cut in sorted({int(len(data) * f) for f in np.linspace(0.05, 0.98, 8)} | {100, 4000}):
        bag = tmp_path / f"cut{cut}"
        bag.mkdir()
        shutil.copyfile(src / "metadata.yaml", bag / "metadata.yaml")
        (bag / packed.name).write_bytes(data[:cut])
        before = files_digest(bag)
        expected = _expected(rows, need, _inflated_prefix(data[:cut]) // page)
        if not expected:
            with pytest.raises(LogError, match=r"cut short|no messages|cannot be read|corrupt"):
                open_log(bag)
        else:
            with open_log(bag) as log:
                got = list(log.messages())
                (rec,) = log.recovered
            assert got == expected, f"cut at {cut}"
            assert rec.kind == "truncated"
            assert rec.note.startswith(f"{packed.name.removesuffix('.zstd')} truncated at ")
            assert rec.messages == len(got)
            read += 1
        with pytest.raises(LogError, match=r"--strict|cut short|corrupt"):
            open_log(bag, strict=True)
        assert files_digest(bag) == before  # never modified
        assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", packed.name]
    assert read >= 7
    # the command line: a warning and the errors of what was read; --strict one line, exit 2
    code, _, err = run_cli(["errors", str(tmp_path / "cut100")], capsys)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert f"{packed.name} is cut short inside its header" in err  # the name the user knows
    bag = tmp_path / f"cut{max(int(len(data) * f) for f in np.linspace(0.05, 0.98, 8))}"
    code, out, err = run_cli(["errors", str(bag), "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["recovered"][0]["kind"] == "truncated"
    code, _, err = run_cli(["errors", str(bag), "--strict"], capsys)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert "zstd stream ends before its frame" in err


# -- metadata.yaml's counts against sqlite3 storage --------------------------------------------


def _edit_metadata(bag: Path, edit: Callable[[dict[str, Any]], None]) -> None:
    meta = bag / "metadata.yaml"
    data = yaml.safe_load(meta.read_text())
    edit(data["rosbag2_bagfile_information"])
    meta.write_text(yaml.safe_dump(data))


def _n(k: int) -> str:
    return f"{k:,}".replace(",", " ")


def _read(bag: Path, **kw: bool) -> tuple[list[RawMessage], list[str]]:
    with open_log(bag, **kw) as log:
        return list(log.messages()), [r.note for r in log.recovered]


@pytest.fixture(scope="module")
def short_and_long(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    work = tmp_path_factory.mktemp("counts")
    return (
        write_walk_log(work / "short" / "walk", trajectory(200), LogFormat.ROS2_SQLITE3),
        write_walk_log(work / "long" / "walk", trajectory(300), LogFormat.ROS2_SQLITE3),
    )


def test_sqlite_metadata_of_an_earlier_state(
    tmp_path: Path, short_and_long: tuple[Path, Path]
) -> None:
    """The recorder died after writing the metadata of an earlier state of the same file."""
    short, long = short_and_long
    bag = tmp_path / "walk"
    shutil.copytree(long, bag)
    shutil.copyfile(short / "metadata.yaml", bag / "metadata.yaml")
    full, _ = _read(long)
    got, notes = _read(bag)
    assert got == full
    n_short, n_long = (len(_read(b)[0]) for b in short_and_long)
    assert notes == [
        f"metadata.yaml counts {_n(n_short)} messages in walk.db3, which holds {_n(n_long)}: "
        f"read {_n(n_long)} messages from its 1 storage file directly"
    ]
    assert _errors_json(bag) == _errors_json(long)
    with pytest.raises(LogError, match=r"metadata\.yaml counts"):
        open_log(bag, strict=True)


@pytest.mark.parametrize("per_file", [True, False])
def test_sqlite_metadata_count_edited(
    tmp_path: Path, short_and_long: tuple[Path, Path], per_file: bool
) -> None:
    good = short_and_long[1]
    bag = tmp_path / "walk"
    shutil.copytree(good, bag)

    def edit(info: dict[str, Any]) -> None:
        info["message_count"] += 7
        if per_file:
            info["files"][0]["message_count"] += 7
        else:
            del info["files"]

    _edit_metadata(bag, edit)
    full, _ = _read(good)
    got, notes = _read(bag)
    assert got == full
    said, held = _n(len(full) + 7), _n(len(full))
    where = f" in walk.db3, which holds {held}" if per_file else f", the storage files hold {held}"
    assert notes == [
        f"metadata.yaml counts {said} messages{where}: read {held} messages from its 1 storage "
        "file directly"
    ]
    with pytest.raises(LogError, match=r"metadata\.yaml counts"):
        open_log(bag, strict=True)


def test_sqlite_rows_deleted_and_counted_right(
    tmp_path: Path, short_and_long: tuple[Path, Path]
) -> None:
    """Rows deleted from the middle (an edited bag) with metadata that counts what is left:
    the rowid span disagrees, the rows counted agree, and nothing is recovered."""
    bag = tmp_path / "walk"
    shutil.copytree(short_and_long[1], bag)
    (db3,) = bag.glob("*.db3")
    db = apsw.Connection(str(db3))  # (this test's own copy)
    db.execute("DELETE FROM messages WHERE id BETWEEN 100 AND 119")
    left = dict(
        db.execute(
            "SELECT topics.name, count(*) FROM messages JOIN topics "
            "ON topics.id = messages.topic_id GROUP BY topics.name"
        )
    )
    db.close()
    total = sum(left.values())

    def edit(info: dict[str, Any]) -> None:
        info["message_count"] = info["files"][0]["message_count"] = total
        for topic in info["topics_with_message_count"]:
            topic["message_count"] = left.get(topic["topic_metadata"]["name"], 0)

    _edit_metadata(bag, edit)
    got, notes = _read(bag, strict=True)
    assert notes == []
    assert len(got) == total


def test_cut_db3_whose_metadata_row_lies_past_the_cut(tmp_path: Path) -> None:
    # rosbag2 (and rosbags) write the bag's metadata into the ``metadata`` table when the bag
    # closes: a row longer than a page spills onto overflow pages at the file's end, which a
    # cut takes first. The messages before the cut are still read.
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    string = store.types["std_msgs/msg/String"]
    src = tmp_path / "bag"
    with Writer(src, version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:
        for i in range(40):  # a metadata row of several pages
            writer.set_custom_data(f"note.{i}", "x" * 200)
        conn = writer.add_connection("/a", "std_msgs/msg/String", typestore=store)
        for i in range(2000):
            data = store.serialize_cdr(string(f"message {i}" * 5), "std_msgs/msg/String")
            writer.write(conn, 1_000_000_000 + i * 10_000_000, data)
    (db3,) = src.glob("*.db3")
    db = _db(db3)
    (meta_page,) = db.execute("SELECT max(pageno) FROM dbstat WHERE name = 'metadata'")
    ((pages,),) = db.execute("PRAGMA page_count")
    db.close()
    assert meta_page[0] > pages * 0.9  # the premise: the row's last page near the end
    rows, need, page = _rows_and_pages(db3)
    cut = db3.stat().st_size // 2
    bag = _cut_folder(src, tmp_path / "cut", cut, metadata=True)
    before = files_digest(bag)
    with open_log(bag) as log:
        got = list(log.messages())
        (rec,) = log.recovered
    assert got == _expected(rows, need, cut // page)
    assert 500 < len(got) < 2000
    assert rec.kind == "truncated"
    assert files_digest(bag) == before
