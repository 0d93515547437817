"""Safe outputs: never overwrite without ``force``, never leave half a file.

Everything impplan writes goes through :func:`atomic_output`: the content is
written to a temporary sibling and renamed into place only when complete.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from impplan_cli.errors import OutputExistsError


def check_writable(path: str | Path, *, force: bool) -> Path:
    """Raise :class:`OutputExistsError` if ``path`` exists and ``force`` is false."""
    path = Path(path)
    if (path.exists() or path.is_symlink()) and not force:
        raise OutputExistsError(path)
    return path


@contextmanager
def atomic_output(path: str | Path, *, force: bool, directory: bool = False) -> Iterator[Path]:
    """Yield a temporary path to write ``path``'s content to; rename it into place on success.

    Args:
        path: The final output, a file or (with ``directory``) a directory.
        force: Replace an existing output.
        directory: The output is a directory (e.g. a ROS 2 bag); the yielded path does not
            exist yet, so that writers that refuse existing paths can create it.

    On an exception the temporary output is removed and ``path`` is left untouched.
    """
    path = check_writable(path, force=force)
    parent = path.parent if str(path.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
    tmp = scratch / path.name
    try:
        yield tmp
        if not (tmp.exists() or directory):
            tmp.touch()
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        os.replace(tmp, path)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def write_text(path: str | Path, text: str, *, force: bool) -> Path:
    """Write ``text`` to ``path`` atomically."""
    with atomic_output(path, force=force) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes(path: str | Path, data: bytes, *, force: bool) -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_output(path, force=force) as tmp:
        tmp.write_bytes(data)
    return Path(path)
