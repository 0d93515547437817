"""Tracking errors of the torso and their per-axis maxima (paper: x̃0,max and ẋ0,max).

Definitions (docs/errors.md): position error = measured - reference in the world
frame (x, y, z); orientation error = rotation vector of R_meas R_ref^T in the world
frame (roll, pitch, yaw); velocity errors = measured - reference linear and angular
velocities, both in the world frame. ``frame="base"`` expresses all four in the
measured base frame, ``frame="heading"`` in the measured heading (yaw-only) frame.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.geometry import rotations

FloatArray = NDArray[np.float64]
ErrorFrame = Literal["world", "base", "heading"]
ERROR_FRAMES: tuple[ErrorFrame, ...] = ("world", "base", "heading")


def tracking_errors(
    p_meas: FloatArray,
    q_meas: FloatArray,
    p_ref: FloatArray,
    q_ref: FloatArray,
    v_meas: FloatArray,
    w_meas: FloatArray,
    v_ref: FloatArray,
    w_ref: FloatArray,
    *,
    frame: ErrorFrame = "world",
) -> tuple[FloatArray, FloatArray]:
    """Six-axis errors ``x`` and velocity errors ``xdot`` (N, 6) from aligned samples.

    Args:
        p_meas, p_ref: Positions (N, 3), m, world frame.
        q_meas, q_ref: Orientations (N, 4), quaternions (x, y, z, w).
        v_meas, v_ref: Linear velocities (N, 3), m/s, world frame.
        w_meas, w_ref: Angular velocities (N, 3), rad/s, world frame.
        frame: Frame the errors are expressed in: ``world``, ``base`` or ``heading``.

    Returns:
        ``(x, xdot)``: columns x, y, z (m, m/s) then roll, pitch, yaw (rad, rad/s), in
        column-major order (each axis's series is contiguous: the axes are used one by one).
    """
    if frame not in ERROR_FRAMES:
        raise ValueError(f"frame must be one of {', '.join(ERROR_FRAMES)}, not {frame!r}")
    n = len(p_meas)
    x = np.empty((6, n)).T
    xdot = np.empty((6, n)).T
    # Transposed, the differences run along each axis's series rather than across 3 columns.
    np.subtract(np.asarray(p_meas).T, np.asarray(p_ref).T, out=x[:, :3].T)
    rotations.orientation_error(q_meas, q_ref, out=x[:, 3:])
    np.subtract(np.asarray(v_meas).T, np.asarray(v_ref).T, out=xdot[:, :3].T)
    np.subtract(np.asarray(w_meas).T, np.asarray(w_ref).T, out=xdot[:, 3:].T)
    if frame != "world":
        q_frame = q_meas if frame == "base" else rotations.heading_only(q_meas)
        for e in (x, xdot):
            e[:, :3] = rotations.to_body(q_frame, e[:, :3])
            e[:, 3:] = rotations.to_body(q_frame, e[:, 3:])
    return x, xdot


@dataclass(frozen=True)
class ErrorMaxima:
    """Per-axis worst-case errors over a window.

    Attributes:
        x0_max: (6,) max |x| (or its percentile), m / rad.
        xdot0_max: (6,) max |xdot| (or its percentile), m/s / rad/s.
        t_x0: (6,) time (s) of the sample that gives ``x0_max``.
        t_xdot0: (6,) time (s) of the sample that gives ``xdot0_max``.
        samples: number of samples used.
    """

    x0_max: FloatArray
    xdot0_max: FloatArray
    t_x0: FloatArray
    t_xdot0: FloatArray
    samples: int


def error_maxima(
    t: FloatArray,
    x: FloatArray,
    xdot: FloatArray,
    *,
    valid: NDArray[np.bool_] | None = None,
    percentile: float | None = None,
) -> ErrorMaxima:
    """Per-axis maxima of |x| and |xdot| over the samples marked ``valid``.

    With ``percentile`` P (0 < P <= 100) the P-th percentile of the absolute values
    is returned instead, and its time is that of the smallest sample at or above it.
    """
    mask = np.ones(len(t), dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    samples = int(np.count_nonzero(mask))
    if samples == 0:
        raise ValueError("no valid samples")
    peaks = []
    for series in (x, xdot):
        if percentile is None:  # per column, without masked copies of the whole array
            idx = np.array([_abs_argmax(series[:, j], mask) for j in range(series.shape[1])])
            peaks.append((np.abs(series[idx, np.arange(series.shape[1])]), t[idx]))
            continue
        absolute = np.abs(series[mask])
        value = np.percentile(absolute, percentile, axis=0)
        above = np.where(absolute >= value, absolute, np.inf)
        peaks.append((value, t[mask][np.argmin(above, axis=0)]))
    (x0, t_x0), (xd0, t_xd0) = peaks
    return ErrorMaxima(x0, xd0, t_x0, t_xd0, samples)


def _abs_argmax(column: FloatArray, mask: NDArray[np.bool_]) -> int:
    """The row of ``np.argmax(np.abs(column[mask]))`` in ``column`` (first maximum or NaN)."""
    absolute = np.abs(column)
    if not mask.all():
        absolute[~mask] = -1.0  # below any |x|; a NaN still wins, as in argmax
    return int(np.argmax(absolute))


BLOCK_ROWS = 1 << 15
"""Rows per block when the maxima are taken without keeping the error series."""

MAX_THREADS = 4
"""Threads that take the blocks' maxima at most (one per core up to this)."""


def _cores() -> int:
    """Cores this process may run on."""
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity is not None else os.cpu_count() or 1


class ErrorSeries:
    """The errors of aligned samples (:func:`tracking_errors`), computed when first asked for.

    Their maxima alone (:meth:`maxima`) are taken block by block without keeping the
    series: ``impplan errors`` on an hour-long log then neither allocates nor first-touches
    (N, 6) arrays of errors. The inputs are released once the series are computed.

    Args:
        inputs: ``p_meas, q_meas, p_ref, q_ref, v_meas, w_meas, v_ref, w_ref`` as
            :func:`tracking_errors` takes them.
        frame: As for :func:`tracking_errors`.
    """

    def __init__(self, inputs: tuple[FloatArray, ...], *, frame: ErrorFrame = "world") -> None:
        if len(inputs) != 8:
            raise ValueError(f"tracking errors take 8 arrays; got {len(inputs)}")
        if frame not in ERROR_FRAMES:
            raise ValueError(f"frame must be one of {', '.join(ERROR_FRAMES)}, not {frame!r}")
        self._inputs: tuple[FloatArray, ...] | None = inputs
        self.frame = frame
        self._series: tuple[FloatArray, FloatArray] | None = None

    @property
    def x(self) -> FloatArray:
        """(N, 6) errors x y z (m), roll pitch yaw (rad)."""
        return self._computed()[0]

    @property
    def xdot(self) -> FloatArray:
        """(N, 6) velocity errors (m/s, rad/s)."""
        return self._computed()[1]

    def _computed(self) -> tuple[FloatArray, FloatArray]:
        if self._series is None:
            assert self._inputs is not None
            self._series = tracking_errors(*self._inputs, frame=self.frame)
            self._inputs = None
        return self._series

    def maxima(
        self,
        t: FloatArray,
        *,
        valid: NDArray[np.bool_] | None = None,
        percentile: float | None = None,
        block: int = BLOCK_ROWS,
    ) -> ErrorMaxima:
        """:func:`error_maxima` of the series (the same numbers), block by block unless the
        series are at hand or a percentile needs every value at once."""
        if self._series is not None or percentile is not None:
            return error_maxima(t, self.x, self.xdot, valid=valid, percentile=percentile)
        assert self._inputs is not None
        n = len(t)
        mask = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
        samples = int(np.count_nonzero(mask))
        if samples == 0:
            raise ValueError("no valid samples")
        inputs, frame = self._inputs, self.frame

        def block_peaks(s: int) -> list[tuple[float, int] | None]:
            """Per column, the block's first largest |value| (or first NaN) and its row."""
            e = min(s + block, n)
            x, xdot = tracking_errors(*(a[s:e] for a in inputs), frame=frame)
            out: list[tuple[float, int] | None] = []
            for column in (*x.T, *xdot.T):
                i = _abs_argmax(column, mask[s:e])
                out.append((abs(float(column[i])), s + i) if mask[s + i] else None)
            return out

        starts = range(0, n, block)
        workers = min(len(starts), _cores(), MAX_THREADS)
        if workers > 1:  # numpy releases the GIL in its loops: blocks run side by side
            with ThreadPoolExecutor(workers) as pool:
                found = list(pool.map(block_peaks, starts))
        else:
            found = [block_peaks(s) for s in starts]
        peak = np.full(12, -np.inf)  # |x| then |xdot| per axis, and where
        row = np.zeros(12, dtype=np.intp)
        for per_column in found:  # in block order, as one pass would take them
            for j, got in enumerate(per_column):
                if got is None:
                    continue  # every sample of the block is masked
                value, i = got
                # The first maximum overall (np.argmax's), and the first NaN before any.
                if not np.isnan(peak[j]) and (np.isnan(value) or value > peak[j]):
                    peak[j], row[j] = value, i
        return ErrorMaxima(peak[:6], peak[6:], t[row[:6]], t[row[6:]], samples)
