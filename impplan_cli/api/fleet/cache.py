"""A folder of per-log results (``--cache DIR``), so that a nightly run reads only new logs.

An entry's key is the SHA-256 of what the result depends on: the log's content (its bytes; a
ROS 2 bag's files, :func:`impplan_cli.api.replay_inputs.sha256_of`), the command, its options
(with the content of every file among them: a profile, a schedule, message definitions) and
impplan's version. A log that changes, an option or file that changes, or another version,
gives another key, so the result is computed again; nothing is ever invalidated by hand (remove
the folder to empty it).

Entries are written by the workers (the folder must be one they all see: a local folder for
``--jobs``, a shared file system for a cluster), each at once: a temporary folder renamed into
place, so that two runs writing the same entry, or a run stopped midway, leave a whole entry
or none.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from impplan_cli.api.replay_inputs import sha256_of
from impplan_cli.errors import ConfigError

RESULT = "result.json"
"""The entry's result, beside the files it holds (a replay's report pages)."""


def content_digest(path: str | Path) -> str:
    """SHA-256 of a log (a file, or a bag folder's files and their names), hex."""
    digest = sha256_of(Path(path))
    if digest is None:
        raise ConfigError("no such file or directory", path=path, hint="check the path")
    return digest


def options_digest(kind: str, options: Mapping[str, Any], version: str) -> str:
    """SHA-256 of a command's options (JSON; files among them by their digest), hex."""
    text = json.dumps({"kind": kind, "version": version, "options": options}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def file_digests(paths: list[str | Path] | tuple[str | Path, ...]) -> list[str | None]:
    """Digests of option files (a folder: of its files), for :func:`options_digest`."""
    return [sha256_of(Path(p)) for p in paths]


def entry_key(log_digest: str, options: str) -> str:
    """The key of a log's result under some options."""
    return hashlib.sha256(f"{log_digest}:{options}".encode()).hexdigest()


class Cache:
    """Results by key under ``folder``: ``folder/ab/abcdef.../result.json`` and its files."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder).expanduser()

    def __repr__(self) -> str:
        return f"Cache({str(self.folder)!r})"

    def check(self) -> None:
        """The folder exists, or can be made, and is writable.

        Raises:
            ConfigError: It is a file, or cannot be made or written.
        """
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=self.folder, prefix=".probe."):
                pass
        except OSError as err:
            raise ConfigError(
                "cannot use this folder as the cache",
                value=f"{type(err).__name__}: {err.strerror or err}",
                path=self.folder,
                hint="give --cache a writable folder (or a new one)",
            ) from None

    def _entry(self, key: str) -> Path:
        return self.folder / key[:2] / key

    def get(self, key: str) -> tuple[dict[str, Any], Path] | None:
        """The stored result and its entry folder (with any files), or None."""
        entry = self._entry(key)
        try:
            text = (entry / RESULT).read_text(encoding="utf-8")
            result = json.loads(text)
        except (OSError, ValueError):  # absent, or not written by this cache
            return None
        return (result, entry) if isinstance(result, dict) else None

    def put(self, key: str, result: Mapping[str, Any], files: Mapping[str, bytes] = {}) -> None:
        """Store ``result`` (JSON) and ``files`` under ``key``, at once; an entry another run
        stored meanwhile is left as it is (it holds the same). A cache that cannot be written
        costs the next run its time, not this run its result: the error is swallowed."""
        entry = self._entry(key)
        try:
            entry.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{key[:12]}.", dir=entry.parent))
        except OSError:
            return
        try:
            for name, data in files.items():
                target = tmp / name
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(data)
            (tmp / RESULT).write_text(json.dumps(result), encoding="utf-8")
            os.rename(tmp, entry)
        except OSError:
            pass  # another run's entry came first, or the disk is full
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
