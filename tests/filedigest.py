"""One digest of a log's files (a file, or a folder's files by name), to check that reading
never changed them."""

from __future__ import annotations

import hashlib
from pathlib import Path


def files_digest(path: Path) -> str:
    """sha256 over the names and bytes of ``path`` (a file), or of every file under it."""
    h = hashlib.sha256()
    files = sorted(path.rglob("*")) if path.is_dir() else [path]
    for f in files:
        if f.is_file():
            h.update(f.name.encode() + f.read_bytes())
    return h.hexdigest()
