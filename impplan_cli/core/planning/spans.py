"""Time spans of a boolean series: where a plan is infeasible, where an event lasts."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def false_spans(t: ArrayLike, ok: ArrayLike) -> list[list[float]]:
    """``[t_first, t_last]`` (s) of each run of consecutive samples where ``ok`` is False.

    Args:
        t: (N,) sample times, s.
        ok: (N,) booleans.
    """
    t_ = np.asarray(t, np.float64)
    bad = ~np.asarray(ok, bool)
    if not bad.any():
        return []
    edges = np.diff(np.r_[0, bad.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [[float(t_[a]), float(t_[b])] for a, b in zip(starts, stops, strict=True)]


def spans_text(spans: list[list[float]], *, most: int = 3) -> str:
    """``0.000-1.250 s, 4.000-8.000 s`` (the first ``most``, then how many more)."""
    shown = ", ".join(f"{a:.3f}-{b:.3f} s" for a, b in spans[:most])
    rest = len(spans) - most
    return shown + (f" and {rest} more" if rest > 0 else "")
