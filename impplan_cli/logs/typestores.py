"""Type stores for decoding: ROS distributions' defaults and user ``.msg`` folders."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from impplan_cli.errors import ConfigError
from impplan_cli.outputs import note_input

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
    return _build(distro, msg_dir_types(msg_dirs))


def _build(distro: str, types: dict[str, Any]) -> Any:
    """``distro``'s store with ``types`` registered."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(getattr(Stores, _store_name(distro)))
    store.register(types)
    return store


class DeferredTypestore:
    """``default_typestore(distro, msg_dirs)``, built when its types are first asked for.

    rosbags' ``AnyReader`` reads a default store's ``fielddefs`` only for a bag that
    stores no message definitions (ROS 1 bags and newer ROS 2 bags store them); building
    a distribution's store takes about 0.1 s, which most logs then never need. The
    distribution's name and the ``.msg`` folders are checked at once.

    Raises:
        ConfigError: As :func:`default_typestore`.
    """

    def __init__(self, distro: str = "humble", msg_dirs: Sequence[str | Path] = ()) -> None:
        _store_name(distro)
        self._extra = msg_dir_types(msg_dirs)
        self._distro = distro
        self._store: Any = None

    @property
    def built(self) -> bool:
        """Whether the store has been built."""
        return self._store is not None

    @property
    def fielddefs(self) -> Any:
        """The store's type definitions (building it now)."""
        if self._store is None:
            self._store = _build(self._distro, self._extra)
        return self._store.fielddefs


def is_ros1(distro: str) -> bool:
    """Whether ``distro`` names a ROS 1 distribution (its store defines ROS 1's types)."""
    return _store_name(distro).startswith("ROS1")


def _store_name(distro: str) -> str:
    name = distro.lower()
    if name not in DISTROS:
        raise ConfigError(
            "unknown ROS distribution", value=distro, hint=f"use one of {', '.join(DISTROS)}"
        )
    return "ROS1_NOETIC" if name == "noetic" else f"ROS2_{name.upper()}"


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
            note_input(file)
            try:
                types.update(get_types_from_msg(file.read_text(), typename))
            except TypesysError as err:
                detail = " ".join(str(err).split())[:200]
                raise ConfigError(
                    "cannot parse message definition", value=detail, path=file
                ) from None
    return types
