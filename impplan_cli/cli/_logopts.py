"""Options shared by the commands that read logs."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import click

from impplan_cli.cli._common import Choice
from impplan_cli.logs.typestores import DISTROS

Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]


def _apply(options: list[Decorator], func: Callable[..., Any]) -> Callable[..., Any]:
    for option in reversed(options):
        func = option(func)
    return func


def type_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """``--distro`` and ``--msg-dir``: message definitions a log may not carry; ``--strict``:
    refuse a log that is not whole."""
    return _apply(
        [
            click.option(
                "--distro",
                type=Choice(DISTROS),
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
            click.option(
                "--strict",
                is_flag=True,
                help="Refuse a log that is not whole (a bag never closed or cut short, an MCAP "
                "without summary, a chunk whose CRC fails, a ROS 2 bag without metadata.yaml) "
                "instead of reading what is there with a warning.",
            ),
        ],
        func,
    )


def log_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """``--profile``, ``--time``, ``--signal``, ``--distro``, ``--msg-dir`` and ``--strict``.

    The command gets ``profile`` as the file's path, or, with ``--time``, as the
    :class:`~impplan_cli.signals.profile.Profile` read from it (or an empty one) with that time
    source.
    """

    @functools.wraps(func)
    def with_time(*args: Any, **kwargs: Any) -> Any:
        time_source = kwargs.pop("time_source", None)
        if time_source is not None:
            from impplan_cli.signals.profile import Profile, load_profile

            given = kwargs.get("profile")
            base = load_profile(given) if given else Profile()
            kwargs["profile"] = dataclasses.replace(base, time=time_source)
        return func(*args, **kwargs)

    return _apply(
        [
            click.option(
                "--profile",
                type=click.Path(dir_okay=False),
                help="Log profile YAML mapping topics to signals (docs/profiles.md).",
            ),
            click.option(
                "--time",
                "time_source",
                type=Choice(["header", "log"]),
                help="Time every signal by its header stamps (the receive time where a message "
                "has none) or by the log's receive times  [default: the profile's time, else "
                "header].",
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
        with_time,
    )
