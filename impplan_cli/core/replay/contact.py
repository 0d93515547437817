"""A contact's surface and stiffness from a log: where the input grows against the position.

Inside a contact with a surface fixed at ``s`` along one axis, the input (``u = -F_ext``, the
force along the axis) holds the contact's ``-stiffness (p - s)`` beyond the surface and nothing
before it, on top of the rest of the disturbance:

    u = a - stiffness (p - s) [side (p - s) > 0],

``side`` +1 for a surface the position presses into from below (an obstacle on the positive side,
pushing towards negative), -1 for one from above. :func:`fit_contact` fits this hinge by least
squares over short windows (each fixes the surface's place, unlike a span in which the
surface comes closer as the robot walks into it), keeps the windows where the hinge explains a
good part of the input's variance and gives the median surface and stiffness of those of the
commoner side. ``p`` should be a coordinate in which the surface stays put (the measured world
position for x y z, not the error: the reference moves under a fixed obstacle).
Units: ``p`` m (rad), ``u`` N (N m), stiffness N/m (N m/rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

WINDOW_S = 0.5
"""Length of each window, s (windows overlap by half)."""
MIN_EXPLAINED = 0.3
"""A window counts when the hinge explains at least this share of the input's variance."""
MIN_INSIDE = 10
"""A window counts when at least this many of its samples are beyond its surface."""
_CANDIDATES = 49


@dataclass(frozen=True)
class ContactFit:
    """A fitted contact.

    Attributes:
        surface: The surface in the coordinate fitted, m (rad).
        stiffness: N/m (N m/rad), > 0.
        side: +1: in contact where the coordinate is above the surface; -1: below.
        windows: How many windows showed it (of the commoner side).
        inside: (N,) samples of the fitted span in contact in those windows.
    """

    surface: float
    stiffness: float
    side: float
    windows: int
    inside: NDArray[np.bool_]


def _hinge(p: FloatArray, u: FloatArray) -> tuple[float, float, float, float, int] | None:
    """The best hinge ``(explained, side, surface, stiffness, inside)`` of one window."""
    n = len(p)
    var_u = float(np.sum((u - u.mean()) ** 2))
    if n < 2 * MIN_INSIDE or var_u <= 0.0:
        return None
    best: tuple[float, float, float, float, int] | None = None
    surfaces = np.quantile(p, np.linspace(0.02, 0.98, _CANDIDATES))
    for side in (1.0, -1.0):
        h = np.maximum(side * (p[None, :] - surfaces[:, None]), 0.0)  # (C, n) depth
        hc = h - h.mean(axis=1, keepdims=True)
        var_h = np.sum(hc * hc, axis=1)
        cov = hc @ (u - u.mean())
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = np.where(var_h > 0.0, cov / var_h, 0.0)  # u = a + slope h
            explained = np.where(var_h > 0.0, cov * slope / var_u, 0.0)
        stiffness = -side * slope  # u = a - side stiffness h
        inside = np.count_nonzero(h > 0.0, axis=1)
        ok = (stiffness > 0.0) & (inside >= MIN_INSIDE)
        if not ok.any():
            continue
        i = int(np.argmax(np.where(ok, explained, -1.0)))
        if best is None or explained[i] > best[0]:
            fit = (float(explained[i]), side, float(surfaces[i]), float(stiffness[i]))
            best = (*fit, int(inside[i]))
    return best


def fit_contact(
    coordinate: ArrayLike,
    u: ArrayLike,
    ts: float,
    *,
    window_s: float = WINDOW_S,
    min_explained: float = MIN_EXPLAINED,
) -> ContactFit | None:
    """Surface and stiffness of a contact in a span of samples, or None where none shows.

    Args:
        coordinate: (N,) position along the axis, m (rad), in which the surface is fixed.
        u: (N,) reconstructed input (force along the axis), N (N m).
        ts: Sampling time, s.
        window_s: Window length, s.
        min_explained: Least share of the input's variance a window's hinge explains.

    Returns:
        The median surface and stiffness over the windows that show a contact (of the side
        most of them show), or None.
    """
    p = np.asarray(coordinate, np.float64)
    u_ = np.asarray(u, np.float64)
    if p.shape != u_.shape or p.ndim != 1:
        raise ValueError("coordinate and u must be (N,) alike")
    width = max(round(window_s / ts), 2 * MIN_INSIDE)
    step = max(width // 2, 1)
    fits = []
    for lo in range(0, max(len(p) - width, 0) + 1, step):
        hinge = _hinge(p[lo : lo + width], u_[lo : lo + width])
        if hinge is not None and hinge[0] >= min_explained:
            fits.append((lo, *hinge))
    if not fits:
        return None
    sides = np.array([f[2] for f in fits])
    side = 1.0 if np.count_nonzero(sides > 0) >= np.count_nonzero(sides < 0) else -1.0
    mine = [f for f in fits if f[2] == side]
    surface = float(np.median([f[3] for f in mine]))
    stiffness = float(np.median([f[4] for f in mine]))
    inside = np.zeros(len(p), bool)
    for lo, *_ in mine:
        inside[lo : lo + width] |= side * (p[lo : lo + width] - surface) > 0.0
    return ContactFit(surface, stiffness, side, len(mine), inside)
