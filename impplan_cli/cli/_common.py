"""Helpers shared by the subcommands: output, JSON, progress."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import click

ProgressCallback = Callable[[int, int], None]
"""``callback(done, total)``, e.g. bytes read so far and bytes in all."""


def json_option(func: Callable[..., Any]) -> Callable[..., Any]:
    """The ``--json`` flag: print the machine-readable result on stdout."""
    return click.option(
        "--json", "as_json", is_flag=True, help="Print the result as JSON on stdout."
    )(func)


def force_option(func: Callable[..., Any]) -> Callable[..., Any]:
    """The ``--force`` flag: overwrite existing outputs."""
    return click.option("--force", is_flag=True, help="Overwrite existing outputs.")(func)


def to_jsonable(value: Any) -> Any:
    """Convert numpy scalars and arrays, tuples and non-finite floats to JSON values.

    Non-finite floats become ``null`` so that the output is strict JSON.
    """
    import numpy as np

    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        f = float(value)
        return f if math.isfinite(f) else None
    return value


def dumps(value: Any) -> str:
    """Strict JSON text of ``value`` (see :func:`to_jsonable`)."""
    return json.dumps(to_jsonable(value), indent=2, allow_nan=False)


def echo_json(value: Any) -> None:
    """Print ``value`` as JSON on stdout."""
    click.echo(dumps(value))


def stderr_console() -> Any:
    """A rich console on stderr (notes go there, so that stdout carries only results)."""
    from rich.console import Console

    return Console(stderr=True) if sys.stderr.isatty() else Console(stderr=True, width=120)


def stdout_console() -> Any:
    """A rich console on stdout; 120 columns wide when not a terminal (pipes, files, CI logs)."""
    from rich.console import Console

    return Console() if sys.stdout.isatty() else Console(width=120)


@contextmanager
def progress(description: str) -> Iterator[ProgressCallback | None]:
    """A rich progress bar on a terminal (stderr), or ``None`` when not on one.

    Yields a callback ``(done, total)`` to pass to long-running library functions.
    """
    if not sys.stderr.isatty():
        yield None
        return
    from rich.progress import (
        BarColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TaskProgressColumn(),
        TimeRemainingColumn(),
        console=stderr_console(),
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield update
