"""Helpers shared by the subcommands: output, JSON, progress."""

from __future__ import annotations

import math
import os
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


class FiniteFloat(click.types.FloatParamType):
    """A float option that refuses NaN and infinities (what no window, time or figure means)."""

    name = "float"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return number


FINITE = FiniteFloat()
"""The type of every float option."""


FIGURE_SUFFIXES = (".png", ".svg", ".pdf", ".eps", ".ps", ".jpg", ".jpeg", ".tif", ".tiff", ".webp")
"""File types a figure is written in (matplotlib's, by the name's suffix)."""


class FigurePath(click.Path):
    """A figure file to write, checked before any work: its suffix names a format."""

    name = "figure"

    def __init__(self) -> None:
        super().__init__(dir_okay=False)

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        path = super().convert(value, param, ctx)
        name = os.path.basename(str(path)).lower()
        if not name.endswith(FIGURE_SUFFIXES) or name in FIGURE_SUFFIXES:  # ".png": no name
            kinds = ", ".join(FIGURE_SUFFIXES)
            self.fail(f"{value!r} names no figure format; end it in one of {kinds}", param, ctx)
        return path


def note_skipped(source: Any, *, repeated: bool = True) -> None:
    """A note on stderr per signal whose unusable samples outside the window were skipped, and
    (``repeated``) per signal with samples that share a stamp and differ (the last of each was
    used; ``impplan errors`` has that among its warnings)."""
    if not isinstance(source, dict):
        return
    for key, spec in source.items():
        if isinstance(spec, dict) and spec.get("skipped_outside_window"):
            stderr_console().print(
                f"[yellow]skipped[/yellow] in {key}: {spec['skipped_outside_window']} samples "
                "with NaN, inf or a zero-norm orientation, all outside the window"
            )
        if repeated and isinstance(spec, dict) and spec.get("repeated_stamps"):
            from impplan_cli.api.errors import repeated_text

            stderr_console().print(
                f"[yellow]note[/yellow]: {repeated_text(key, spec['repeated_stamps'])}"
            )


def echo_json(value: Any) -> None:
    """Print ``value`` as JSON on stdout."""
    click.echo(dumps(value))


def stderr_console() -> Any:
    """A rich console on stderr (notes go there, so that stdout carries only results). When not
    a terminal, a note stays on one line however long (logs and greps read it whole)."""
    from rich.console import Console

    if sys.stderr.isatty():
        return Console(stderr=True)
    return Console(stderr=True, width=120, soft_wrap=True)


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
