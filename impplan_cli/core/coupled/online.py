"""The coupled planner one control step at a time: :class:`CoupledPlanner`.

Each step does for one sample what :func:`~.series.plan_series` does for a series: the
design of :mod:`.design` for ``(Lambda, b)`` and the rate limit of :mod:`.stability`
against the previous step. The full design (with its global worst-case search, a few
milliseconds) runs on the first step, when a bound changes, every ``check_every`` steps and
whenever the fast path does not converge. Otherwise the step starts from the previous
step's solution: Newton's method with each axis' maximum followed from where it was and the
previous derivatives (compiled, no global search), which for a slowly changing inertia
converges in one or two iterations. An unchanged ``(Lambda, b)`` reuses the target.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.coupled import design_kernels, kernels, modal_kernels
from impplan_cli.core.coupled.design import FEASIBLE_RTOL, TOL, CoupledGains, design_gains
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
        self._beta = np.concatenate([x0, xd])
        self._bounds = np.stack(
            [x0, *(np.asarray(getattr(self.limits, n)) for n in ("l_k", "u_k", "l_d", "u_d"))]
        )
        self._linear = constraint == "linear"
        n = N_AXES
        self._form = (
            np.empty(n),
            np.empty((n, n)),
            np.empty((n, n)),
            np.empty((n, n, n)),
            np.empty((n, n)),
        )
        self._measure = np.empty(n)
        self.reset()

    def reset(self) -> None:
        """Forget the previous steps (the next one runs the full design, unlimited)."""
        self.eps = self._eps_given
        self.eps_exceeded = False
        self.design: CoupledGains | None = None
        self.full_design = False
        self.limited = False
        self._limited_before = False
        self.unmet = False
        self.iterations = 0
        self._hint = 0.0
        self._ceiling = np.zeros(N_AXES)
        self._lam: FloatArray | None = None
        self._b: FloatArray | None = None
        self._since = 0
        self._w_max = 0.0
        self._K_target = np.zeros((N_AXES, N_AXES))
        self._D_target = np.zeros((N_AXES, N_AXES))
        self._prev: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self._floor = np.empty((N_AXES, N_AXES))
        self._raised = np.empty((N_AXES, N_AXES))
        self._raised_d = np.empty((N_AXES, N_AXES))

    def _check(self, lam: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray]:
        # copies: a control loop may refill the same buffers at every step
        lam_a = np.array(lam, dtype=np.float64, order="C")
        b_a = np.array(b, dtype=np.float64)
        if lam_a.shape != (N_AXES, N_AXES) or modal_kernels.spd_code(lam_a, SYMMETRY_RTOL):
            check_matrix(lam_a, "Lambda")  # raises, naming what is wrong
        if b_a.shape != (N_AXES,) or modal_kernels.positive_code(b_a):
            b_a = check_positive(six(b_a, "b"), "b")
        return lam_a, b_a

    def _full(self, lam: FloatArray, b: FloatArray) -> None:
        """The full design (global search), warm-started from the previous one."""
        self.design = design_gains(
            lam,
            b,
            x0_max=self._x0,
            xdot0_max=self._xd,
            limits=self.limits,
            constraint=self.constraint,
            zeta=self.zeta,
            compare=False,
            start=self.design,
        )
        self._v = np.log(np.diagonal(self.design.K)).copy()
        self._v_prev: FloatArray | None = None
        self._eq = self.design.limit.astype(np.int8).copy()
        self._jm, self._jd = (a.copy() for a in self.design.sensitivity)
        self._t_parts, self._c_parts = (a.copy() for a in self.design.track)
        self._K_target = self.design.K
        self._D_target = self.design.D
        self.iterations = self.design.iterations
        self._w_max = float(self.design.w[-1])
        self.full_design = True
        self._since = 0

    def _fast(self, lam: FloatArray, b: FloatArray) -> bool:
        """The warm-started compiled iteration; False when it does not converge (the state
        it leaves is then replaced by the full design)."""
        v = self._v
        if self._v_prev is not None:  # predict from the last two solutions
            self._v_prev, v = v, 2.0 * v - self._v_prev
        else:
            self._v_prev = v.copy()
        eq_before = self._eq.copy()
        self._bounds[0] = b
        used, converged = design_kernels.solve_tracked(
            lam,
            self.zeta,
            self._beta,
            self._linear,
            self._bounds,
            v,
            self._eq,
            self._jm,
            self._jd,
            True,
            self._t_parts,
            self._c_parts,
            self._form,
            self._measure,
            _MAX_ITER,
            TOL,
            _FD_STEP,
        )
        if not converged:
            return False
        self._v = v
        if not np.array_equal(eq_before, self._eq):
            self._v_prev = None
        self._K_target = np.diag(np.exp(v))
        self._D_target = self._form[4].copy()
        self._w_max = float(self._form[0][-1])
        self.iterations = used
        return True

    def step(self, lam: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Gains for one control step.

        Args:
            lam: (6, 6) task-space inertia of this step, kg / kg m / kg m^2.
            b: (6,) error bounds, m / rad.

        Returns:
            ``(K, D)``: (6, 6) stiffness and damping, N/m (N m/rad) and N s/m (N m s/rad).

        Raises:
            ConfigError: A malformed ``Lambda`` or ``b`` (named in the message).
        """
        lam_a, b_a = self._check(lam, b)
        same_b = self._b is not None and np.array_equal(b_a, self._b)
        self._since += 1
        self.full_design = False
        same_lam = self._lam is not None and np.array_equal(lam_a, self._lam)
        if self.design is None or not same_b or (0 < self.check_every <= self._since):
            full = True
        elif same_lam:
            full = False  # the same inertia and bounds: the same target
        else:
            full = not self._fast(lam_a, b_a)
        if full:
            self._full(lam_a, b_a)
            assert self.design is not None
            self._ceiling = np.maximum(b_a, self.design.peak) * (1.0 + FEASIBLE_RTOL)
        if self.eps is None:
            self.eps = default_eps(_HEADROOM * self._w_max, self.zeta)
        self.eps_exceeded = self.eps_exceeded or self._w_max * self.eps >= 1.0
        self._lam, self._b = lam_a, b_a
        K, D = self._K_target, self._D_target
        self._limited_before = self.limited
        self.limited = self.unmet = False
        if self._prev is not None and not (same_lam and self._prev[1] is K):
            K, D = self._rate_limit(lam_a, K, D)
        self._prev = (lam_a, K, D)
        return K.copy(), D.copy()

    def _rate_limit(
        self, lam: FloatArray, K: FloatArray, D: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Raise the target where its decrease would break the Lyapunov condition (skipped
        by the caller when neither the inertia nor the gains changed: the frozen decrease
        holds)."""
        assert self._prev is not None
        assert self.eps is not None
        lam0, K0, D0 = self._prev
        if not kernels.stiffness_floor(
            lam0, K0, D0, lam, self.ts, self.eps, self.margin, self._floor
        ):
            self.unmet = True
            return K, D
        assert self.design is not None
        code, self._hint = design_kernels.vet_raise(
            lam,
            K,
            D,
            self._floor,
            self.zeta,
            self._beta,
            self.design.t_peak,
            self.design.corner,
            self._ceiling,
            self._hint if self._limited_before else 0.0,
            _STEPS,
            self._raised,
            self._raised_d,
        )
        if not code:
            return K, D
        self.limited = True
        return self._raised.copy(), self._raised_d.copy()
