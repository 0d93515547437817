"""An inertia signal's values as matrices: its ``layout`` (a profile's ``inertia:`` entry).

- ``diagonal`` (the default): 6 values per message, the task-space inertia's diagonal in axis
  order x y z roll pitch yaw.
- ``full``: 36 values, the 6x6 matrix row-major.
- ``upper``: 21 values, its upper triangle row-major (row x: x..yaw, row y: y..yaw, ...).

Units kg, kg m, kg m^2.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from impplan_cli.naming import AXES

FloatArray = NDArray[np.float64]

LAYOUT_WIDTHS = {"diagonal": 6, "full": 36, "upper": 21}
"""Values per message of each layout."""
N = len(AXES)


def layout_width(layout: str | None) -> int:
    """Values per message of ``layout`` (None: ``diagonal``)."""
    return LAYOUT_WIDTHS[layout or "diagonal"]


def inertia_matrices(values: FloatArray, layout: str | None) -> FloatArray:
    """(M, width) messages as (M, 6, 6) matrices (``upper`` mirrored, ``diagonal`` on the
    diagonal); unchecked."""
    v = np.asarray(values, np.float64)
    out = np.zeros((len(v), N, N))
    if layout == "full":
        out[:] = v.reshape(len(v), N, N)
    elif layout == "upper":
        rows, cols = np.triu_indices(N)
        out[:, rows, cols] = v
        out[:, cols, rows] = v
    else:
        out[:, np.arange(N), np.arange(N)] = v
    return out


def inertia_diagonal(values: FloatArray, layout: str | None) -> FloatArray:
    """(M, 6) diagonals of the messages."""
    if layout in (None, "diagonal"):
        return np.asarray(values, np.float64)
    return np.ascontiguousarray(np.diagonal(inertia_matrices(values, layout), axis1=1, axis2=2))
