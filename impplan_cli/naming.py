"""The names used across code, JSON and plots (see ``docs/naming.md``).

Axis order is always x, y, z, roll, pitch, yaw. Translational axes are in metres
(m, m/s, N/m, N s/m, kg); rotational axes in radians (rad, rad/s, N m/rad,
N m s/rad, kg m^2).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any, Final

from impplan_cli.errors import ConfigError

AXES: Final = ("x", "y", "z", "roll", "pitch", "yaw")
"""The six task-space axes of the torso, in this order everywhere."""

TRANSLATIONAL: Final = AXES[:3]
ROTATIONAL: Final = AXES[3:]

UNITS: Final = {
    "x0_max": ("m", "rad"),
    "xdot0_max": ("m/s", "rad/s"),
    "b": ("m", "rad"),
    "m": ("kg", "kg m^2"),
    "d": ("N s/m", "N m s/rad"),
    "k": ("N/m", "N m/rad"),
    "force": ("N", "N m"),
}
"""Units of each symbol for (translational, rotational) axes."""


def unit(symbol: str, axis: str) -> str:
    """The unit of ``symbol`` on ``axis``, e.g. ``unit("d", "roll") == "N m s/rad"``."""
    trans, rot = UNITS[symbol]
    return trans if axis in TRANSLATIONAL else rot


def per_axis_text(values: Iterable[Any], symbol: str, axes: Sequence[str] = AXES) -> str:
    """``x 0.0275 m, y 0.0131 m, ...``: one value per axis with its unit (for reprs)."""
    return ", ".join(
        f"{axis} {float(v):.4g} {unit(symbol, axis)}" for axis, v in zip(axes, values, strict=True)
    )


def parse_axes(text: str) -> tuple[str, ...]:
    """Parse a comma-separated axis list such as ``"x,y,z"``; ``"all"`` gives all six."""
    if text.strip() == "all":
        return AXES
    names = tuple(part.strip() for part in text.split(",") if part.strip())
    unknown = [name for name in names if name not in AXES]
    if unknown or not names:
        raise ConfigError(
            "unknown axis",
            value=",".join(unknown) or text,
            hint=f"use a comma-separated subset of {','.join(AXES)}",
        )
    return names


def parse_six(text: str, *, name: str) -> tuple[float, ...]:
    """Parse six comma-separated numbers in axis order, e.g. for ``--b``."""
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise ConfigError(
            f"{name} must be six comma-separated numbers", value=text, hint=_order()
        ) from None
    return check_six(values, name=name)


def check_six(values: Sequence[float], *, name: str) -> tuple[float, ...]:
    """Check that ``values`` has one entry per axis."""
    if len(values) != len(AXES):
        raise ConfigError(
            f"{name} needs {len(AXES)} values, got {len(values)}",
            value=",".join(str(v) for v in values),
            hint=_order(),
        )
    return tuple(float(v) for v in values)


def _order() -> str:
    return f"give them in axis order {' '.join(AXES)}"
