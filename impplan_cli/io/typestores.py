"""Type stores for decoding: ROS distributions' defaults and user ``.msg`` folders."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from impplan_cli.errors import ConfigError

DISTROS = (
    "humble",
    "foxy",
    "galactic",
    "iron",
    "jazzy",
    "kilted",
    "dashing",
    "eloquent",
    "noetic",
)
"""Distributions whose standard message definitions can decode bags without stored definitions."""


def default_typestore(distro: str = "humble", msg_dirs: Sequence[str | Path] = ()) -> Any:
    """A rosbags type store with ``distro``'s standard types and the types in ``msg_dirs``.

    Args:
        distro: A ROS distribution name, e.g. ``humble``, ``foxy`` or ``noetic``.
        msg_dirs: Folders searched recursively for ``.msg`` files; a file
            ``<pkg>/msg/<Name>.msg`` (or ``<pkg>/<Name>.msg``) defines ``pkg/msg/Name``.

    Raises:
        ConfigError: Unknown distribution, or a ``.msg`` file that does not parse.
    """
    from rosbags.typesys import Stores, get_typestore

    name = distro.lower()
    if name not in DISTROS:
        raise ConfigError(
            "unknown ROS distribution", value=distro, hint=f"use one of {', '.join(DISTROS)}"
        )
    store_name = "ROS1_NOETIC" if name == "noetic" else f"ROS2_{name.upper()}"
    store = get_typestore(getattr(Stores, store_name))
    store.register(msg_dir_types(msg_dirs))
    return store


def msg_dir_types(msg_dirs: Sequence[str | Path]) -> dict[str, Any]:
    """Parse every ``.msg`` file under ``msg_dirs`` into rosbags type definitions."""
    from rosbags.typesys import TypesysError, get_types_from_msg

    types: dict[str, Any] = {}
    for folder in msg_dirs:
        folder = Path(folder)
        if not folder.is_dir():
            raise ConfigError(
                "--msg-dir is not a directory",
                value=str(folder),
                hint="give a folder of .msg files",
            )
        for file in sorted(folder.rglob("*.msg")):
            pkg_dir = file.parent.parent if file.parent.name == "msg" else file.parent
            typename = f"{pkg_dir.name}/msg/{file.stem}"
            try:
                types.update(get_types_from_msg(file.read_text(), typename))
            except TypesysError as err:
                detail = " ".join(str(err).split())[:200]
                raise ConfigError(
                    "cannot parse message definition", value=detail, path=file
                ) from None
    return types
