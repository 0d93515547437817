"""One entry point for every log format: :func:`open_log`.

The container is read by rosbags (ROS 1 bags, ROS 2 bags with sqlite3 or mcap
storage) or by the mcap library (bare MCAP files of any profile). Messages come
out as raw bytes with integer-nanosecond log times; decoding is a separate,
explicit step (:meth:`Log.decode`), so topics that are not needed are never
decoded and an unknown type on such a topic does no harm.

Example:
    >>> with open_log("walk.mcap") as log:                     # doctest: +SKIP
    ...     for msg in log.messages(["/odom"]):
    ...         odom = log.decode(msg.topic, msg.data)
"""

from __future__ import annotations

import re
import tempfile
from collections.abc import Collection, Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple, cast

from impplan_cli.errors import ConfigError, ImpplanError, InputError, LogError
from impplan_cli.logs.decoding import Decoder, Decoding, TopicInfo
from impplan_cli.logs.formats import LogFormat, bag_root, detect_format
from impplan_cli.logs.recover import Recovery, count_text
from impplan_cli.logs.typestores import DeferredTypestore, is_ros1
from impplan_cli.logs.writers import normalize_msgtype
from impplan_cli.outputs import note_input


class RawMessage(NamedTuple):
    """One message as stored: topic, log time in integer nanoseconds, serialised bytes."""

    topic: str
    t_ns: int
    data: bytes


