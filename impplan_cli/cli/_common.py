"""Helpers shared by the subcommands: output, JSON, progress."""

from __future__ import annotations

import difflib
import math
import os
import sys
from collections.abc import Callable, Iterable, Iterator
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
    """A rich console on stdout; when not a terminal (pipes, files, CI logs), ``COLUMNS``
    columns wide (120 without it)."""
    from rich.console import Console

    if sys.stdout.isatty():
        return Console()
    try:
        width = int(os.environ.get("COLUMNS", "120"))
    except ValueError:
        width = 120
    return Console(width=max(width, 40))


def print_table(
    console: Any,
    title: str,
    columns: list[str],
    rows: list[list[str]],
    *,
    caption: str | None = None,
) -> None:
    """Print a rich table that fits the console's width without cutting a number: when all
    columns do not fit, they are split over several tables, each with the first column (the
    row's name) again.

    Args:
        console: The rich console.
        title: The table's title (the parts after the first say ``(continued)``).
        columns: Headers; the first is left-aligned, the others right-aligned.
        rows: Cells (rich markup allowed), one list per row.
        caption: Under the last part.
    """
    from rich.table import Table

    def build(cols: list[int], part: int, last: bool) -> Any:
        table = Table(
            title=title if part == 0 else f"{title} (continued)",
            caption=caption if last else None,
            header_style="bold",
            show_edge=False,
        )
        for i in cols:
            table.add_column(columns[i], justify="left" if i == 0 else "right", no_wrap=True)
        for row in rows:
            table.add_row(*(row[i] for i in cols))
        return table

    def width(cols: list[int]) -> int:
        from rich.measure import Measurement

        table = build(cols, 1, False)
        table.title = None
        wide = console.options.update(max_width=10_000)
        return int(Measurement.get(console, wide, table).maximum)

    groups: list[list[int]] = []
    current = [0]
    for i in range(1, len(columns)):
        if len(current) > 1 and width([*current, i]) > console.width:
            groups.append(current)
            current = [0]
        current.append(i)
    groups.append(current)
    for part, cols in enumerate(groups):
        console.print(build(cols, part, part == len(groups) - 1))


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


def did_you_mean(value: str, names: Iterable[str]) -> str:
    """`` Did you mean 'x'?`` for the closest of ``names`` to ``value``, or an empty text."""
    close = difflib.get_close_matches(value, list(names), n=1, cutoff=0.5)
    return f" Did you mean {close[0]!r}?" if close else ""


class Choice(click.Choice):  # type: ignore[type-arg]
    """:class:`click.Choice` whose error names the closest choice."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        try:
            return super().convert(value, param, ctx)
        except click.BadParameter as err:
            self.fail(err.message + did_you_mean(str(value), map(str, self.choices)), param, ctx)
