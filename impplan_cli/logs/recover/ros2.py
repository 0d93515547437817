"""ROS 2 bag folders read from their storage files when ``metadata.yaml`` cannot be trusted.

The recorder writes ``metadata.yaml`` last: a recorder that was killed leaves a folder of
storage files without it, or with one that lists fewer files, other counts or another
compression than the files have. :func:`folder_problem` says what disagrees;
:func:`rebuild_folder` then makes, in a scratch folder (never in the bag's), the metadata the
storage files call for, beside links to them (compressed files are decompressed there, as
rosbags does itself; sqlite3 files cut short are read as far as their whole pages go,
:mod:`impplan_cli.logs.recover.sqlite`), so that rosbags reads the bag as a whole one.
sqlite3 files are opened read-only and immutable, as always.

:func:`scanning_mcap_storage_class` is rosbags' mcap storage reader that falls back on a
scan (:mod:`impplan_cli.logs.recover.mcap`) for a storage file without summary or footer.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Mapping
from pathlib import Path, PurePath
from typing import Any

from impplan_cli.logs.recover import Recovery, count_text, seconds
from impplan_cli.logs.recover.sqlite import cut_short, salvage
from impplan_cli.logs.recover.sqlite_wal import apply_wal, pending_wal

SUFFIXES = {".db3": "sqlite3", ".mcap": "mcap", ".db3.zstd": "sqlite3", ".mcap.zstd": "mcap"}
"""Storage file name endings and the storage they hold."""
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"


def storage_kind(path: Path) -> str | None:
    """``sqlite3`` or ``mcap`` for a storage file's name, else None."""
    for suffix, kind in SUFFIXES.items():
        if path.name.endswith(suffix) and len(path.name) > len(suffix):
            return kind
    return None


def storage_files(folder: Path) -> list[Path]:
    """The folder's storage files in recording order (``bag_0.db3``, ``bag_1.db3``, ...,
    ``bag_10.db3``: by the number before the suffix)."""

    def order(path: Path) -> tuple[str, int, str]:
        stem = path.name.split(".")[0]
        m = re.match(r"^(.*?)(\d+)$", stem)
        return (m[1], int(m[2]), path.name) if m else (stem, -1, path.name)

    found = [p for p in folder.iterdir() if p.is_file() and storage_kind(p)]
    return sorted(found, key=order)


