"""Value checks on a signal's samples, limited to those a time window uses.

A pose, twist or vector sample is unusable when a value is NaN or inf, and a pose also
when its orientation's squared norm is zero or overflows (no rotation can be made of
it). Without a window every sample is checked. With one, only the samples inside it and
:data:`MARGIN_STAMPS` distinct stamps on either side are: those are all that
interpolation onto the window's times (linear, slerp, or a zero-order hold) and the
central differences of a derived twist read. Unusable samples beyond them are
replaced by the nearest checked sample, so that the computations over the whole
stream (intervals, differences) see only usable numbers; their times are kept, so
gaps are found as without the window, and every number inside the window is the one
the repaired log would give.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Window = tuple[int | None, int | None]
"""``(first, last)`` time of a window, integer ns on the signal's clock; None: unbounded."""

MARGIN_STAMPS = 3
"""Distinct stamps beyond the window that are checked (interpolation reads the bracketing
sample, a derived twist's central difference one more; one is spare)."""

NON_FINITE = "NaN or inf"
ZERO_NORM = "an orientation of zero (or overflowing) norm"


@dataclass(frozen=True)
class Screened:
    """A signal's values after the checks.

    Attributes:
        values: (N, K) the values; a copy with the skipped rows replaced where any were.
        bad_row: The first unusable sample the window uses, or None.
        bad_what: What is wrong with it (:data:`NON_FINITE` or :data:`ZERO_NORM`).
        skipped: Unusable samples outside the checked rows, replaced.
    """

    values: FloatArray
    bad_row: int | None = None
    bad_what: str = ""
    skipped: int = 0


def checked_rows(t_ns: IntArray, window: Window | None) -> tuple[int, int]:
    """``(first, stop)`` rows of the samples checked for ``window`` (stamps never go back)."""
    n = len(t_ns)
    if window is None:
        return 0, n
    lo, hi = window
    first = 0 if lo is None else int(np.searchsorted(t_ns, lo, "left"))
    stop = n if hi is None else int(np.searchsorted(t_ns, hi, "right"))
    for _ in range(MARGIN_STAMPS):
        if first > 0:
            first = int(np.searchsorted(t_ns, t_ns[first - 1], "left"))
        if stop < n:
            stop = int(np.searchsorted(t_ns, t_ns[stop], "right"))
    return first, stop


def screen(kind: str, t_ns: IntArray, values: FloatArray, window: Window | None) -> Screened:
    """Check the samples of a ``kind`` signal (``pose``: position then x y z w) that
    ``window`` uses, and replace the unusable ones it does not use."""
    from impplan_cli.core.geometry.rotations import unusable_row, unusable_rows

    finite = bool(np.all(np.isfinite(values)))
    if finite and (kind != "pose" or unusable_row(values[:, 3:]) is None):
        return Screened(values)
    bad = ~np.all(np.isfinite(values), axis=1)
    zero = np.zeros(len(values), dtype=bool)
    if kind == "pose":
        zero = unusable_rows(values[:, 3:]) & ~bad
    first, stop = checked_rows(t_ns, window)
    inside = np.flatnonzero((bad | zero)[first:stop])
    if len(inside):
        row = first + int(inside[0])
        return Screened(values, row, NON_FINITE if bad[row] else ZERO_NORM)
    rows = np.flatnonzero(bad | zero)
    out = np.array(values, dtype=np.float64, copy=True)
    out[rows[rows < first]] = out[first]
    out[rows[rows >= stop]] = out[stop - 1]
    return Screened(out, skipped=len(rows))
