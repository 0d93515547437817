"""Helpers shared by the subcommands: output, JSON, progress."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import click

from impplan_cli.report.jsonout import dumps, to_jsonable

__all__ = ["dumps", "echo_json", "to_jsonable"]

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