class Log(Decoding):
    """An open log. Use :func:`open_log` to make one, as a context manager; its messages are
    decoded by the methods of :class:`~impplan_cli.logs.decoding.Decoding`."""

    def __init__(
        self,
        path: Path,
        fmt: LogFormat,
        *,
        distro: str = "humble",
        msg_dirs: Sequence[str | Path] = (),
        strict: bool = False,
    ) -> None:
        self.path = path
        self.format = fmt
        self.profile = ""
        self.topics: dict[str, TopicInfo] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.metadata: dict[str, dict[str, str]] = {}
        self.definitions = "stored"
        """Where the message definitions come from: ``stored`` (in the log), or the name of
        the distribution whose standard types a bag without them is read with."""
        self.recovered: list[Recovery] = []
        """What was read of a log that is not whole (grows while messages are read, as a
        chunk that cannot be read is skipped)."""
        self.strict = strict
        self._distro = distro
        self._msg_dirs = tuple(msg_dirs)
        self._decoders: dict[str, Decoder] = {}
        self._reader: Any = None
        self._stream: Any = None
        self._connections: dict[str, list[Any]] = {}
        self._channels: dict[str, Any] = {}
        self._scratch: tempfile.TemporaryDirectory[str] | None = None
        self._bad_records: dict[int, tuple[int, set[tuple[int, int]]]] = {}
        """ROS 1 chunks with records that do not parse: their note's place in
        :attr:`recovered` and the records' (offset, time)."""

    # -- lifetime --------------------------------------------------------------------------

    def __enter__(self) -> Log:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
        if isinstance(exc, ImpplanError) and self.recovered:
            from impplan_cli.logs.recover import tell_not_whole

            tell_not_whole(exc, self.path, self.recovered)

    def close(self) -> None:
        """Release the files."""
        if self._reader is not None and self.format.is_rosbag:
            self._reader.close()
        if self._stream is not None:
            self._stream.close()
        self._reader = self._stream = None
        if self._scratch is not None:
            self._scratch.cleanup()
            self._scratch = None

    @property
    def message_count(self) -> int:
        """Messages in the log, all topics."""
        return sum(info.count for info in self.topics.values())

    @property
    def size_bytes(self) -> int:
        """Bytes on disk (all files of a ROS 2 bag)."""
        if self.path.is_dir():
            return sum(f.stat().st_size for f in self.path.iterdir() if f.is_file())
        return self.path.stat().st_size

    def _cut_in_header(self) -> LogError | None:
        """The error for a file that ends inside its first record, if it does."""
        from impplan_cli.logs.formats import MCAP_MAGIC, ROS1_MAGIC
        from impplan_cli.logs.recover import header_cut

        if self.format not in (LogFormat.MCAP, LogFormat.ROS1) or not self.path.is_file():
            return None
        ros1 = self.format is LogFormat.ROS1
        size = header_cut(self.path, ROS1_MAGIC if ros1 else MCAP_MAGIC, ros1)
        if size is None:
            return None
        return LogError(
            "log cut short inside its header: nothing of it can be read",
            value=f"{count_text(size)} bytes",
            path=self.path,
            hint="copy the log again from where it was recorded (is this copy whole?)",
        )

    def _corrupt(self, err: BaseException) -> LogError:
        detail = str(err).strip() or type(err).__name__
        version = re.search(r"Rosbag2 version (\d+) not supported", detail)
        if version:  # rosbags' words for a metadata.yaml newer than it reads
            return LogError(
                f"ROS 2 bag metadata version {version[1]} is not supported",
                value=str(self.path / "metadata.yaml" if self.path.is_dir() else self.path),
                path=self.path,
                hint="versions 2 to 9 are read (a newer rosbags may read more)",
            )
        return LogError(
            "truncated or corrupt log",
            value=detail[:200],
            path=self.path,
            hint=_REPAIR_HINTS[self.format],
        )

    # -- opening ---------------------------------------------------------------------------

    def _open(self) -> None:
        try:
            if self.format is LogFormat.MCAP:
                self._open_mcap()
            else:
                self._open_rosbag()
        except InputError:  # already says what is wrong (a log, a --distro, a --msg-dir)
            self.close()
            raise
        except Exception as err:  # a backend's failure is wrapped once, here
            self.close()
            raise self._cut_in_header() or self._corrupt(err) from err
        if not self.topics or self.message_count == 0:
            self.close()
            found = "; ".join(r.note for r in self.recovered) or None
            hint = (  # a file cut before its first whole chunk or message record
                "nothing before the damage can be read: copy the log again from where it was "
                "recorded (is this copy whole?)"
                if found
                else "record some data first"
            )
            raise LogError("log has no messages", value=found, path=self.path, hint=hint)

    def _open_rosbag(self) -> None:
        from impplan_cli.logs.recover import ros1, ros2

        source = self.path
        if self.format is LogFormat.ROS1 and source.suffix != ".bag":
            # rosbags tells ROS 1 from ROS 2 by the suffix; the format was detected by content.
            self._scratch = tempfile.TemporaryDirectory(prefix="impplan-")
            source = Path(self._scratch.name) / f"{source.name}.bag"
            source.symlink_to(self.path.resolve())
        if self.format is not LogFormat.ROS1:
            problem = ros2.folder_problem(self.path)
            if problem is not None:
                source = self._rebuilt(problem)
        if self.format is LogFormat.ROS1 and ros1.needs_scan(source):
            self._refuse_strict(
                "ROS 1 bag not indexed (never closed) or cut short",
                "drop --strict to read its whole chunks by scanning",
            )
            reader = self._any_reader(source, ros1.scanning_reader_class())
        else:
            try:
                reader = self._any_reader(source, None)
            except EOFError:  # a compressed storage file cut short (found only by reading it)
                cut = None if source != self.path else ros2.cut_compressed(self.path)
                if cut is None:
                    raise
                # mcap storage: the scan of the decompressed part notes what it read
                mcap = self.format is LogFormat.ROS2_MCAP
                reader = self._any_reader(self._rebuilt(cut, noted=not mcap), None)
            except Exception as err:
                if self.format is not LogFormat.ROS1 or self.strict or "index" not in str(err):
                    raise
                # An index section cut short: the chunks before it are read by scanning.
                reader = self._any_reader(source, ros1.scanning_reader_class())
        for sub in reader.readers:
            self.recovered.extend(getattr(sub, "recovery", None) or [])
            for storage in getattr(getattr(sub, "storage", None), "storages", None) or []:
                self.recovered.extend(getattr(storage, "recovery", None) or [])
        self._reader = reader
        self.profile = "ros1" if self.format is LogFormat.ROS1 else "ros2"
        from rosbags.interfaces import MessageDefinitionFormat

        if reader.connections and all(
            c.msgdef.format == MessageDefinitionFormat.NONE for c in reader.connections
        ):
            self.definitions = self._distro.lower()
            if self.format is not LogFormat.ROS1 and is_ros1(self._distro):
                raise ConfigError(
                    "this ROS 2 bag stores no message definitions, and --distro names ROS 1's",
                    value=self._distro,
                    path=self.path,
                    hint="pass the ROS 2 distribution it was recorded with, e.g. --distro humble",
                )
        for conn in reader.connections:
            self._connections.setdefault(conn.topic, []).append(conn)
        for name, info in reader.topics.items():
            self.topics[name] = TopicInfo(
                name=name,
                msgtype=normalize_msgtype(info.msgtype or "unknown/msg/Unknown"),
                count=int(info.msgcount),
                encoding="ros1" if self.format is LogFormat.ROS1 else "cdr",
            )
        if reader.message_count:
            self.start_ns = int(reader.start_time)
            self.end_ns = int(reader.end_time) - 1  # rosbags reports one past the last
        if self.format is not LogFormat.ROS1:
            custom: dict[str, str] = {}
            for sub in reader.readers:
                # rosbags keeps metadata.yaml's custom_data on the bag's directory reader.
                meta = getattr(getattr(sub, "storage", None), "metadata", None)
                custom.update(getattr(meta, "custom", None) or {})
            for key, value in custom.items():
                group, _, field = key.partition(".")
                self.metadata.setdefault(group, {})[field or group] = value

    def _any_reader(self, source: Path, ros1_class: type[Any] | None) -> Any:
        """rosbags' AnyReader of ``source``, opened; ROS 1 bags with ``ros1_class``."""
        from rosbags.highlevel import AnyReader

        store = DeferredTypestore(self._distro, self._msg_dirs)
        # AnyReader reads only the default store's ``fielddefs``, for bags without definitions.
        reader = AnyReader([source], default_typestore=cast(Any, store))
        if self.format is LogFormat.ROS1:
            # rosbags' ROS 1 reader builds an object per message at open; this subclass
            # reads the per-message index only when messages are iterated.
            from impplan_cli.logs.fast.ros1 import lazy_index_reader_class
            from impplan_cli.logs.recover.ros1 import tolerant_reader_class

            sub = tolerant_reader_class(ros1_class or lazy_index_reader_class())(source)
            sub.on_bad_chunk = self._bad_ros1_chunk  # a chunk that cannot be read: skipped
            sub.on_bad_record = self._bad_ros1_record  # and a message record
            reader.readers = [sub]
        else:
            from impplan_cli.logs.fast.sqlite import use_countless_storage
            from impplan_cli.logs.recover.ros2 import use_scanning_mcap_storage

            for sub in reader.readers:
                if self.format is LogFormat.ROS2_SQLITE3:
                    # rosbags' sqlite3 storage counts every message at open; a bag directory's
                    # counts come from its metadata.yaml, so this subclass leaves that scan out.
                    use_countless_storage(sub)
                elif not self.strict:  # mcap storage files cut short are read by a scan
                    use_scanning_mcap_storage(sub)
        reader.open()
        return reader

    def _rebuilt(self, problem: str, *, noted: bool = True) -> Path:
        """The bag folder rebuilt in a scratch folder from its storage files
        (:func:`impplan_cli.logs.recover.ros2.rebuild_folder`), noted as recovered; refused
        with ``--strict``."""
        from impplan_cli.logs.recover import ros2

        self._refuse_strict(problem, "drop --strict to read its storage files directly")
        self._scratch = tempfile.TemporaryDirectory(prefix="impplan-")
        try:
            source, note = ros2.rebuild_folder(self.path, Path(self._scratch.name), problem)
        except ValueError as err:
            raise LogError(
                f"{problem}, and its storage files cannot be read",
                value=str(err),
                path=self.path,
                hint=_REPAIR_HINTS[self.format],
            ) from None
        if noted and "has no summary" not in problem:  # (else the storage file's note says it)
            self.recovered.append(note)
        return source

    def _refuse_strict(self, what: str, hint: str) -> None:
        """Raise a LogError with ``--strict``, where the log is not whole."""
        if self.strict:
            raise LogError(what, value="--strict", path=self.path, hint=hint)

    def _bad_chunk(self, index: Any, err: Exception) -> None:
        """A chunk of an MCAP file that cannot be read: skipped and noted, or with
        ``--strict`` an error."""
        self._skip_chunk(
            err, index.chunk_start_offset, index.message_start_time, index.message_end_time
        )

    def _bad_ros1_chunk(self, info: Any, err: Exception) -> None:
        """A chunk of a ROS 1 bag that does not decompress: skipped and noted, or with
        ``--strict`` an error."""
        self._skip_chunk(
            err, info.pos, info.start_time, info.end_time - 1, "it does not decompress"
        )

    def _bad_ros1_record(self, info: Any, entry: Any, err: Exception) -> None:
        """A message record of a ROS 1 bag that does not parse: skipped and noted with the
        others of its chunk (one note a chunk, each record counted once however often the
        messages are read), or with ``--strict`` an error."""
        if self.strict:
            raise self._corrupt(err)
        from impplan_cli.logs.recover.ros1 import bad_records_note

        at, seen = self._bad_records.setdefault(info.pos, (len(self.recovered), set()))
        seen.add((entry.offset, entry.time))
        note = bad_records_note(
            info.pos, len(seen), info.start_time, info.end_time - 1, self.start_ns
        )
        if at == len(self.recovered):
            self.recovered.append(note)
        else:
            self.recovered[at] = note

    def _skip_chunk(self, err: Exception, at: int, lo_ns: int, hi_ns: int, *why: str) -> None:
        if self.strict:
            raise self._corrupt(err)
        from impplan_cli.logs.recover.mcap import bad_chunk_note

        note = bad_chunk_note(at, lo_ns, hi_ns, self.start_ns, *why)
        if note not in self.recovered:
            self.recovered.append(note)

    def _open_mcap(self) -> None:
        from impplan_cli.logs.recover.mcap import TolerantReader, notes, scan_mcap, summary_or_none

        self._stream = self.path.open("rb")
        self._reader = TolerantReader(self._stream, on_bad_chunk=self._bad_chunk)
        header = self._reader.get_header()
        self.profile = header.profile
        summary = summary_or_none(self._reader)
        if summary is None:
            self._refuse_strict(
                "MCAP file has no summary section (cut short, or never closed)",
                "drop --strict to read its whole records by scanning; `mcap recover` writes "
                "them to a new file",
            )
            scan = scan_mcap(self._stream)
            self._reader = TolerantReader(self._stream, on_bad_chunk=self._bad_chunk, scan=scan)
            summary = scan.summary
            self.recovered.extend(notes(scan))
        stats = summary.statistics
        assert stats is not None
        counts = stats.channel_message_counts
        by_topic: dict[str, list[Any]] = {}
        for channel in summary.channels.values():
            by_topic.setdefault(channel.topic, []).append(channel)
        for topic, channels in by_topic.items():
            channel = channels[0]
            schema = summary.schemas.get(channel.schema_id)
            self._channels[topic] = (channel, schema)
            self.topics[topic] = TopicInfo(
                name=topic,
                msgtype=normalize_msgtype(schema.name) if schema else "unknown/msg/Unknown",
                count=sum(int(counts.get(c.id, 0)) for c in channels),
                encoding=channel.message_encoding,
            )
        self.start_ns = int(stats.message_start_time)
        self.end_ns = int(stats.message_end_time)
        for record in self._reader.iter_metadata():
            self.metadata[record.name] = dict(record.metadata)

    # -- messages --------------------------------------------------------------------------

    def messages(
        self,
        topics: Collection[str] | None = None,
        *,
        start_ns: int | None = None,
        stop_ns: int | None = None,
    ) -> Iterator[RawMessage]:
        """Messages of ``topics`` (all when None) in log-time order, within [start_ns, stop_ns)."""
        if topics is not None:
            self.check_topics(topics)
        try:
            if self.format is LogFormat.MCAP:
                selected = None if topics is None else list(topics)
                for _, channel, message in self._reader.iter_messages(
                    topics=selected, starting_at=start_ns, ending_before=stop_ns
                ):
                    yield RawMessage(channel.topic, message.log_time, message.data)
            else:
                conns = [] if topics is None else [c for t in topics for c in self._connections[t]]
                for conn, t_ns, data in self._reader.messages(
                    connections=conns, start=start_ns, stop=stop_ns
                ):
                    yield RawMessage(conn.topic, t_ns, data)
        except LogError:
            raise
        except Exception as err:
            raise self._corrupt(err) from err


