"""Options of the commands that read many logs at once, and their report of bad logs."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import click

from impplan_cli.cli._common import stderr_console

SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
"""The environment variable Dask itself reads for the scheduler's address."""


def _apply(options: list[Callable[..., Any]], func: Callable[..., Any]) -> Callable[..., Any]:
    for option in reversed(options):
        func = option(func)
    return func


def pool_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """``--jobs`` and ``--scheduler``: where the logs are read."""
    return _apply(
        [
            click.option(
                "--jobs",
                type=click.IntRange(min=1),
                metavar="N",
                help="Read the logs in N local processes  [default: the cores here, for work "
                "that would take 15 s or more in this process (estimated from the logs' sizes), "
                "else this process; 1: in this process].",
            ),
            click.option(
                "--scheduler",
                metavar="ADDRESS",
                help="Read them on the workers of a running Dask scheduler instead, e.g. "
                f"tcp://host:8786  [default: ${SCHEDULER_ENV}, when set and no --jobs].",
            ),
        ],
        func,
    )


def fleet_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """:func:`pool_options`, ``--cache`` and ``--keep-going``."""
    return _apply(
        [
            pool_options,
            click.option(
                "--cache",
                type=click.Path(file_okay=False),
                metavar="DIR",
                help="Keep each log's result in DIR, by its content, the options and the "
                "version: a rerun reads only new or changed logs (docs/fleet.md).",
            ),
            click.option(
                "--keep-going",
                is_flag=True,
                help="With several logs, leave out the bad ones (listed) and exit by the rest; "
                "without it a bad log makes the exit code 2.",
            ),
        ],
        func,
    )


def one_log(logs: Sequence[str]) -> bool:
    """Whether LOG... is one log (the single-log result) rather than several, a folder to
    search or a URL (a fleet's result, even of one log)."""
    from pathlib import Path

    from impplan_cli.logs.discover import is_bag_folder, is_url

    if len(logs) != 1 or is_url(logs[0]):
        return False
    log = logs[0]
    return not os.path.isdir(log) or is_bag_folder(Path(log))


def scheduler_address(jobs: int | None, scheduler: str | None) -> str | None:
    """``--scheduler``, else ``$DASK_SCHEDULER_ADDRESS`` unless ``--jobs`` was given.

    Raises:
        ConfigError: Both ``--jobs`` and ``--scheduler``.
    """
    if scheduler is not None and jobs is not None:
        from impplan_cli.errors import ConfigError

        raise ConfigError(
            "give --jobs or --scheduler, not both",
            value=f"--jobs {jobs}, --scheduler {scheduler}",
            hint="a scheduler's workers are the jobs",
        )
    if scheduler is None and jobs is None:
        return os.environ.get(SCHEDULER_ENV) or None
    return scheduler


def report_failed(failed: Sequence[tuple[str, str]]) -> None:
    """One line on stderr per bad log."""
    console = stderr_console()
    for _, error in failed:
        console.print(f"[red]Error[/red]: {error}", markup=True, highlight=False)


def end_of_batch(
    failed: Sequence[tuple[str, str]], internal: Sequence[str], total: int, *, keep_going: bool
) -> None:
    """After the results: exit 3 when impplan itself failed on a log, 2 when a log was bad
    (unless ``keep_going``), else go on (the caller's verdict decides between 0 and 1)."""
    from impplan_cli.errors import InputError

    if internal:
        raise RuntimeError(
            f"impplan failed on {len(internal)} of {total} logs (see above), e.g. {internal[0]}"
        )
    if failed and keep_going:
        stderr_console().print(
            f"[yellow]left out[/yellow] {len(failed)} of {total} logs (--keep-going): "
            + ", ".join(log for log, _ in failed),
            highlight=False,
        )
    elif failed:
        raise InputError(
            f"{len(failed)} of {total} logs could not be read (each named above)",
            hint="fix or remove them, or pass --keep-going to leave them out",
        )
