"""A gain schedule: the controller's stiffness and damping at every control step.

A schedule is what ``impplan plan`` writes and ``impplan replay`` reads. Only ``ts``,
``t`` and per axis ``m``, ``b``, ``d``, ``k`` are required; a planned schedule also
carries why each sample is what it is (limits, feasibility, guaranteed peak).
Arrays are (N, 6), columns in axis order x y z roll pitch yaw, SI units. A plan with the
full coupled inertia also holds its 6x6 matrices (``matrices``), whose diagonals the
per-axis arrays are.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

LIMIT_NAMES: tuple[str, ...] = ("none", "l_d", "u_d", "l_k", "u_k", "d_intrinsic", "rate")
"""What limited a sample's damping, by code (index): nothing, a damping or stiffness limit
(stiffness limits act as damping limits through ``k = d^2/(4 m zeta^2)``), the floor that
keeps the commanded damping non-negative with intrinsic damping, or the eq. 24 rate limit."""

LIMIT_CODES: dict[str, int] = {name: i for i, name in enumerate(LIMIT_NAMES)}


@dataclass(frozen=True)
class Schedule:
    """Gains over time.

    Attributes:
        ts: Sampling time, s.
        t: (N,) sample times, s from the log's first message (or from 0).
        m: (N, 6) inertia the gains were planned for, kg / kg m^2.
        b: (N, 6) error bounds, m / rad.
        d: (N, 6) commanded damping (the controller's gain), N s/m / N m s/rad.
        k: (N, 6) stiffness, N/m / N m/rad.
        d_total: (N, 6) closed-loop damping assumed by the plan (``d + d_intrinsic``) or None.
        mdot: (N, 6) inertia rate used by the rate limit, or None.
        limit: (N, 6) codes into :data:`LIMIT_NAMES`, or None.
        feasible: (N, 6) whether the bound is guaranteed within the limits, or None.
        peak: (N, 6) guaranteed worst-case peak error for the sample's gains, or None.
        d_star: (N, 6) the constraint's damping before limits, or None (not stored in files).
        constraint: ``"exact"``, ``"linear"`` or None (a hand-written schedule).
        zeta: Damping ratio of the plan.
        d_intrinsic: (6,) intrinsic damping subtracted from ``d_total``, or None.
        inputs: What the schedule was planned from (JSON-ready).
        matrices: For a plan with the full coupled inertia: ``K``, ``D`` and ``Lambda``,
            each (N, 6, 6) or (1, 6, 6) when the same at every sample (SI units as above,
            rows and columns in axis order); the per-axis ``m``, ``d``, ``k`` are their
            diagonals. None for a per-axis schedule.
    """

    ts: float
    t: FloatArray
    m: FloatArray
    b: FloatArray
    d: FloatArray
    k: FloatArray
    d_total: FloatArray | None = None
    mdot: FloatArray | None = None
    limit: NDArray[np.int8] | None = None
    feasible: NDArray[np.bool_] | None = None
    peak: FloatArray | None = None
    d_star: FloatArray | None = None
    constraint: str | None = None
    zeta: float = 1.0
    d_intrinsic: FloatArray | None = None
    inputs: dict[str, Any] = field(default_factory=dict)
    matrices: dict[str, FloatArray] | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Time from the first sample to the end of the last one, s."""
        return float(self.t[-1] - self.t[0] + self.ts) if len(self) else 0.0

    @property
    def closed_loop_damping(self) -> FloatArray:
        """``d_total`` when known, else ``d``."""
        return self.d if self.d_total is None else self.d_total

    def is_constant(self) -> bool:
        """Whether ``d`` and ``k`` are the same at every sample."""
        return bool(np.all(self.d == self.d[:1]) and np.all(self.k == self.k[:1]))

    def index_at(self, t: FloatArray | float) -> NDArray[np.intp]:
        """Sample index in force at times ``t`` (zero-order hold; clipped to the schedule)."""
        idx = np.searchsorted(self.t, np.asarray(t, np.float64), side="right") - 1
        return np.asarray(np.clip(idx, 0, len(self) - 1), np.intp)

    def gains_at(self, t: FloatArray | float) -> tuple[FloatArray, FloatArray]:
        """``(d, k)`` in force at times ``t``, each (..., 6)."""
        idx = self.index_at(t)
        return self.d[idx], self.k[idx]

    def matrix(self, name: str) -> FloatArray:
        """``matrices[name]`` as (N, 6, 6) (a broadcast view when it is the same throughout).

        Raises:
            KeyError: A per-axis schedule, or no such matrix.
        """
        if self.matrices is None:
            raise KeyError(name)
        value = self.matrices[name]
        return np.broadcast_to(value, (len(self), *value.shape[1:])) if len(value) == 1 else value

    def limit_names(self) -> list[list[str]] | None:
        """``limit`` as names, per sample then axis."""
        if self.limit is None:
            return None
        names = np.asarray(LIMIT_NAMES, dtype=object)
        return [list(row) for row in names[self.limit]]


@dataclass(frozen=True)
class BoundsTable:
    """Piecewise-constant error bounds: row ``i`` holds from ``t[i]`` until ``t[i+1]``.

    Attributes:
        t: (R,) strictly increasing row times, s from the log's first message.
        b: (R, 6) bounds, m / rad.
    """

    t: FloatArray
    b: FloatArray

    def at(self, t: FloatArray) -> FloatArray:
        """Bounds in force at times ``t``: (N, 6). Before the first row, the first row's."""
        idx = np.searchsorted(self.t, np.asarray(t, np.float64), side="right") - 1
        return np.asarray(self.b[np.clip(idx, 0, len(self.t) - 1)], np.float64)

    def to_json(self) -> list[dict[str, Any]]:
        """The table as YAML/JSON rows ``[{"t": ..., "b": [...]}, ...]``."""
        return [
            {"t": float(ti), "b": [float(v) for v in row]}
            for ti, row in zip(self.t, self.b, strict=True)
        ]