def _metadata(folder: Path) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` mapping, or None where there is none usable."""
    import yaml

    meta = folder / "metadata.yaml"
    try:  # (strict UTF-8, as rosbags reads it)
        data = yaml.safe_load(meta.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError, RecursionError):
        return None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    return info if isinstance(info, dict) else None


def folder_problem(folder: Path) -> str | None:
    """What makes the folder's ``metadata.yaml`` untrustworthy, or None where it agrees with
    the storage files (file list, storage, compression; mcap files' message counts)."""
    if not (folder / "metadata.yaml").exists():
        dbs = [p for p in storage_files(folder) if p.name.endswith(".db3")]
        cut = next(filter(None, map(cut_short, dbs)), None) or next(
            filter(None, map(pending_wal, dbs)), None
        )
        return "no metadata.yaml" + (f", and {cut}" if cut else "")
    info = _metadata(folder)
    if info is None:
        return "metadata.yaml is not a ROS 2 bag's metadata"
    if isinstance(info.get("version"), int) and info["version"] > 9:
        return None  # (a newer format: refused with its own message)
    listed = info.get("relative_file_paths")
    if not isinstance(listed, list) or not all(isinstance(x, str) for x in listed):
        return "metadata.yaml lists no storage files"
    if lacking := _lacking(info):
        return f"metadata.yaml has no {lacking}"
    names = [PurePath(x).name for x in listed]
    files = storage_files(folder)
    missing = [n for n in names if not (folder / n).is_file()]
    if missing:
        return f"metadata.yaml lists {missing[0]}, which is not in the folder"
    extra = [p.name for p in files if p.name not in names]
    if extra:
        return f"metadata.yaml does not list {extra[0]}, which is in the folder"
    storage = info.get("storage_identifier")
    for name in names:
        kind = storage_kind(folder / name)
        if kind is not None and kind != storage:
            return f"metadata.yaml names {storage} storage, but {name} is {kind}"
    for name in names:
        db3 = folder / name
        if name.endswith(".db3") and (cut := cut_short(db3) or pending_wal(db3)):
            return cut
    return _compression_problem(folder, info, names) or _count_problem(folder, info, names)


_NEEDED = (
    ("version",),
    ("storage_identifier",),
    ("message_count",),
    ("duration", "nanoseconds"),
    ("starting_time", "nanoseconds_since_epoch"),
    ("topics_with_message_count",),
)
"""The keys of ``rosbag2_bagfile_information`` that rosbags' reader needs."""
_NEEDED_PER_TOPIC = ("name", "type", "serialization_format")


def _lacking(info: dict[str, Any]) -> str | None:
    """The first key rosbags needs that ``info`` lacks (a metadata.yaml cut short or
    edited), e.g. ``message_count``; None where it has them all."""
    for path in _NEEDED:
        node: Any = info
        for key in path:
            if not isinstance(node, dict) or key not in node:
                return ".".join(path)
            node = node[key]
    for entry in info["topics_with_message_count"] or ():
        topic = entry.get("topic_metadata") if isinstance(entry, dict) else None
        if not isinstance(topic, dict):
            return "topics_with_message_count[].topic_metadata"
        if "message_count" not in entry:
            return "topics_with_message_count[].message_count"
        if missing := [key for key in _NEEDED_PER_TOPIC if key not in topic]:
            return f"topics_with_message_count[].topic_metadata.{missing[0]}"
    return None


def _compression_problem(folder: Path, info: dict[str, Any], names: list[str]) -> str | None:
    mode = str(info.get("compression_mode") or "").lower()
    fmt = str(info.get("compression_format") or "")
    for name in names:
        with (folder / name).open("rb") as f:
            zipped = f.read(4) == ZSTD_MAGIC
        if mode == "file" and not zipped:
            return (
                f"metadata.yaml names {fmt or 'zstd'} file compression, but {name} is not "
                "compressed"
            )
        if mode in ("", "none") and zipped:
            return f"metadata.yaml names no compression, but {name} is zstd-compressed"
    if names and mode != "file":
        first = _first_message(folder / names[0])
        if first is not None and mode == "message" and not first.startswith(ZSTD_MAGIC):
            return (
                f"metadata.yaml names {fmt or 'zstd'} message compression, but {names[0]}'s "
                "messages are not compressed"
            )
        if first is not None and mode != "message" and first.startswith(ZSTD_MAGIC):
            return (
                f"metadata.yaml names no compression, but {names[0]}'s messages are zstd-compressed"
            )
    return None


def _first_message(path: Path) -> bytes | None:
    """The data of the storage file's first message (sqlite3: in rowid order; mcap: in file
    order), None where there is none or it cannot be read. rosbag2's message compression
    (each message's data zstd-compressed, the file otherwise plain) shows in it: CDR data
    starts with its encapsulation header (``00 01``, ``00 00``), never with zstd's magic."""
    if storage_kind(path) == "sqlite3":
        return _first_sqlite_row(path)
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    try:
        with path.open("rb") as f:
            for record in StreamReader(f).records:  # (stops at the first message)
                if isinstance(record, Message):
                    return bytes(record.data)
    except Exception:  # cut short, or not an mcap file: rosbags says what is wrong
        return None
    return None


def _first_sqlite_row(path: Path) -> bytes | None:
    import apsw

    try:
        db = apsw.Connection(
            f"{path.resolve().as_uri()}?immutable=1",
            flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI,
        )
        try:
            row = db.execute("SELECT data FROM messages ORDER BY id LIMIT 1").fetchone()
        finally:
            db.close()
    except apsw.Error:
        return None
    return bytes(row[0]) if row else None


def _count_problem(folder: Path, info: dict[str, Any], names: list[str]) -> str | None:
    """The storage files' message counts against the metadata's: mcap files' summaries
    (cheap to read); sqlite3 files' rowid spans (two index look-ups each), counted only
    where a span disagrees (see :func:`_sqlite_count_problem`)."""
    if str(info.get("compression_mode")) == "file":
        return None
    if info.get("storage_identifier") == "sqlite3":
        return _sqlite_count_problem(folder, info, names)
    if info.get("storage_identifier") != "mcap":
        return None
    from mcap.reader import make_reader

    total = 0
    for name in names:
        try:
            with (folder / name).open("rb") as f:
                summary = make_reader(f).get_summary()
        except Exception:  # no footer: cut short or never closed
            return f"{name} has no summary (cut short, or its recorder never closed it)"
        if summary is None or summary.statistics is None:
            return f"{name} has no summary (cut short, or its recorder never closed it)"
        total += summary.statistics.message_count
    said = info.get("message_count")
    if isinstance(said, int) and said != total:
        return (
            f"metadata.yaml counts {count_text(said)} messages, the storage files hold "
            f"{count_text(total)}"
        )
    return None


def _sqlite_count_problem(folder: Path, info: dict[str, Any], names: list[str]) -> str | None:
    """sqlite3 files' message counts against metadata.yaml's, per file (``files``) and in all.

    A recorder numbers its rows 1, 2, 3, ...: a file's rowid span (its first and last id,
    two look-ups) is its count unless rows were deleted. Only where a span disagrees with
    the metadata are the rows counted (``count(*)``, one scan of the smallest index: 13 ms
    for a bag of 600 000 messages, 176 MB). Per-topic counts are not checked on every read
    (``GROUP BY topic_id`` scans every row: 0.6 s for that bag); metadata rebuilt from the
    files counts them.
    """
    from impplan_cli.logs.recover.sqlite import row_count, rowid_span

    per_file: dict[str, Any] = {}
    for entry in info.get("files") or []:
        if isinstance(entry, dict) and isinstance(entry.get("path"), str):
            per_file[PurePath(entry["path"]).name] = entry.get("message_count")
    spans: dict[str, int] = {}
    for name in names:
        span = rowid_span(folder / name)
        if span is None:
            return None  # (not a file sqlite reads: rosbags says what is wrong)
        spans[name] = span
    counted: dict[str, int | None] = {}

    def held(name: str) -> int | None:
        if name not in counted:
            counted[name] = row_count(folder / name)
        return counted[name]

    for name in names:
        want = per_file.get(name)
        if isinstance(want, int) and spans[name] != want and held(name) not in (want, None):
            return (
                f"metadata.yaml counts {count_text(want)} messages in {name}, which holds "
                f"{count_text(held(name) or 0)}"
            )
    said = info.get("message_count")
    if isinstance(said, int) and sum(spans.values()) != said:
        found = [held(name) for name in names]
        if None not in found and sum(n or 0 for n in found) != said:
            total = sum(n or 0 for n in found)
            return (
                f"metadata.yaml counts {count_text(said)} messages, the storage files hold "
                f"{count_text(total)}"
            )
    return None


def rebuild_folder(folder: Path, scratch: Path, problem: str) -> tuple[Path, Recovery]:
    """A bag folder in ``scratch`` that rosbags reads: the storage files linked (or
    decompressed) there, beside a ``metadata.yaml`` made from them.

    Raises:
        ValueError: No storage files, or files of both storages.
    """
    files = storage_files(folder)
    if files and all(p.stat().st_size == 0 for p in files):
        raise ValueError(f"{files[0].name} is empty (0 bytes)")
    files = [p for p in files if p.stat().st_size > 0]  # (a split file never written to)
    kinds = {storage_kind(p) for p in files}
    if not files:
        raise ValueError("no storage files (.db3, .mcap) in the folder")
    if len(kinds) > 1:
        raise ValueError("the folder holds both sqlite3 and mcap storage files")
    kind = kinds.pop()
    assert kind is not None
    bag = scratch / folder.name
    bag.mkdir()
    paths, cuts = [], []
    wal = False
    for src in files:
        if src.name.endswith(".zstd") or _zipped(src):
            import zstandard

            dst = bag / src.name.removesuffix(".zstd")
            with src.open("rb") as fin, dst.open("wb") as fout:
                zstandard.ZstdDecompressor().copy_stream(fin, fout)
            if kind == "sqlite3" and cut_short(dst):
                whole = dst.rename(dst.with_name(f"{dst.name}.cut"))
                try:
                    cuts.append(salvage(whole, dst).replace(".cut ", " ", 1))
                except ValueError as err:  # named as the user knows the file
                    raise ValueError(str(err).replace(whole.name, src.name)) from None
                whole.unlink()
        elif kind == "sqlite3" and cut_short(src):
            dst = bag / src.name
            cuts.append(salvage(src, dst))
        elif kind == "sqlite3" and pending_wal(src):
            dst = bag / src.name
            apply_wal(src, dst)
            wal = True
        else:
            dst = bag / src.name
            dst.symlink_to(src.resolve())
        paths.append(dst)
    old = _metadata(folder) or {}
    meta = _make_metadata(kind, paths, old)
    import yaml

    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta), encoding="utf-8")
    info = meta["rosbag2_bagfile_information"]
    count = info["message_count"]
    n = len(paths)
    if cuts:  # one note: what was cut, and what was read of the whole bag
        read = f"read {count_text(count)} messages"
        if count:
            start = info["starting_time"]["nanoseconds_since_epoch"]
            read += f" up to t = {seconds(start + info['duration']['nanoseconds'], start)}"
        lead = problem.partition(", and ")[0]  # (what else was wrong, said once)
        lead = "" if " is cut short" in lead else f"{lead}; "
        note = f"{lead}{'; '.join(cuts)}: {read}"
        return bag, Recovery("truncated", note, messages=count)
    what = "no-metadata" if problem == "no metadata.yaml" else "metadata-mismatch"
    note = (
        f"{problem}: read {count_text(count)} messages from its {n} storage "
        f"file{'s' if n != 1 else ''} directly"
    )
    if wal:  # the recorder stopped before its last checkpoint
        what = "wal"
        note = f"{problem}: read {count_text(count)} messages, its committed records included"
    return bag, Recovery(what, note, messages=count)


def cut_compressed(folder: Path) -> str | None:
    """``NAME is cut short (...)`` for the first zstd-compressed storage file of the folder
    whose stream ends before its frame does (a copy or a disk that stopped), else None.
    Each such file is decompressed to find out: only called once reading one has failed."""
    import zstandard

    for path in storage_files(folder):
        if not (path.name.endswith(".zstd") or _zipped(path)):
            continue
        stream = zstandard.ZstdDecompressor().decompressobj()
        try:
            with path.open("rb") as f:
                while block := f.read(1 << 20):
                    stream.decompress(block)
        except zstandard.ZstdError:
            return None  # corrupt, not cut: the reader's own error says so
        if not stream.eof:
            return f"{path.name} is cut short (its zstd stream ends before its frame)"
    return None


def _zipped(path: Path) -> bool:
    with path.open("rb") as f:
        return f.read(4) == ZSTD_MAGIC


def _make_metadata(kind: str, paths: list[Path], old: dict[str, Any]) -> dict[str, Any]:
    """The metadata of the storage files at ``paths`` (each opened with rosbags' storage
    reader, which counts their messages)."""
    from rosbags.rosbag2 import writer
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

    dump_qos: Any = writer.dump_qos_v8  # type: ignore[attr-defined]

    counts: dict[tuple[str, str, str, str], int] = {}
    start, end, message_mode = 2**63 - 1, 0, False
    files = []
    for path in paths:
        storage = Sqlite3Reader(path) if kind == "sqlite3" else scanning_mcap_storage_class()(path)
        storage.open()
        try:
            for c in storage.connections:
                ext: Any = c.ext
                qos = dump_qos(ext.offered_qos_profiles)
                key = (c.topic, c.msgtype, ext.serialization_format, qos)
                counts[key] = counts.get(key, 0) + c.msgcount
            m = storage.metadata
            if m.message_count:
                start, end = min(start, m.start_time), max(end, m.end_time)
            files.append({"path": path.name, "message_count": m.message_count})
        finally:
            storage.close()
        if not message_mode:
            first = _first_message(path)
            message_mode = first is not None and first.startswith(ZSTD_MAGIC)
    total = sum(counts.values())
    info = {
        "version": 8,
        "storage_identifier": kind,
        "relative_file_paths": [p.name for p in paths],
        "duration": {"nanoseconds": max(end - 1 - start, 0) if total else 0},
        "starting_time": {"nanoseconds_since_epoch": start if total else 0},
        "message_count": total,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": topic,
                    "type": msgtype,
                    "serialization_format": fmt,
                    "offered_qos_profiles": qos,
                },
                "message_count": n,
            }
            for (topic, msgtype, fmt, qos), n in counts.items()
        ],
        "compression_format": "zstd" if message_mode else "",
        "compression_mode": "message" if message_mode else "",
        "custom_data": old.get("custom_data") if isinstance(old.get("custom_data"), dict) else None,
    }
    return {"rosbag2_bagfile_information": info}


def _map_bytes(metadata: dict[str, str]) -> bytes:
    """An MCAP string map's content, as rosbags keeps a channel's metadata."""
    out = b""
    for key, value in metadata.items():
        for text in (key, value):
            raw = text.encode()
            out += struct.pack("<I", len(raw)) + raw
    return out


_NOT_CUT = {"File magic is invalid.", "Profile is not ros2.", "Unexpected record."}
"""rosbags' words for an mcap storage file that no scan makes readable."""


def scanning_mcap_storage_class() -> type[Any]:
    """rosbags' mcap storage reader, reading a file without summary or footer by a scan.

    After ``open()``, ``recovery`` holds the notes of a scan (empty for a whole file).
    """
    from rosbags.interfaces import Connection, ConnectionExtRosbag2
    from rosbags.rosbag2 import storage_mcap as sm
    from rosbags.rosbag2.errors import ReaderError

    from impplan_cli.logs.recover.mcap import notes, scan_mcap

    class ScanningMcapStorage(sm.McapReader):
        """rosbags' mcap storage, falling back on a scan of the records."""

        recovery: list[Recovery]

        def _open(self) -> None:
            self.recovery = []
            try:
                super()._open()
                return
            except ReaderError as err:
                if str(err) in _NOT_CUT or "seems to be empty" in str(err):
                    raise
                assert self.bio is not None
                try:
                    scan = scan_mcap(self.bio)
                except ValueError as err:
                    raise ReaderError(str(err)) from None
            for store in (self.schemas, self.channels, self.chunks, self.connections):
                store.clear()
            summary = scan.summary
            for sid, s in summary.schemas.items():
                self.schemas[sid] = sm.Schema(sid, s.name, s.encoding, s.data.decode())
            for cid, c in summary.channels.items():
                schema = self.schemas.get(c.schema_id)
                meta = _map_bytes(c.metadata)
                self.channels[cid] = sm.Channel(
                    cid, schema.name if schema else "", c.topic, c.message_encoding, meta
                )
                self.connections.append(
                    Connection(
                        cid,
                        c.topic,
                        schema.name if schema else "",
                        sm.get_msgdef(schema),
                        "",
                        0,
                        ConnectionExtRosbag2(c.message_encoding, sm.get_qos(meta)),
                        self,
                    )
                )
            for ci in summary.chunk_indexes:
                self.chunks.append(
                    sm.ChunkInfo(
                        ci.message_start_time,
                        ci.message_end_time,
                        ci.chunk_start_offset,
                        ci.chunk_length,
                        dict(ci.message_index_offsets),
                        ci.message_index_length,
                        ci.compression,
                        ci.compressed_size,
                        ci.uncompressed_size,
                        dict(scan.chunk_counts.get(ci.chunk_start_offset, {})),
                    )
                )
            stats = summary.statistics
            assert stats is not None
            self.data_end = scan.end
            counts = stats.channel_message_counts
            self.connections = [c._replace(msgcount=counts.get(c.id, 0)) for c in self.connections]
            n, t0, t1 = stats.message_count, stats.message_start_time, stats.message_end_time
            self.statistics = sm.Statistics(
                n, len(self.schemas), len(self.channels), 0, 0, len(self.chunks), t0, t1, counts
            )
            self.metadata = self.metadata._replace(
                duration=t1 - t0 + 1 if n else 0,
                start_time=t0 if n else sm.MAXSIZE,
                end_time=t1 + 1 if n else 0,
                message_count=n,
            )
            self.recovery = [
                Recovery(r.kind, f"{Path(str(self.path)).name}: {r.note}", r.messages, r.lost_s)
                for r in notes(scan)
            ]

    return ScanningMcapStorage


def use_scanning_mcap_storage(reader: Any) -> None:
    """Make a rosbags ``rosbag2.Reader`` of a bag directory read its mcap files with
    :func:`scanning_mcap_storage_class` (whole files exactly as before)."""
    directory: Any = getattr(reader, "storage", None)
    plugins = getattr(directory, "STORAGE_PLUGINS", None)
    if isinstance(plugins, Mapping) and "mcap" in plugins and hasattr(directory, "storages"):
        directory.STORAGE_PLUGINS = {**plugins, "mcap": scanning_mcap_storage_class()}
