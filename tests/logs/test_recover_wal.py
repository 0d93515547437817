"""ROS 2 sqlite3 bags whose recorder was killed in WAL mode: the newest records are still in
``NAME.db3-wal``. They are read (the committed transactions, as sqlite's own recovery keeps
them), the bag's files are never changed, ``strict`` refuses, and a log cut inside a frame
gives exactly the transactions committed before the cut."""

from __future__ import annotations

import shutil
from pathlib import Path

import apsw
import pytest

from impplan_cli.api.errors import compute_errors
from impplan_cli.errors import LogError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.reader import open_log
from impplan_cli.signals import fastpath
from tests.filedigest import files_digest
from tests.logbuilder import trajectory, write_walk_log

BATCH = 500
"""Rows per transaction written into the WAL."""


def _killed_in_wal_mode(src: Path, dst: Path, *, metadata: bool) -> tuple[int, list[int]]:
    """``src``'s storage file written anew in WAL mode: half its rows checkpointed into the
    file, the rest in transactions of :data:`BATCH` rows left in the ``-wal``; the files
    copied while the writer is still open (what a killed recorder leaves). Returns the rows
    checkpointed and the WAL's size after each later commit, bytes."""
    (db3,) = src.glob("*.db3")
    old = apsw.Connection(str(db3), flags=apsw.SQLITE_OPEN_READONLY)
    schema = [
        sql
        for (sql,) in old.execute(
            "SELECT sql FROM sqlite_master WHERE sql IS NOT NULL AND name NOT LIKE 'sqlite_%'"
        )
    ]
    tables = [n for (n,) in old.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
    small = {t: list(old.execute(f"SELECT * FROM {t}")) for t in tables if t != "messages"}
    rows = list(old.execute("SELECT * FROM messages ORDER BY id"))
    old.close()
    live = dst.parent / f"{dst.name}-live"
    live.mkdir()
    db = apsw.Connection(str(live / db3.name))
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA wal_autocheckpoint=0")
    for sql in schema:
        db.execute(sql)
    for table, values in small.items():
        if values:
            marks = ",".join("?" * len(values[0]))
            db.executemany(f"INSERT INTO {table} VALUES ({marks})", values)
    half = len(rows) // 2
    db.execute("BEGIN")
    db.executemany("INSERT INTO messages VALUES (?,?,?,?)", rows[:half])
    db.execute("COMMIT")
    db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    sizes = []
    wal = live / f"{db3.name}-wal"
    for i in range(half, len(rows), BATCH):
        db.execute("BEGIN")
        db.executemany("INSERT INTO messages VALUES (?,?,?,?)", rows[i : i + BATCH])
        db.execute("COMMIT")
        sizes.append(wal.stat().st_size)
    dst.mkdir()
    for f in live.iterdir():
        shutil.copyfile(f, dst / f.name)
    db.close()
    if metadata:
        shutil.copyfile(src / "metadata.yaml", dst / "metadata.yaml")
    return half, sizes


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_walk_log(
        tmp_path_factory.mktemp("wal") / "walk", trajectory(2500), LogFormat.ROS2_SQLITE3
    )


def _errors(path: Path) -> dict[str, object]:
    out = compute_errors(path).to_json()
    for key in ("log", "warnings", "recovered"):
        out.pop(key)
    return out


@pytest.mark.parametrize("metadata", [True, False])
def test_records_still_in_the_wal_are_read(
    tmp_path: Path, whole: Path, metadata: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    bag = tmp_path / "killed"
    _killed_in_wal_mode(whole, bag, metadata=metadata)
    assert (bag / "walk.db3-wal").stat().st_size > 0
    before = files_digest(bag)
    with open_log(whole) as log:
        full = list(log.messages())
    with open_log(bag) as log:
        got = list(log.messages())
        (rec,) = log.recovered
    assert got == full
    assert rec.kind == "wal"
    assert "walk.db3-wal holds " in rec.note
    assert rec.note.startswith("no metadata.yaml, and ") == (not metadata)
    assert rec.messages == len(full)
    with pytest.raises(LogError, match="--strict"):
        open_log(bag, strict=True)
    assert _errors(bag) == _errors(whole)
    monkeypatch.setattr(fastpath, "extract_fast", lambda *a, **k: {})  # the library path
    assert _errors(bag) == _errors(whole)
    assert files_digest(bag) == before  # the bag's files, the WAL's included, as they were
    assert sorted(p.name for p in bag.iterdir()) == sorted(
        ["walk.db3", "walk.db3-wal", "walk.db3-shm"] + (["metadata.yaml"] if metadata else [])
    )


def test_a_wal_cut_inside_a_frame_keeps_the_transactions_committed_before(
    tmp_path: Path, whole: Path
) -> None:
    half, sizes = _killed_in_wal_mode(whole, tmp_path / "killed", metadata=False)
    assert len(sizes) >= 4
    with open_log(whole) as log:
        full = list(log.messages())
    data = (tmp_path / "killed" / "walk.db3-wal").read_bytes()
    for k, cut in enumerate([sizes[0] - 100, sizes[1] + 5000, sizes[-1] - 1, 40]):
        bag = tmp_path / f"cut{k}"
        shutil.copytree(tmp_path / "killed", bag)
        (bag / "walk.db3-wal").write_bytes(data[:cut])
        committed = sum(size <= cut for size in sizes)
        expected = min(len(full), half + committed * BATCH)
        with open_log(bag) as log:
            got = list(log.messages())
        assert got == full[:expected], (cut, len(got), expected)
