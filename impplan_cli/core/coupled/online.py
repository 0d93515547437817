"""The coupled planner one control step at a time: :class:`CoupledPlanner`.

Each step does for one sample what :func:`~.series.plan_series` does for a series: the
design of :mod:`.design` for ``(Lambda, b)``, the floor of the intrinsic damping
(:mod:`.intrinsic`) and the rate limit of :mod:`.stability` against the previous step. The
full design (with its global worst-case search, a few milliseconds) runs on the first step,
when a bound changes, every ``check_every`` steps and whenever the fast path does not
converge. Otherwise the step starts from the previous step's solution: Newton's method with
each axis' maximum followed from where it was and the previous derivatives (no global
search), which for a slowly changing inertia converges in one or two iterations. An
unchanged ``(Lambda, b)`` reuses the target.

Everything but the full design is one compiled call (:mod:`.online_kernels`) on arrays
allocated once: the check of the inertia (finite, symmetric, a Cholesky factorisation), the
comparison with the previous step, the Newton iteration, the floor and the rate limit.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.coupled import online_kernels as ok
from impplan_cli.core.coupled.design import FEASIBLE_RTOL, TOL, CoupledGains, design_gains
from impplan_cli.core.coupled.intrinsic import FLOOR_MARGIN, with_intrinsic
from impplan_cli.core.coupled.matrices import N_AXES, SYMMETRY_RTOL, check_matrix
from impplan_cli.core.coupled.stability import DEFAULT_MARGIN, default_eps
from impplan_cli.core.planning.limits import Limits, check_positive, six
from impplan_cli.core.planning.peaks import Constraint, check_zeta
from impplan_cli.errors import ConfigError

FloatArray = NDArray[np.float64]

_MAX_ITER = 6
_STEPS = 4
_FD_STEP = 1e-6
_HEADROOM = 4.0
"""With ``eps`` not given: modal frequencies up to this many times the first design's."""


