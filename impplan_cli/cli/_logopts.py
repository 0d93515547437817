"""Options shared by the commands that read logs."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from impplan_cli.io.typestores import DISTROS

Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]


def _apply(options: list[Decorator], func: Callable[..., Any]) -> Callable[..., Any]:
    for option in reversed(options):
        func = option(func)
    return func


def type_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """``--distro`` and ``--msg-dir``: message definitions a log may not carry."""
    return _apply(
        [
            click.option(
                "--distro",
                type=click.Choice(DISTROS),
                default="humble",
                show_default=True,
                help="Standard message definitions for bags that store none.",
            ),
            click.option(
                "--msg-dir",
                "msg_dirs",
                multiple=True,
                type=click.Path(file_okay=False),
                help="Folder of .msg files for custom message types (repeatable).",
            ),
        ],
        func,
    )


def log_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """``--profile``, ``--signal``, ``--distro`` and ``--msg-dir``."""
    return _apply(
        [
            click.option(
                "--profile",
                type=click.Path(dir_okay=False),
                help="Log profile YAML mapping topics to signals (docs/profiles.md).",
            ),
            click.option(
                "--signal",
                "signals",
                multiple=True,
                metavar="KEY=TOPIC[:FIELD]",
                help="Override one profile entry, e.g. reference.pose=/ref/pose; a twist's frame "
                "as TOPIC@body or TOPIC@world, a tf transform as /tf@PARENT,CHILD (repeatable).",
            ),
            type_options,
        ],
        func,
    )
