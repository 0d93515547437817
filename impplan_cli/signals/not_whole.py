"""Errors that tell when a log was not read whole.

A log cut short or with a chunk skipped is read as far as it goes, with a warning in the
result (:attr:`impplan_cli.logs.reader.Log.recovered`). When a later step fails (trials not
found, a signal missing, a window empty), there is no result to carry that warning, yet what
was lost is likely the cause. An api function wrapped in :func:`tells_not_whole` adds to the
:class:`~impplan_cli.errors.ImpplanError` it raises the notes of every log read during the
call that was not whole (:func:`read_not_whole` registers one, as :func:`.load.load_tracking`
does); an error raised while the log is open gets them from the log itself.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from contextvars import ContextVar
from pathlib import Path
from typing import ParamSpec, TypeVar

from impplan_cli.errors import ImpplanError
from impplan_cli.logs.recover import Recovery, tell_not_whole

P = ParamSpec("P")
R = TypeVar("R")

_READ: ContextVar[list[tuple[Path, tuple[Recovery, ...]]] | None] = ContextVar(
    "impplan_not_whole", default=None
)


def read_not_whole(path: str | Path, recovered: Sequence[Recovery]) -> None:
    """Register a log read during the current :func:`tells_not_whole` call, with what was
    recovered of it (nothing is kept for a whole log or outside such a call)."""
    logs = _READ.get()
    if logs is not None and recovered:
        logs.append((Path(path), tuple(recovered)))


def tells_not_whole(func: Callable[P, R]) -> Callable[P, R]:
    """``func``, whose :class:`~impplan_cli.errors.ImpplanError` says also which of the logs
    it read were not whole, and what was read of them."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        token = _READ.set([])
        try:
            return func(*args, **kwargs)
        except ImpplanError as err:
            for path, recovered in _READ.get() or ():
                tell_not_whole(err, path, recovered)
            raise
        finally:
            _READ.reset(token)

    return wrapper