class CoupledPlanner:
    """``K`` and ``D`` for one control step at a time, with the rate limit's state.

    Args:
        x0_max, xdot0_max: (6,) disturbance box, m (rad) and m/s (rad/s).
        ts: Sampling time, s.
        limits: Actuation limits (default the paper's).
        constraint: ``"exact"`` or ``"linear"``.
        zeta: Damping ratio of every mode.
        margin: Share of the frozen-gain decrease of the Lyapunov function kept per step.
        eps: The Lyapunov function's ``eps``, s; it must stay below ``1 / w`` for every
            modal frequency ``w`` the planner commands. Default: ``default_eps`` of four
            times the first design's largest modal frequency (``eps_exceeded`` tells when a
            later design goes beyond).
        check_every: Run the full design (with the global search) every this many steps
            even when nothing else asks for it; 0 never.
        d_intrinsic: (6,) intrinsic damping (or one value for every axis), N s/m
            (N m s/rad), as :func:`~.series.plan_series` takes it: the plan is for the total
            damping, raised where the commanded ``D - diag(d_intrinsic)`` would not be
            positive definite, and :meth:`step` returns the commanded damping
            (:attr:`D_total` the total).

    Example:
        >>> planner = CoupledPlanner(x0_max=x0, xdot0_max=xd, ts=0.0025)   # doctest: +SKIP
        >>> K, D = planner.step(Lambda, b)                                 # doctest: +SKIP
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
        margin: float = DEFAULT_MARGIN,
        eps: float | None = None,
        check_every: int = 0,
        d_intrinsic: ArrayLike | None = None,
    ) -> None:
        if not (math.isfinite(ts) and ts > 0.0):
            raise ConfigError("ts must be > 0", value=ts)
        check_zeta(zeta)
        if constraint not in ("exact", "linear"):
            raise ConfigError("unknown constraint", value=constraint, hint="use exact or linear")
        if not 0.0 < margin < 1.0:
            raise ConfigError("margin must be in (0, 1)", value=margin)
        if eps is not None and not (math.isfinite(eps) and eps > 0.0):
            raise ConfigError("eps must be > 0", value=eps)
        self.ts = float(ts)
        self.limits = limits or Limits()
        self.constraint: Constraint = constraint
        self.zeta = float(zeta)
        self.margin = float(margin)
        self.check_every = int(check_every)
        self._eps_given = eps
        x0 = check_positive(six(x0_max, "x0_max"), "x0_max", strict=False)
        xd = check_positive(six(xdot0_max, "xdot0_max"), "xdot0_max", strict=False)
        self._x0, self._xd = x0, xd
        self._d_int: FloatArray | None = None
        if d_intrinsic is not None:
            d_int = six(d_intrinsic, "d_intrinsic")
            self._d_int = check_positive(d_int, "d_intrinsic", strict=False)
        n = N_AXES
        parts = 2 if constraint == "linear" else 1
        self._fs = np.zeros(ok.N_FS)
        self._flags = np.zeros(ok.N_FLAGS, dtype=np.int64)
        self._lam_in, self._b_in = np.empty((n, n)), np.empty(n)
        self._beta = np.concatenate([x0, xd])
        self._bounds = np.stack(
            [x0, *(np.asarray(getattr(self.limits, a)) for a in ("l_k", "u_k", "l_d", "u_d"))]
        )
        self._v, self._v_prev = np.zeros(n), np.zeros(n)
        self._eq = np.zeros(n, dtype=np.int8)
        self._jm, self._jd = np.zeros((n, n)), np.zeros((n, n))
        self._t_parts = np.zeros((parts, n))
        self._c_parts = np.ones((parts, n, 2 * n))
        self._form = (
            np.empty(n),
            np.empty((n, n)),
            np.empty((n, n)),
            np.empty((n, n, n)),
            np.empty((n, n)),
        )
        self._K_t, self._D_t = np.zeros((n, n)), np.zeros((n, n))
        self._lam_prev, self._b_prev = np.zeros((n, n)), np.zeros(n)
        self._K_prev, self._D_prev = np.zeros((n, n)), np.zeros((n, n))
        self._t_peak, self._corner = np.zeros(n), np.ones((n, 2 * n))
        self._ceiling = np.zeros(n)
        self._K_out, self._D_out = np.zeros((n, n)), np.zeros((n, n))
        self._state = (
            self._fs,
            self._flags,
            self._bounds,
            self._beta,
            np.zeros(n) if self._d_int is None else self._d_int,
            self._v,
            self._v_prev,
            self._eq,
            self._jm,
            self._jd,
            self._t_parts,
            self._c_parts,
            self._form,
            np.empty(n),
            self._K_t,
            self._D_t,
            self._lam_prev,
            self._b_prev,
            self._K_prev,
            self._D_prev,
            self._t_peak,
            self._corner,
            self._ceiling,
            self._K_out,
            self._D_out,
        )
        self.reset()

    def reset(self) -> None:
        """Forget the previous steps (the next one runs the full design, unlimited)."""
        self.eps = self._eps_given
        self.eps_exceeded = False
        self.design: CoupledGains | None = None
        self._unscaled: CoupledGains | None = None
        fs, flags = self._fs, self._flags
        fs[:] = 0.0
        fs[ok.F_ZETA], fs[ok.F_TS], fs[ok.F_MARGIN] = self.zeta, self.ts, self.margin
        fs[ok.F_EPS] = 0.0 if self.eps is None else self.eps
        fs[ok.F_TOL], fs[ok.F_FD_STEP] = TOL, _FD_STEP
        fs[ok.F_SYM_RTOL], fs[ok.F_FLOOR] = SYMMETRY_RTOL, FLOOR_MARGIN
        flags[:] = 0
        flags[ok.I_LINEAR] = self.constraint == "linear"
        flags[ok.I_MAX_ITER] = _MAX_ITER
        flags[ok.I_CHECK_EVERY] = self.check_every
        flags[ok.I_STEPS] = _STEPS
        flags[ok.I_HAS_DINT] = self._d_int is not None

    @property
    def full_design(self) -> bool:
        """Whether the last step ran the full design (with the global search)."""
        return bool(self._flags[ok.I_FULL])

    @property
    def limited(self) -> bool:
        """Whether the last step was raised above its target by the rate limit."""
        return bool(self._flags[ok.I_LIMITED])

    @property
    def unmet(self) -> bool:
        """Whether no stiffness kept the last step's Lyapunov decrease (target kept)."""
        return bool(self._flags[ok.I_UNMET])

    @property
    def iterations(self) -> int:
        """Newton iterations of the last design (full or warm-started)."""
        return int(self._flags[ok.I_ITERATIONS])

    @property
    def D_total(self) -> FloatArray:
        """(6, 6) the last step's total damping (the commanded plus the intrinsic)."""
        return np.array(self._D_prev, np.float64)

    def _full(self, lam: FloatArray, b: FloatArray) -> None:
        """The full design (global search), warm-started from the previous one."""
        g = design_gains(
            lam,
            b,
            x0_max=self._x0,
            xdot0_max=self._xd,
            limits=self.limits,
            constraint=self.constraint,
            zeta=self.zeta,
            compare=False,
            start=self._unscaled,
        )
        self._unscaled = g
        if self._d_int is not None:
            g_total = with_intrinsic(
                g, lam, b, self._d_int, beta=self._beta, zeta=self.zeta, limits=self.limits
            )
        else:
            g_total = g
        self.design = g_total
        self._v[:] = np.log(np.diagonal(g.K))
        self._eq[:] = g.limit
        self._jm[:], self._jd[:] = g.sensitivity
        self._t_parts[:], self._c_parts[:] = g.track
        self._K_t[:], self._D_t[:] = g_total.K, g_total.D
        self._t_peak[:], self._corner[:] = g_total.t_peak, g_total.corner
        self._ceiling[:] = np.maximum(b, g_total.peak) * (1.0 + FEASIBLE_RTOL)
        flags = self._flags
        flags[ok.I_ITERATIONS] = g.iterations
        flags[ok.I_HAVE_VPREV] = 0
        flags[ok.I_HAVE_DESIGN] = 1
        flags[ok.I_FULL] = 1
        flags[ok.I_SINCE] = 0
        self._fs[ok.F_W_MAX] = g_total.w[-1]
        if self.eps is None:
            self.eps = default_eps(_HEADROOM * float(g_total.w[-1]), self.zeta)
            self._fs[ok.F_EPS] = self.eps

    def step(self, lam: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Gains for one control step.

        Args:
            lam: (6, 6) task-space inertia of this step, kg / kg m / kg m^2.
            b: (6,) error bounds, m / rad.

        Returns:
            ``(K, D)``: (6, 6) stiffness and commanded damping, N/m (N m/rad) and N s/m
            (N m s/rad); the damping is the total less ``diag(d_intrinsic)`` when the
            planner was given intrinsic damping.

        Raises:
            ConfigError: A malformed ``Lambda`` or ``b`` (named in the message).
        """
        lam_a, b_a = np.asarray(lam, dtype=np.float64), np.asarray(b, dtype=np.float64)
        if lam_a.shape != (N_AXES, N_AXES):
            check_matrix(lam_a, "Lambda")  # raises, naming the shape
        if b_a.shape != (N_AXES,):
            b_a = np.asarray(six(b_a, "b"))
        # copies: a control loop may refill the same buffers at every step
        self._lam_in[:] = lam_a
        self._b_in[:] = b_a
        code = ok.step(self._lam_in, self._b_in, ok.NORMAL, *self._state)
        if code == ok.NEED_FULL:
            self._full(self._lam_in, self._b_in)
            code = ok.step(self._lam_in, self._b_in, ok.AFTER_FULL, *self._state)
        elif code == ok.BAD_LAMBDA:
            check_matrix(self._lam_in, "Lambda")  # raises, naming what is wrong
        elif code == ok.BAD_B:
            check_positive(self._b_in, "b")  # raises, naming the axis
        if code != ok.DONE:  # every code above raised or ended the step
            raise ConfigError("the coupled step did not finish", value=code)
        w_max = self._fs[ok.F_W_MAX]
        if w_max * self._fs[ok.F_EPS] >= 1.0:
            self.eps_exceeded = True
        return self._K_out.copy(), self._D_out.copy()
