"""Values outside the range their unit makes plausible, as warnings (not refusals).

A legged robot's torso bounds are centimetres and tens of degrees, its inertia tens of kg:
``--b 4,4,4,30,30,30`` is almost surely centimetres and degrees typed as metres and radians.
The checks name the value, the axis and the unit expected, and plan on as given.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from impplan_cli.naming import AXES, unit

UPPER: dict[str, tuple[float, float]] = {
    "b": (0.5, math.pi / 2),
    "m": (1000.0, 1000.0),
}
"""The largest plausible value of each symbol on (translational, rotational) axes, in its unit."""

LIKELY_MISTAKE: dict[str, tuple[str, str]] = {
    "b": ("centimetres given as metres?", "degrees given as radians?"),
    "m": ("grams given as kilograms?", "g m^2 given as kg m^2?"),
}

ERRORS_OVER_B = 10.0
"""A worst-case error this many times its bound means the two are in different units."""


def implausible(symbol: str, values: ArrayLike) -> list[str]:
    """Warnings, one for the translational and one for the rotational axes, naming each axis
    whose largest value of ``symbol`` (``b`` or ``m``; ``values`` (6,) or (N, 6), in the naming
    table's units) is above :data:`UPPER`."""
    top = np.max(np.atleast_2d(np.asarray(values, dtype=np.float64)), axis=0)
    out = []
    for group, axes in enumerate((AXES[:3], AXES[3:])):
        limit = UPPER[symbol][group]
        high = [(axis, top[AXES.index(axis)]) for axis in axes if top[AXES.index(axis)] > limit]
        if high:
            u = unit(symbol, axes[0])
            listed = ", ".join(f"{axis} {value:g} {u}" for axis, value in high)
            out.append(
                f"{symbol} above a plausible {limit:.4g} {u}: {listed} "
                f"({LIKELY_MISTAKE[symbol][group]} {symbol} is in {u} on {' '.join(axes)})"
            )
    return out


def errors_beyond_bounds(x0_max: ArrayLike, b: ArrayLike) -> list[str]:
    """Warnings for each axis whose ``x0_max`` is more than :data:`ERRORS_OVER_B` times its
    smallest bound ``b`` ((6,) or (N, 6)), both in m (rad)."""
    x0 = np.asarray(x0_max, dtype=np.float64)
    low = np.min(np.atleast_2d(np.asarray(b, dtype=np.float64)), axis=0)
    return [
        f"x0_max on {axis} is {x0[i]:g} {unit('b', axis)}, {x0[i] / low[i]:.3g}x its bound b "
        f"{low[i]:g} {unit('b', axis)}: are the errors and the bounds in the same units "
        f"(m for x y z, rad for roll pitch yaw)?"
        for i, axis in enumerate(AXES)
        if low[i] > 0.0 and x0[i] > ERRORS_OVER_B * low[i]
    ]
