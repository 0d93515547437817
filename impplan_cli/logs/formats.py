"""Detect a log's container format from its first bytes or its metadata."""

from __future__ import annotations

import enum
from pathlib import Path

from impplan_cli.errors import LogError

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0\n"
SQLITE_MAGIC = b"SQLite format 3\x00"


class LogFormat(str, enum.Enum):
    """The container formats impplan reads and writes."""

    MCAP = "mcap"
    """A bare MCAP file (ros2, ros1 or json profile)."""
    ROS2_SQLITE3 = "ros2-sqlite3"
    """A ROS 2 bag directory with sqlite3 storage."""
    ROS2_MCAP = "ros2-mcap"
    """A ROS 2 bag directory with mcap storage."""
    ROS1 = "ros1"
    """A ROS 1 bag, version 2.0."""

    @property
    def is_rosbag(self) -> bool:
        """Whether rosbags' readers open this format."""
        return self is not LogFormat.MCAP


def _head(path: Path, size: int = 16) -> bytes:
    try:
        with path.open("rb") as f:
            return f.read(size)
    except OSError as err:
        raise LogError("cannot read the file", value=err.strerror, path=path) from None


def bag_root(path: Path) -> Path:
    """The directory of a ROS 2 bag when ``path`` is one of its storage files, else ``path``
    (a folder without metadata.yaml is given as the folder, not as one of its files)."""
    if (
        path.is_file()
        and path.suffix in {".db3", ".mcap"}
        and (path.parent / "metadata.yaml").exists()
    ):
        return path.parent
    return path


def _storage_format(folder: Path) -> LogFormat | None:
    """The storage of a folder's ROS 2 storage files (a bag without metadata.yaml)."""
    from impplan_cli.logs.recover.ros2 import storage_files, storage_kind

    kinds = {storage_kind(p) for p in storage_files(folder)}
    if kinds == {"sqlite3"}:
        return LogFormat.ROS2_SQLITE3
    if kinds == {"mcap"}:
        return LogFormat.ROS2_MCAP
    return None


def detect_format(path: str | Path) -> LogFormat:
    """The format of the log at ``path``.

    A ROS 2 bag is given as its directory (or as its ``metadata.yaml``); a ``.db3``
    file inside a bag directory stands for the whole bag; a bare ``.mcap`` file
    is read as MCAP even when it lies inside a bag directory.

    Raises:
        LogError: The path does not exist or is not a log impplan reads.
    """
    path = Path(path)
    if not path.exists():
        raise LogError("no such file or directory", path=path, hint="check the path")
    if path.name == "metadata.yaml":
        path = path.parent
    if path.is_dir():
        meta = path / "metadata.yaml"
        found = _storage_format(path)
        if not meta.exists():
            if found is not None:  # a bag whose recorder never wrote its metadata.yaml
                return found
            raise LogError(
                "directory is not a ROS 2 bag (no metadata.yaml, no .db3 or .mcap files)",
                path=path,
                hint="give a ROS 2 bag directory, a ROS 1 .bag or an .mcap file",
            )
        text = meta.read_text(errors="replace")
        if "storage_identifier: mcap" in text:
            return LogFormat.ROS2_MCAP
        if "storage_identifier: sqlite3" in text:
            return LogFormat.ROS2_SQLITE3
        if found is not None and "storage_identifier" not in text:
            return found  # a metadata.yaml cut short: read from the storage files
        _check_yaml(text, meta)
        raise LogError(
            "unknown ROS 2 storage in metadata.yaml", path=meta, hint="use sqlite3 or mcap"
        )
    head = _head(path)
    if head.startswith(MCAP_MAGIC):
        return LogFormat.MCAP
    if head.startswith(ROS1_MAGIC):
        return LogFormat.ROS1
    if head.startswith(SQLITE_MAGIC) and bag_root(path) != path:
        return LogFormat.ROS2_SQLITE3
    if head and any(magic.startswith(head) for magic in (MCAP_MAGIC, ROS1_MAGIC)):
        raise LogError(  # a file no longer than a part of its magic: copied or written short
            "log cut short inside its header: nothing of it can be read",
            value=f"{len(head)} bytes",
            path=path,
            hint="copy the log again from where it was recorded (is this copy whole?)",
        )
    if head.startswith(b"#ROSBAG"):
        raise LogError(
            "unsupported ROS 1 bag version",
            value=head.split(b"\n")[0].decode(errors="replace"),
            path=path,
            hint="only bag version 2.0 is supported; migrate it with `rosbag fix`",
        )
    raise LogError(
        "not a log impplan reads",
        value=f"first bytes {head[:8]!r}",
        path=path,
        hint="give an MCAP file, a ROS 1 bag or a ROS 2 bag directory",
    )


def _check_yaml(text: str, meta: Path) -> None:
    """Raise a LogError naming the first problem of a ``metadata.yaml`` that is not YAML."""
    import yaml

    try:
        yaml.safe_load(text)
    except yaml.YAMLError as err:
        where = getattr(err, "problem_mark", None)
        at = f" (line {where.line + 1})" if where is not None else ""
        raise LogError(
            f"metadata.yaml is not valid YAML{at}",
            value=str(getattr(err, "problem", None) or err).splitlines()[0],
            path=meta,
            hint="repair it, or rebuild it with `ros2 bag reindex`",
        ) from None