def log_root(path: str | Path) -> tuple[Path, LogFormat]:
    """The log ``path`` stands for (a ROS 2 bag's directory for any of its files) and its
    format.

    Raises:
        LogError: The path does not exist or is not a log impplan reads.
    """
    path = Path(path)
    fmt = detect_format(path)
    if fmt.is_rosbag and fmt is not LogFormat.ROS1:
        path = bag_root(path)
        if path.name == "metadata.yaml":
            path = path.parent
    return path, fmt


def open_log(
    path: str | Path,
    *,
    distro: str = "humble",
    msg_dirs: Sequence[str | Path] = (),
    strict: bool = False,
) -> Log:
    """Open the log at ``path`` in whatever format it is; never modifies it.

    A log that is not whole (a ROS 1 bag never closed or cut short, an MCAP file without
    summary or cut mid-record, a ROS 2 bag folder without or with a wrong metadata.yaml) is
    read as far as its records are whole, and :attr:`Log.recovered` says what was read;
    a chunk that cannot be read is skipped and noted.

    Args:
        path: An MCAP file, a ROS 1 bag, or a ROS 2 bag directory (or one of its files).
        distro: Standard definitions for bags that store none (early ROS 2 bags).
        msg_dirs: Folders of ``.msg`` files for custom types.
        strict: Refuse a log that is not whole (LogError) instead of reading what is there.

    Raises:
        LogError: Missing, not a log, truncated, corrupt, or empty.
    """
    path, fmt = log_root(path)
    note_input(path)
    for folder in msg_dirs:  # checked whether or not this log needs them
        if not Path(folder).is_dir():
            hint = "give a folder of .msg files"
            raise ConfigError("--msg-dir is not a directory", value=str(folder), hint=hint)
    log = Log(path, fmt, distro=distro, msg_dirs=msg_dirs, strict=strict)
    log._open()
    return log


_REPAIR_HINTS = {
    LogFormat.MCAP: "`mcap recover LOG -o FIXED.mcap` writes the readable records to a new file",
    LogFormat.ROS1: "`rosbag reindex` rebuilds a bag cut short while recording (on a copy: it "
    "rewrites the bag)",
    LogFormat.ROS2_SQLITE3: "check that the .db3 files metadata.yaml lists are there and whole "
    "(`sqlite3 FILE.db3 'PRAGMA integrity_check'`); `ros2 bag reindex` rebuilds metadata.yaml",
    LogFormat.ROS2_MCAP: "`mcap recover` on the bag's .mcap files writes their readable records; "
    "`ros2 bag reindex` rebuilds metadata.yaml",
}
"""What to do with a truncated or corrupt log, per format."""
