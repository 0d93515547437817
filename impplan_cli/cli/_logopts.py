"""Options shared by the commands that read logs."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

DISTROS = ("humble", "foxy", "galactic", "iron", "jazzy", "kilted", "dashing", "eloquent", "noetic")


def log_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """``--profile``, ``--signal``, ``--distro`` and ``--msg-dir``."""
    options = [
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
            help="Override one profile entry, e.g. reference.pose=/ref/pose (repeatable).",
        ),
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
    ]
    for option in reversed(options):
        func = option(func)
    return func
