"""Find the logs in folders: every format :mod:`.formats` detects, a ROS 2 bag as one log.

``impplan errors DIR`` and ``impplan replay DIR`` read every log below ``DIR``:

- a folder with a ``metadata.yaml`` is one ROS 2 bag (its storage files are not counted
  again, and nothing below it is searched); so is a folder without one that holds sqlite3
  storage files (``.db3``, ``.db3.zstd``: only ever a ROS 2 bag's), a bag whose recorder
  was killed before it wrote its metadata;
- a file is a log when its first bytes say so (MCAP, ROS 1 bag), whatever its name;
- a file named like a log (``.mcap``, ``.bag``, ``.db3``) that is not one is a bad log, reported
  as such; any other file (a README, a JSON result, a profile) is not a log and is left out;
- hidden files and folders (``.git``, ``.cache``) are not searched, nor links to folders.

A URL (``s3://...``, ``gs://...``, ``https://...``, ``file://...``: anything fsspec opens) names
one log file as it is; it is read where the work runs (:func:`is_url`).
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from impplan_cli.errors import ImpplanError, LogError
from impplan_cli.logs.formats import MCAP_MAGIC, ROS1_MAGIC, detect_format

LOG_SUFFIXES = (".mcap", ".bag", ".db3")
"""Names of log files: such a file that is not a log is reported, not left out."""

_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*(::[A-Za-z][A-Za-z0-9+.-]*)*://")


def is_url(text: str) -> bool:
    """Whether ``text`` is a URL (``scheme://...``, fsspec's chained ``simplecache::s3://...``)
    rather than a path."""
    return bool(_URL.match(text))


@dataclass(frozen=True)
class Found:
    """The logs found under the inputs.

    Attributes:
        logs: Each log once, in the order given (a folder's in name order): paths as given
            joined with the names below them, or URLs.
        bad: ``(path, message)`` of each input that is not a log (its one-line error).
        searched: Whether any input was a folder that was searched (then the result is a
            fleet's even when it holds one log).
    """

    logs: tuple[str, ...]
    bad: tuple[tuple[str, str], ...] = ()
    searched: bool = False


def find_logs(inputs: list[str] | tuple[str, ...]) -> Found:
    """The logs named by ``inputs``: logs, folders to search, or URLs.

    A log given twice (or found in two folders given) is read once. An input that does not
    exist, or a folder that holds no log, is an entry of :attr:`Found.bad` rather than an
    exception: the others are still read.
    """
    logs: list[str] = []
    bad: list[tuple[str, str]] = []
    seen: set[str] = set()
    searched = False

    def add(path: str) -> None:
        key = path if is_url(path) else os.path.realpath(path)
        if key not in seen:
            seen.add(key)
            logs.append(path)

    for given in inputs:
        if is_url(given):
            add(given)
            continue
        path = Path(given)
        if path.is_dir() and not is_bag_folder(path):
            searched = True
            before = len(logs) + len(bad)
            _search(path, add, bad)
            if len(logs) + len(bad) == before:
                bad.append((given, LogError("no logs in this folder", path=given).message))
            continue
        try:
            detect_format(path)
        except ImpplanError as err:
            bad.append((given, err.message))
            continue
        add(given)
    return Found(tuple(logs), tuple(bad), searched)


def is_bag_folder(folder: Path) -> bool:
    """Whether ``folder`` is one ROS 2 bag: it has a ``metadata.yaml``, or holds sqlite3
    storage files (a bag without its metadata; ``.mcap`` files alone are MCAP logs)."""
    from impplan_cli.logs.recover.ros2 import storage_files, storage_kind

    if (folder / "metadata.yaml").is_file():
        return True
    try:
        return any(storage_kind(p) == "sqlite3" for p in storage_files(folder))
    except OSError:
        return False


def _search(folder: Path, add: Callable[[str], None], bad: list[tuple[str, str]]) -> None:
    """Every log below ``folder`` (in name order) to ``add``, files named like logs that are
    not to ``bad``."""
    for root, dirs, files in os.walk(folder):
        here = Path(root)
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        bags = [d for d in dirs if is_bag_folder(here / d)]
        dirs[:] = [d for d in dirs if d not in bags]  # a bag is one log: not searched within
        entries = [(name, True) for name in bags]
        entries += [(name, False) for name in files if not name.startswith(".")]
        for name, is_bag in sorted(entries):
            path = here / name
            if is_bag or _looks_like_log(path):
                _add_checked(path, add, bad)
            elif name.lower().endswith(LOG_SUFFIXES):
                bad.append((str(path), _not_a_log(path)))


def _add_checked(path: Path, add: Callable[[str], None], bad: list[tuple[str, str]]) -> None:
    try:
        detect_format(path)
    except ImpplanError as err:
        bad.append((str(path), err.message))
        return
    add(str(path))


def _looks_like_log(path: Path) -> bool:
    """Whether the file starts like an MCAP file or a ROS 1 bag (any version)."""
    try:
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError:
        return False
    return head.startswith(MCAP_MAGIC) or head.startswith(ROS1_MAGIC[:7])


def _not_a_log(path: Path) -> str:
    try:
        detect_format(path)
    except ImpplanError as err:
        return err.message
    return LogError("not a log impplan reads", path=path).message


@contextmanager
def local_log(log: str) -> Iterator[str]:
    """A path to read ``log`` from: the path itself, or for a URL a copy fetched with fsspec
    into a temporary folder (removed afterwards).

    Raises:
        LogError: The URL cannot be opened (no such file, no fsspec backend for its scheme).
    """
    if not is_url(log):
        yield log
        return
    import fsspec

    with tempfile.TemporaryDirectory(prefix="impplan-url-") as scratch:
        chained = log if "::" in log else f"simplecache::{log}"
        try:
            local = fsspec.open_local(chained, simplecache={"cache_storage": scratch})
        except (OSError, ValueError, ImportError) as err:
            text = " ".join(str(err).split()) or type(err).__name__
            raise LogError(
                "cannot fetch the log", value=text, path=log, hint="check the URL and its access"
            ) from None
        path = local[0] if isinstance(local, list) else local
        name = Path(scratch) / Path(log.split("::")[-1].rstrip("/")).name
        if Path(path) != name and not name.exists():
            os.symlink(path, name)  # the log's own name (in messages and the format's detection)
            path = str(name)
        yield str(path)
