"""The coupled planner one control step at a time: :class:`CoupledPlanner`.

Each step does for one sample what :func:`~.series.plan_series` does for a series: the
design of :mod:`.design` for ``(Lambda, b)``, the floor of the intrinsic damping
(:mod:`.intrinsic`) and the rate limit of :mod:`.stability` against the previous step. The
full design (with its global worst-case search, a few milliseconds) runs on the first step,
every ``check_every`` steps and whenever the fast path does not converge. Otherwise the step
starts from the previous step's solution: Newton's method with each axis' maximum followed
from where it was and the previous derivatives (no global search), which for a slowly
changing inertia converges in one or two iterations. An unchanged ``(Lambda, b)`` reuses the
target.

A bound change (``incremental``) returns at once the solution with every modal frequency
scaled to keep the new bound (:mod:`.safe_kernels`; a loosened bound keeps the gains), and
the design for the new bound advances one piece of bounded cost per step
(:func:`~impplan_cli.core.coupled.design.checked_steps`) while each step recomputes the
scaled gains for its inertia; the finished
design is then followed to the step's inertia, a few Newton iterations a step, and the rate
limit takes the gains down to it. docs/method.md ("A bound change") has what each step
guarantees.

Everything but the full design and the pieces of a design is one compiled call
(:mod:`.step_kernels`) on arrays allocated once: the check of the inertia (finite,
symmetric, a Cholesky factorisation), the comparison with the previous step, the Newton
iteration, the floor and the rate limit.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.coupled.design import (
    FEASIBLE_RTOL,
    TOL,
    CoupledGains,
    checked_steps,
    design_gains,
)
from impplan_cli.core.coupled.intrinsic import FLOOR_MARGIN, with_intrinsic, with_intrinsic_steps
from impplan_cli.core.coupled.matrices import N_AXES, SYMMETRY_RTOL, check_matrix
from impplan_cli.core.coupled.online import step_kernels as ok
from impplan_cli.core.coupled.peaks.search import Steps, Workspace
from impplan_cli.core.coupled.stability import DEFAULT_MARGIN, default_eps
from impplan_cli.core.planning.limits import Limits, check_positive, six
from impplan_cli.core.planning.peaks import Constraint, check_zeta
from impplan_cli.errors import ConfigError

FloatArray = NDArray[np.float64]

_MAX_ITER = 6
_STEPS = 4
_CHUNK = 48
"""Grid points per piece of a design's search in a step (about 25 us here)."""
_CATCH_ITER = 2
"""Newton iterations per step from a new design to the step's inertia (:meth:`step`): two
bring the inertia's change of one step to the tolerance, where one leaves about its square
and never converges while the inertia moves."""
_CATCH_FIRST = 1
"""The same for the first such step, the one after the design's installation (a cold start
for the loop's caches): one, which takes the design most of the way."""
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
        incremental: On a bound change, return at once the previous gains with every modal
            frequency scaled to keep the new bound, and compute the design for it over the
            following steps (a piece of bounded cost per step); False runs the full design
            in the step that changes the bound, as :func:`~.series.plan_series` does.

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
        incremental: bool = True,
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
        self.incremental = bool(incremental)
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
        self._K_base = np.zeros((n, n))
        self._t_exact, self._c_exact = np.zeros(n), np.ones((n, 2 * n))
        self._t_ab, self._c_ab = np.zeros((2, n)), np.ones((2, n, 2 * n))
        self._safe_peak = np.zeros(n)
        self._workspace = Workspace()
        self._safe_state = (
            self._fs,
            self._flags,
            self._bounds,
            self._beta,
            np.zeros(n) if self._d_int is None else self._d_int,
            self._K_base,
            self._t_exact,
            self._c_exact,
            self._t_ab,
            self._c_ab,
            self._form,
            self._K_t,
            self._D_t,
            self._lam_prev,
            self._b_prev,
            self._K_prev,
            self._D_prev,
            self._K_out,
            self._D_out,
            self._safe_peak,
        )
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
            self._t_ab,
            self._c_ab,
            self._K_base,
            self._t_exact,
            self._c_exact,
            self._safe_peak,
        )
        self.reset()

    def reset(self) -> None:
        """Forget the previous steps (the next one runs the full design, unlimited)."""
        self.eps = self._eps_given
        self.eps_exceeded = False
        self.design: CoupledGains | None = None
        self._unscaled: CoupledGains | None = None
        self._pending: Steps[tuple[CoupledGains, CoupledGains]] | None = None
        self._pending_b = np.zeros(N_AXES)
        self._safe = self._new_bound = False
        fs, flags = self._fs, self._flags
        fs[:] = 0.0
        fs[ok.F_ZETA], fs[ok.F_TS], fs[ok.F_MARGIN] = self.zeta, self.ts, self.margin
        fs[ok.F_EPS] = 0.0 if self.eps is None else self.eps
        fs[ok.F_TOL] = TOL
        fs[ok.F_SYM_RTOL], fs[ok.F_FLOOR] = SYMMETRY_RTOL, FLOOR_MARGIN
        fs[ok.F_RTOL] = FEASIBLE_RTOL
        flags[:] = 0
        flags[ok.I_LINEAR] = self.constraint == "linear"
        flags[ok.I_MAX_ITER] = _MAX_ITER
        flags[ok.I_CHECK_EVERY] = self.check_every
        flags[ok.I_STEPS] = _STEPS
        flags[ok.I_HAS_DINT] = self._d_int is not None
        flags[ok.I_INCREMENTAL] = self.incremental
        flags[ok.I_CATCH_ITER] = _CATCH_ITER

    @property
    def full_design(self) -> bool:
        """Whether the last step ran the full design (with the global search)."""
        return bool(self._flags[ok.I_FULL])

    @property
    def bound_changed(self) -> bool:
        """Whether the last step's bound differed from the previous step's."""
        return self._new_bound

    @property
    def safe(self) -> bool:
        """Whether the last step returned the scaled gains of a bound change (the design
        for the new bound under way, :attr:`designing`)."""
        return self._safe

    @property
    def designing(self) -> bool:
        """Whether the design for a changed bound is still under way."""
        return self._pending is not None

    @property
    def scale(self) -> float:
        """The factor of every modal frequency of the last safe step (1: the gains kept, and
        for any other step)."""
        return float(self._fs[ok.F_SCALE]) if self._safe else 1.0

    @property
    def feasible(self) -> NDArray[np.bool_] | None:
        """(6,) bool: whether each axis' bound is kept, as the design reports it (an upper
        limit or a bound below what any gains reach makes an axis infeasible, as per axis);
        None before the first step. A safe step keeps every bound it returns gains for."""
        if self.design is None:
            return None
        if self._safe:
            return np.ones(N_AXES, dtype=bool)
        return np.asarray(self.design.feasible, dtype=bool)

    @property
    def peak(self) -> FloatArray:
        """(6,) the guaranteed worst case of the last step's target, m / rad: the design's
        peaks, or for a safe step the bound of the scaled gains (``a + (e - a) / s``)."""
        if self._safe:
            return np.array(self._safe_peak, np.float64)
        if self.design is None:
            return np.full(N_AXES, np.nan)
        return np.array(self.design.peak, np.float64)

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
        self._pending = None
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
            scaling=self.incremental,
        )
        if self._d_int is not None:
            g_total = with_intrinsic(
                g, lam, b, self._d_int, beta=self._beta, zeta=self.zeta, limits=self.limits
            )
        else:
            g_total = g
        self._install(g, g_total, b)
        self._flags[ok.I_FULL] = 1

    def _design(self, lam: FloatArray, b: FloatArray) -> Steps[tuple[CoupledGains, CoupledGains]]:
        """The full design in pieces (:func:`~.design.design_steps`); ``lam`` and ``b`` are
        the caller's copies."""
        g = yield from checked_steps(
            lam,
            b,
            self._x0,
            self._xd,
            self.limits,
            constraint=self.constraint,
            zeta=self.zeta,
            compare=False,
            start=self._unscaled,
            scaling=True,
            scalar=True,
            chunk=_CHUNK,
            workspace=self._workspace,
        )
        g_total = g
        if self._d_int is not None:
            yield
            g_total = yield from with_intrinsic_steps(
                g, lam, b, self._d_int, beta=self._beta, zeta=self.zeta, limits=self.limits,
                workspace=self._workspace,
            )  # fmt: skip
        yield  # the installation (:meth:`_install`) is the next step's work
        return g, g_total

    def _install(self, g: CoupledGains, g_total: CoupledGains, b: FloatArray) -> None:
        """Make ``g`` (and its total ``g_total``) the design the next steps start from."""
        self._unscaled = g
        self.design = g_total
        self._v[:] = np.log(np.diagonal(g.K))
        self._eq[:] = g.limit
        self._jm[:], self._jd[:] = g.sensitivity
        self._t_parts[:], self._c_parts[:] = g.track
        if g.scaling is not None:
            self._t_ab[:], self._c_ab[:] = g.scaling.t, g.scaling.corner
        self._K_t[:], self._D_t[:] = g_total.K, g_total.D
        self._t_peak[:], self._corner[:] = g_total.t_peak, g_total.corner
        self._ceiling[:] = np.maximum(b, g_total.peak) * (1.0 + FEASIBLE_RTOL)
        flags = self._flags
        flags[ok.I_ITERATIONS] = g.iterations
        flags[ok.I_HAVE_VPREV] = 0
        flags[ok.I_HAVE_DESIGN] = 1
        flags[ok.I_SINCE] = 0
        self._fs[ok.F_W_MAX] = g_total.w[-1]
        if self.eps is None:
            self.eps = default_eps(_HEADROOM * float(g_total.w[-1]), self.zeta)
            self._fs[ok.F_EPS] = self.eps

    def _start_design(self, lam: FloatArray, b: FloatArray) -> None:
        """A bound change: the design for ``b`` in pieces, from the last design."""
        self._pending_b[:] = b
        self._pending = self._design(lam.copy(), self._pending_b.copy())

    def _safe_step(self, lam: FloatArray, b: FloatArray) -> int:
        """The scaled gains; then, when the bound changed, the design for it started, else
        one piece of the pending design, installed when done: its stiffness is then the one
        scaled, and Newton's method starts from it (:data:`~.step_kernels.CATCH_UP`)."""
        code = int(ok.safe_step(lam, b, *self._safe_state))
        if code != ok.DONE:
            return code
        self._safe = True
        if self._flags[ok.I_B_CHANGED]:  # the step's cost stays bounded: no piece in it
            self._new_bound = True
            self._start_design(lam, b)
            return code
        if self._pending is None:
            return code
        try:
            next(self._pending)
        except StopIteration as done:
            g, g_total = done.value
            self._pending = None
            self._install(g, g_total, self._pending_b)
            self._K_base[:] = g.K
            self._t_exact[:], self._c_exact[:] = g.track[0][0], g.track[1][0]
            self._flags[ok.I_REDESIGN] = 1
            self._flags[ok.I_CATCH_ITER] = _CATCH_FIRST
        return code

    def start(self, lam: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The first design, made before a control loop starts: forgets the previous steps
        and runs the full design (its global worst-case search, a few milliseconds) for
        ``lam`` and ``b``, so that every :meth:`step` of the loop is one bounded call (about
        50 to 100 us here, a bound change included). Without it, the loop's first step
        does this.

        Returns:
            ``(K, D)`` as :meth:`step` does.
        """
        self.reset()
        return self.step(lam, b)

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
        self._safe = self._new_bound = False
        if self._pending is not None:  # a bound changed again restarts the design
            code = self._safe_step(self._lam_in, self._b_in)
        else:
            code = ok.step(self._lam_in, self._b_in, ok.NORMAL, *self._state)
            if code == ok.NEW_BOUND:  # the scaled gains written; the design for b starts
                self._safe = self._new_bound = True
                self._start_design(self._lam_in, self._b_in)
                code = ok.DONE
            elif code == ok.CATCH_UP:  # the new design's scaled gains written
                self._safe = True
                self._flags[ok.I_CATCH_ITER] = _CATCH_ITER
                code = ok.DONE
        if code == ok.NEED_FULL:
            self._safe = False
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
