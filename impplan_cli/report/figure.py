"""Figures drawn without pyplot: the caller's matplotlib backend and open figures are left alone."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray


def new_figure(**kwargs: Any) -> Any:
    """A ``matplotlib.figure.Figure`` that pyplot does not manage (``Figure(**kwargs)``).

    It is drawn and saved with its own canvas, so plotting from a notebook neither switches
    the backend nor adds to pyplot's figures; it is freed when it goes out of scope.
    """
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def rc_params() -> Any:
    """matplotlib's current ``rcParams`` (imported on first use)."""
    import matplotlib

    return matplotlib.rcParams


ENVELOPE_POINTS = 4000
"""Points a decimated series keeps by default (two per bucket: its min and max)."""


def envelope(
    t: NDArray[Any],
    y: NDArray[Any],
    max_points: int = ENVELOPE_POINTS,
    valid: NDArray[np.bool_] | None = None,
) -> tuple[Any, Any]:
    """Decimate ``(t, y)`` to about ``max_points``, keeping each bucket's min and max (so every
    peak stays visible).

    With ``valid``, samples outside it (inside a gap) are NaN in the output and are not taken
    as a bucket's extremes; a bucket with no valid sample shows as NaN, a break in the line.
    """
    n = len(t)
    if n <= max_points:
        return t, y if valid is None else np.where(valid, y, np.nan)
    size = int(np.ceil(n / (max_points // 2)))
    cut = (n // size) * size
    ty = y[:cut].reshape(-1, size)
    tt = t[:cut].reshape(-1, size)
    if valid is None:
        lo, hi = ty.argmin(axis=1), ty.argmax(axis=1)
        shown = ty
    else:
        ok = valid[:cut].reshape(-1, size)
        lo = np.where(ok, ty, np.inf).argmin(axis=1)
        hi = np.where(ok, ty, -np.inf).argmax(axis=1)
        shown = np.where(ok, ty, np.nan)
    rows = np.arange(len(ty))
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    t_out = np.column_stack([tt[rows, first], tt[rows, second]]).ravel()
    y_out = np.column_stack([shown[rows, first], shown[rows, second]]).ravel()
    tail = y[cut:] if valid is None else np.where(valid[cut:], y[cut:], np.nan)
    return np.append(t_out, t[cut:]), np.append(y_out, tail)


def save_figure(fig: Any, path: str | Path, *, force: bool = False, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` whole (a temporary file, then renamed); the format follows
    the suffix (png, svg, pdf).

    Raises:
        OutputExistsError: ``path`` exists and ``force`` is false.
    """
    from impplan_cli.outputs import atomic_output

    path = Path(path)
    with atomic_output(path, force=force) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=dpi)
    return path
