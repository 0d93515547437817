"""numba's disk cache of impplan's compiled loops, kept in step with all of their sources.

numba tells a cached function's machine code is stale by its own source file's time stamp
and size only. A compiled loop that calls one defined in another module has that one's
code compiled into its own, so an edit of the other module alone (a ``git pull``, a branch
checked out) would leave the cached loop running the old code. :func:`use_source_stamps`
registers cache locators, for impplan's own modules only, whose stamp is one digest of
every module in :data:`SOURCES` (their contents): a change in any of them makes numba
compile each loop again on its next use, where numba would otherwise load stale code.
The caches stay where numba puts them (``NUMBA_CACHE_DIR`` when set, else beside the
modules, else the user's cache folder); other packages' caches are left as numba keeps them.
"""

from __future__ import annotations

import hashlib
import os
from functools import cache
from typing import Any

PACKAGE = os.path.dirname(os.path.abspath(__file__))

SOURCES = (
    "core/dynamics/kernels.py",
    "core/geometry/__init__.py",
    "core/geometry/quaternions.py",
    "core/coupled/kernels.py",
    "core/coupled/modal_kernels.py",
    "core/coupled/peaks/search_kernels.py",
    "core/coupled/jacobian_kernels.py",
    "core/coupled/design_kernels.py",
    "core/coupled/online/safe_kernels.py",
    "core/coupled/online/step_kernels.py",
)
"""The modules that define compiled loops, and the impplan modules they import, relative to
the package (tests/test_jitcache.py checks the list)."""


@cache
def sources_stamp() -> tuple[str, str]:
    """``("impplan-sources", digest)``: the sha256 of :data:`SOURCES`' names and contents."""
    digest = hashlib.sha256()
    for name in SOURCES:
        digest.update(name.encode())
        with open(os.path.join(PACKAGE, name), "rb") as f:
            digest.update(f.read())
    return ("impplan-sources", digest.hexdigest())


def _ours(py_file: str) -> bool:
    return os.path.abspath(py_file).startswith(PACKAGE + os.sep)


_REGISTERED: list[bool] = []


def use_source_stamps() -> None:
    """Register the locators (once, before the first compiled loop is defined)."""
    if _REGISTERED:
        return
    from numba.core import caching

    class SourcesStamp:
        """A locator of impplan's functions only, stamped by :func:`sources_stamp`."""

        def get_source_stamp(self) -> Any:
            return sources_stamp()

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if not _ours(py_file):
                return None
            return super().from_function(py_func, py_file)  # type: ignore[misc]

    kinds = (
        caching.UserProvidedCacheLocator,  # NUMBA_CACHE_DIR
        caching.InTreeCacheLocator,  # beside the modules
        caching.UserWideCacheLocator,  # a read-only install
    )
    locators: list[Any] = [type(f"Impplan{k.__name__}", (SourcesStamp, k), {}) for k in kinds]
    caching.CacheImpl._locator_classes[0:0] = locators
    _REGISTERED.append(True)
