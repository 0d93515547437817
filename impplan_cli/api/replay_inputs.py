"""What ``impplan replay`` is given: gains, contacts and options, checked before a log is read.

The paper's fixed gains (``low``, ``high``), the command line's gains and contact syntax, and the
inputs' hashes for the report. :mod:`impplan_cli.api.replay` re-exports the public names.
"""

from __future__ import annotations

import difflib
import hashlib
import math
import numbers
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES, parse_axes

FloatArray = NDArray[np.float64]

PRESETS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "low": ((500.0,) * 3 + (200.0,) * 3, (90.0,) * 3 + (10.0,) * 3),
    "high": ((1500.0,) * 3 + (300.0,) * 3, (200.0,) * 3 + (80.0,) * 3),
}
"""The paper's fixed gains (Sec. V-B), as (k, d): ``low`` is also the reference controller's."""


@dataclass(frozen=True)
class Contact:
    """A one-sided contact spring on one axis, at an error position (m or rad)."""

    axis: str
    position: float
    stiffness: float

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise ConfigError("a contact's axis must be one of " + ", ".join(AXES), value=self.axis)
        if not (_is_number(self.position) and _is_number(self.stiffness)):
            raise ConfigError(
                "a contact's position and stiffness must be numbers",
                value=f"{self.position!r}, {self.stiffness!r}",
            )
        position, stiffness = float(self.position), float(self.stiffness)
        object.__setattr__(self, "position", position)  # numpy numbers become floats
        object.__setattr__(self, "stiffness", stiffness)
        if not (0.0 < stiffness < math.inf and math.isfinite(position)) or position == 0:
            raise ConfigError(
                "a contact needs a finite non-zero position and a finite stiffness > 0",
                value=f"{self.axis},{self.position},{self.stiffness}",
            )


def parse_gains(text: str, *, option: str = "gains") -> tuple[str, FloatArray, FloatArray]:
    """``low``, ``high`` or 12 numbers (k for the six axes, then d) as ``(name, k, d)``;
    ``option`` names the input in the message (e.g. ``--compare``)."""
    if text in PRESETS:
        k, d = PRESETS[text]
        return text, np.asarray(k), np.asarray(d)
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 12 or not all(0.0 <= v < math.inf for v in values):
        close = difflib.get_close_matches(text.strip().lower(), list(PRESETS), n=1, cutoff=0.5)
        raise ConfigError(
            f"{option} must be {' or '.join(PRESETS)}, or 12 finite numbers >= 0 "
            "(k x y z roll pitch yaw, then d)",
            value=text,
            hint=f"did you mean {close[0]!r}?" if close else None,
        )
    return text, np.asarray(values[:6]), np.asarray(values[6:])


def parse_contact(text: str) -> Contact:
    """``axis,position,stiffness``, e.g. ``z,-0.02,20000``."""
    parts = text.split(",")
    try:
        if len(parts) != 3:
            raise ValueError
        axis = parse_axes(parts[0])[0]
        position, stiffness = float(parts[1]), float(parts[2])
    except (ValueError, ConfigError):
        raise ConfigError("--contact must be AXIS,POSITION,STIFFNESS", value=text) from None
    return Contact(axis, position, stiffness)


class Background:
    """``func()`` in a daemon thread (an error exit does not wait for it); :meth:`result` joins."""

    def __init__(self, func: Callable[[], list[str | None]]) -> None:
        self._value: list[str | None] = []
        self._error: BaseException | None = None

        def run() -> None:
            try:
                self._value = func()
            except BaseException as err:  # re-raised by result(), in the caller's thread
                self._error = err

        self._thread = threading.Thread(target=run, name="impplan-hash", daemon=True)
        self._thread.start()

    def result(self) -> list[str | None]:
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value


def six_text(values: Any) -> str:
    """Six values as ``x 50.6, y 64.3, ...`` (what a warning shows)."""
    if not isinstance(values, (list, tuple)):
        return str(values)
    return ", ".join(f"{a} {v:.4g}" for a, v in zip(AXES, values, strict=False))


def _is_number(value: Any) -> bool:
    """A real number (numpy's too), not a boolean."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def percentage(value: Any) -> bool:
    """A number in [0, 100] (a boolean is not one)."""
    return _is_number(value) and 0.0 <= float(value) <= 100.0


def check_options(
    reconstruction: str,
    window: int,
    logged_gains: str | None,
    compare: Sequence[str],
    contacts: Sequence[Contact],
) -> None:
    """Refuse a bad option before the log is read."""
    if reconstruction not in ("savgol", "zoh"):
        raise ConfigError("the reconstruction must be savgol or zoh", value=reconstruction)
    if reconstruction == "savgol" and (
        not isinstance(window, int) or window < 5 or window % 2 == 0
    ):
        raise ConfigError("--window must be odd and >= 5", value=window)
    for text in ([logged_gains] if logged_gains is not None else []) + list(compare):
        if not isinstance(text, str):
            raise ConfigError(
                "gains are given as low, high or 12 comma-separated numbers", value=text
            )
        parse_gains(text, option="logged_gains" if text is logged_gains else "compare")
    for contact in contacts:
        if not isinstance(contact, Contact):
            raise ConfigError("contacts must be Contact objects", value=contact)


def six_values(values: ArrayLike | Mapping[str, float], name: str) -> FloatArray:
    """Six finite numbers in axis order (or a mapping axis -> number)."""
    if isinstance(values, Mapping):
        from impplan_cli.files.plan_inputs import six_numbers

        return np.array(six_numbers(values, name=name))
    try:
        out = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{name} must be six numbers (x y z roll pitch yaw)", value=values
        ) from None
    if out.shape != (6,) or not np.all(np.isfinite(out)):
        raise ConfigError(
            f"{name} must be six finite numbers (x y z roll pitch yaw)", value=out.tolist()
        )
    return out


def sha256_of(path: Path | None) -> str | None:
    """SHA-256 of a file; of a folder (a ROS 2 bag), over each file's relative name and its
    own SHA-256 digest, in name order (sqlite's ``-shm`` index, rewritten by readers, left
    out); None for no file."""
    if path is None:
        return None
    if path.is_dir():
        files = sorted(p for p in path.rglob("*") if p.is_file() and not p.name.endswith("-shm"))
        digest = hashlib.sha256()
        for file in files:
            digest.update(file.relative_to(path).as_posix().encode() + b"\0")
            digest.update(bytes.fromhex(sha256_of(file) or ""))
        return digest.hexdigest()
    if not path.is_file():
        return None
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
