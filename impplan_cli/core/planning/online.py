"""The planner one control step at a time: :class:`Planner`, for a 400 Hz control loop.

Plain Python floats, no numpy per call. Each step does what
:func:`impplan_cli.core.planning.planner.plan_schedule` does for one sample: the constraint's
damping ``kappa(b) m``, the limits, the eq. 24 rate limit against the previous step, and
``k = d (d / m) / (4 zeta^2)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.planning.limits import Limits, six
from impplan_cli.core.planning.peaks import (
    Constraint,
    check_zeta,
    damping_kappa,
    exact_kappa_scalar,
    impulse_peak,
    linear_kappa_scalar,
)
from impplan_cli.core.planning.ratelimit import DEFAULT_MARGIN
from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES

Vector = Sequence[float] | NDArray[np.float64]
"""Six values in axis order (a list is fastest)."""


class Planner:
    """Gains for one control step at a time, with the rate limit's state between steps.

    Fed the same samples (and the same ``mdot``), it gives what
    :func:`~impplan_cli.core.planning.planner.plan_schedule` gives offline, to rounding: the
    offline rate limiter is a cumulative minimum rather than a recursion, and the online
    Lambert W is plain Python (relative differences of order 1e-14). The constraint's
    ``kappa(b)`` is recomputed only when an axis' bound changes.

    Args:
        x0_max, xdot0_max: (6,) disturbance box, m (rad) and m/s (rad/s).
        ts: Sampling time, s.
        limits: Actuation limits (default the paper's).
        constraint: ``"exact"`` or ``"linear"``.
        zeta: Damping ratio.
        d_intrinsic: (6,) intrinsic damping, or None.
        mdot: Constant inertia rate(s) for eq. 24 (scalar or six), kg/s; a step may pass
            its own.
        margin: Relative strict margin of the rate limit.

    Example:
        >>> planner = Planner(x0_max=x0, xdot0_max=xd, ts=0.0025)   # doctest: +SKIP
        >>> d, k = planner.step(m, b)                                # doctest: +SKIP
    """

    def __init__(
        self,
        *,
        x0_max: ArrayLike,
        xdot0_max: ArrayLike,
        ts: float,
        limits: Limits | None = None,
        constraint: Constraint = "exact",
        zeta: float = 1.0,
        d_intrinsic: ArrayLike | None = None,
        mdot: ArrayLike = 0.0,
        margin: float = DEFAULT_MARGIN,
    ) -> None:
        if not (math.isfinite(ts) and ts > 0.0):
            raise ConfigError("ts must be > 0", value=ts)
        check_zeta(zeta)
        if constraint not in ("exact", "linear"):
            raise ConfigError("unknown constraint", value=constraint)
        limits = limits or Limits()
        self.ts = float(ts)
        self.constraint: Constraint = constraint
        self.zeta = float(zeta)
        self.margin = float(margin)
        self._x0 = six(x0_max, "x0_max")
        self._xd = six(xdot0_max, "xdot0_max")
        d_int = (0.0,) * len(AXES) if d_intrinsic is None else six(d_intrinsic, "d_intrinsic")
        self._axes = [limits.axis(j, zeta=zeta, d_intrinsic=d_int[j]) for j in range(len(AXES))]
        self._l_d = tuple(a.l_d for a in self._axes)
        self._u_d = tuple(a.u_d for a in self._axes)
        self._c_lk = tuple(a.c_lk for a in self._axes)
        self._c_uk = tuple(a.c_uk for a in self._axes)
        self._d_int = d_int
        self._mdot = six(mdot, "mdot")
        self._four_z2 = 4.0 * zeta * zeta
        self._m2 = impulse_peak(zeta)
        self._b: list[float] = [math.nan] * len(AXES)
        self._kappa: list[float] = [math.nan] * len(AXES)
        self.reset()

    def reset(self) -> None:
        """Forget the previous gains (the next step is not rate-limited)."""
        self._u: list[float] | None = None
        self._a_next: list[float] = [1.0] * len(AXES)
        self._b_next: list[float] = [0.0] * len(AXES)
        self.d_total: tuple[float, ...] = ()

    def kappa(self, axis: int, b: float) -> float:
        """The constraint's ``d* / m`` for bound ``b`` on ``axis`` (cached per axis), 1/s."""
        if b == self._b[axis]:
            return self._kappa[axis]
        if not (b > 0.0 and math.isfinite(b)):
            raise ConfigError("b must be > 0", value=b)
        x0, xd = self._x0[axis], self._xd[axis]
        if self.constraint == "linear":
            value = linear_kappa_scalar(b, x0, xd, self._m2, self.zeta)
        elif self.zeta == 1.0:
            value = exact_kappa_scalar(b, x0, xd)
        else:
            value = float(damping_kappa(b, x0, xd, constraint="exact", zeta=self.zeta))
        self._b[axis] = b
        self._kappa[axis] = value
        return value

    def step(
        self, m: Vector, b: Vector, mdot: Vector | None = None
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Gains for one control step.

        Args:
            m: Six inertias of this step, kg / kg m^2.
            b: Six error bounds, m / rad.
            mdot: Six inertia rates of this step for the rate limit (default the constant
                given to the constructor), kg/s.

        Returns:
            ``(d, k)``: six commanded damping gains and six stiffness gains.
        """
        ts = self.ts
        scale = (1.0 - self.margin) * ts
        kappas, bounds = self._kappa, self._b
        u_prev, a_prev, b_prev = self._u, self._a_next, self._b_next
        l_d, u_d, c_lk, c_uk, d_int = self._l_d, self._u_d, self._c_lk, self._c_uk, self._d_int
        mdots = self._mdot if mdot is None else mdot
        four_z2 = self._four_z2
        sqrt = math.sqrt
        d_out: list[float] = []
        k_out: list[float] = []
        totals: list[float] = []
        u_new: list[float] = []
        a_new: list[float] = []
        b_new: list[float] = []
        for j in range(6):
            mj = float(m[j])
            if not mj > 0.0:
                raise ConfigError("m must be > 0", value=mj)
            bj = b[j]
            d = (kappas[j] if bj == bounds[j] else self.kappa(j, float(bj))) * mj
            sm = sqrt(mj)
            lo = l_d[j]
            lo_k = c_lk[j] * sm
            if lo_k > lo:
                lo = lo_k
            hi = u_d[j]
            hi_k = c_uk[j] * sm
            if hi_k < hi:
                hi = hi_k
            if d < lo:
                d = lo
            if d > hi:
                d = hi
            if d < d_int[j]:
                d = d_int[j]
            if u_prev is not None:
                u_lim = a_prev[j] * u_prev[j] + b_prev[j]
                if u_lim * d < 1.0:
                    d = 1.0 / u_lim
            alpha = 1.0 + mdots[j] * ts / mj
            if not alpha > 0.0:
                raise ConfigError("the inertia falls faster than m/ts; mdot is not plausible")
            a_coef = 1.0 / alpha
            a_new.append(a_coef)
            b_new.append(scale / mj * a_coef * a_coef)
            u_new.append(1.0 / d if d > 0.0 else math.inf)
            totals.append(d)
            d_out.append(d - d_int[j])
            k_out.append(d * (d / mj) / four_z2)
        self._u, self._a_next, self._b_next = u_new, a_new, b_new
        self.d_total = tuple(totals)
        return tuple(d_out), tuple(k_out)
