"""The compiled step of :class:`~.planner.CoupledPlanner`: one call per control step.

:func:`step` checks the inertia and the bounds, decides whether the step needs the full
design (returned to the caller, which runs it and calls again with :data:`AFTER_FULL`),
runs the warm-started Newton iteration of :mod:`.design_kernels`, raises the target for the
intrinsic damping (:mod:`.intrinsic`) and applies the rate limit of :mod:`.stability`, all
into preallocated arrays: no Python between the pieces, no allocation the caller sees.

The planner's state lives in a few arrays (see :class:`~.planner.CoupledPlanner`):

- ``fs`` (float64): :data:`F_ZETA`, :data:`F_TS`, :data:`F_EPS`, :data:`F_MARGIN`,
  :data:`F_HINT`, :data:`F_W_MAX`, :data:`F_TOL` and the ``F_*`` below;
- ``flags`` (int64): the ``I_*`` indices below;
- the Newton state ``v, v_prev, eq, jm, jd, t_parts, c_parts``, the modal form
  ``w, P, Q, C, D`` and ``measure`` (as :func:`~.design_kernels.solve_tracked` takes them);
- the targets ``K_t, D_t`` (total damping), the previous output ``K_prev, D_prev`` and
  inertia ``lam_prev``, the last bounds ``b_prev``, what the vetted raise keeps
  (``t_peak, corner, ceiling``), and the outputs ``K_out, D_out`` (commanded damping).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.coupled.design_kernels import solve_tracked, vet_raise
from impplan_cli.core.coupled.kernels import (
    cholesky,
    compiled,
    stiffness_floor,
)
from impplan_cli.core.coupled.online.safe_kernels import (
    damping_root,
    follow_parts,
    largest_ratio,
    scaled_target,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
CodeArray = NDArray[np.int8]

(
    F_ZETA,
    F_TS,
    F_EPS,
    F_MARGIN,
    F_HINT,
    F_W_MAX,
    F_TOL,
    F_SYM_RTOL,
    F_FLOOR,
    F_SCALE,
    F_RTOL,
) = range(11)
"""Indices into ``fs``; ``F_FLOOR`` is the intrinsic floor's relative margin, ``F_SCALE``
the last safe step's frequency factor, ``F_RTOL`` the tolerance of a bound."""
N_FS = 11
(
    I_LINEAR,
    I_MAX_ITER,
    I_HAVE_PREV,
    I_HAVE_VPREV,
    I_HAVE_OUT,
    I_AT_TARGET,
    I_LIMITED,
    I_LIMITED_BEFORE,
    I_UNMET,
    I_ITERATIONS,
    I_SINCE,
    I_CHECK_EVERY,
    I_STEPS,
    I_HAVE_DESIGN,
    I_HAS_DINT,
    I_FULL,
    I_REDESIGN,
    I_INCREMENTAL,
    I_CATCH_ITER,
    I_B_CHANGED,
) = range(20)
"""Indices into ``flags``; ``I_REDESIGN``: Newton's method runs from a newly installed design
(made for an earlier inertia) to this step's inertia, at most ``I_CATCH_ITER`` iterations a
step (the planner sets one for the first such step, two after), until it converges;
``I_INCREMENTAL``: a bound change returns :data:`NEW_BOUND` instead of :data:`NEED_FULL`;
``I_B_CHANGED``: :func:`safe_step`'s bound was not the previous step's."""
N_FLAGS = 20

DONE, BAD_LAMBDA, BAD_B, NEED_FULL, NEW_BOUND, CATCH_UP = 0, 1, 2, 3, 4, 5
"""What :func:`step` returns: the outputs are written; the inertia or the bounds are not
valid (the caller names what is wrong); the caller must run the full design; the bound
changed (the caller takes the safe gains, :func:`safe_step`); Newton's method from a new
design has not reached this step's inertia yet (its progress kept; the caller takes the
safe gains of that design)."""
NORMAL, AFTER_FULL = 0, 1
"""Modes of :func:`step`: a step, or the end of a step whose full design the caller ran."""


@compiled
def valid_inertia(lam: FloatArray, rtol: float) -> bool:
    """Finite, symmetric to ``rtol`` of its largest entry, and positive definite."""
    n = lam.shape[0]
    scale = 0.0
    for i in range(n):
        for j in range(n):
            if not math.isfinite(lam[i, j]):
                return False
            scale = max(scale, abs(lam[i, j]))
    for i in range(n):
        for j in range(i + 1, n):
            if abs(lam[i, j] - lam[j, i]) > rtol * scale:
                return False
    _, ok = cholesky(lam)
    return ok


@compiled
def step(
    lam: FloatArray,
    b: FloatArray,
    mode: int,
    fs: FloatArray,
    flags: IntArray,
    bounds: FloatArray,
    beta: FloatArray,
    d_int: FloatArray,
    v: FloatArray,
    v_prev: FloatArray,
    eq: CodeArray,
    jm: FloatArray,
    jd: FloatArray,
    t_parts: FloatArray,
    c_parts: FloatArray,
    form: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    measure: FloatArray,
    K_t: FloatArray,
    D_t: FloatArray,
    lam_prev: FloatArray,
    b_prev: FloatArray,
    K_prev: FloatArray,
    D_prev: FloatArray,
    t_peak: FloatArray,
    corner: FloatArray,
    ceiling: FloatArray,
    K_out: FloatArray,
    D_out: FloatArray,
    t_ab: FloatArray,
    c_ab: FloatArray,
    K_base: FloatArray,
    t_exact: FloatArray,
    c_exact: FloatArray,
    peak: FloatArray,
) -> int:
    """One control step of the coupled planner (module docstring); returns ``DONE``,
    ``BAD_LAMBDA``, ``BAD_B``, ``NEED_FULL``, ``NEW_BOUND`` or ``CATCH_UP``. With
    ``I_INCREMENTAL`` the maxima of the box's position and velocity parts (``t_ab``,
    ``c_ab``) are followed too, for a bound change's scaled gains: on ``NEW_BOUND`` and
    ``CATCH_UP`` the outputs are :func:`safe_step`'s, of ``K_base`` (on a bound change the
    current solution, with its followed maxima ``t_exact``, ``c_exact``, unless a new design
    is being followed to the inertia)."""
    n = lam.shape[0]
    new_target = mode == AFTER_FULL
    same_lam = False
    if mode == NORMAL:
        if not valid_inertia(lam, fs[F_SYM_RTOL]):
            return BAD_LAMBDA
        for i in range(n):
            if not (b[i] > 0.0 and b[i] < math.inf):
                return BAD_B
        same_b = flags[I_HAVE_PREV] == 1
        same_lam = flags[I_HAVE_PREV] == 1
        if same_b:
            for i in range(n):
                if b[i] != b_prev[i]:
                    same_b = False
                    break
        if same_lam:
            for i in range(n):
                for j in range(n):
                    if lam[i, j] != lam_prev[i, j]:
                        same_lam = False
                        break
        flags[I_SINCE] += 1
        flags[I_FULL] = 0
        every = flags[I_CHECK_EVERY]
        if flags[I_HAVE_DESIGN] == 1 and not same_b and flags[I_INCREMENTAL] == 1:
            flags[I_SINCE] -= 1
            if flags[I_REDESIGN] == 0:  # the current solution (else the new design's)
                K_base[:, :] = 0.0
                for i in range(n):
                    K_base[i, i] = math.exp(v[i])
                t_exact[:] = t_parts[0]
                c_exact[:, :] = c_parts[0]
            code = safe_step(
                lam, b, fs, flags, bounds, beta, d_int, K_base, t_exact, c_exact, t_ab, c_ab,
                form, K_t, D_t, lam_prev, b_prev, K_prev, D_prev, K_out, D_out, peak,
            )  # fmt: skip
            return NEW_BOUND if code == DONE else code
        if flags[I_HAVE_DESIGN] == 0 or not same_b or (0 < every <= flags[I_SINCE]):
            return NEED_FULL
        catching = flags[I_REDESIGN] == 1
        if not same_lam or catching:
            v_try = v.copy()
            if flags[I_HAVE_VPREV] == 1 and not catching:  # predict from the last two
                for i in range(n):
                    v_try[i] = 2.0 * v[i] - v_prev[i]
            else:
                flags[I_HAVE_VPREV] = 1
            eq_before = eq.copy()
            bounds[0, :] = b
            used, converged = solve_tracked(
                lam,
                fs[F_ZETA],
                beta,
                flags[I_LINEAR] == 1,
                bounds,
                v_try,
                eq,
                jm,
                jd,
                True,
                t_parts,
                c_parts,
                form,
                measure,
                flags[I_CATCH_ITER] if catching else flags[I_MAX_ITER],
                fs[F_TOL],
            )
            v_prev[:] = v
            if catching:
                v[:] = v_try  # the progress is kept, converged or not
                flags[I_HAVE_VPREV] = 0
                if not converged:
                    code = safe_step(
                        lam, b, fs, flags, bounds, beta, d_int, K_base, t_exact, c_exact,
                        t_ab, c_ab, form, K_t, D_t, lam_prev, b_prev, K_prev, D_prev, K_out,
                        D_out, peak,
                    )  # fmt: skip
                    return CATCH_UP if code == DONE else code
                flags[I_REDESIGN] = 0
            if not converged:
                return NEED_FULL
            v[:] = v_try
            for i in range(n):
                if eq[i] != eq_before[i]:
                    flags[I_HAVE_VPREV] = 0
            w, D = form[0], form[4]
            if flags[I_INCREMENTAL] == 1:
                follow_parts(w, form[3], fs[F_ZETA], beta, t_ab, c_ab, np.empty(n), np.empty(n))
            K_t[:, :] = 0.0
            for i in range(n):
                K_t[i, i] = math.exp(v[i])
            D_t[:, :] = D
            fs[F_W_MAX] = w[n - 1]
            flags[I_ITERATIONS] = used
            if flags[I_HAS_DINT] == 1:
                root = damping_root(D_t, d_int, fs[F_FLOOR])
                if root != 1.0:
                    K_t *= root * root
                    D_t *= root
                    fs[F_W_MAX] *= root
            new_target = True
    # the rate limit against the previous step (skipped when neither the inertia nor the
    # target changed and the previous step kept its target: the frozen decrease holds)
    flags[I_LIMITED_BEFORE] = flags[I_LIMITED]
    flags[I_LIMITED] = 0
    flags[I_UNMET] = 0
    K_out[:, :] = K_t
    D_out[:, :] = D_t
    if flags[I_HAVE_OUT] == 1 and (new_target or not same_lam or flags[I_AT_TARGET] == 0):
        floor = np.empty((n, n))
        if not stiffness_floor(
            lam_prev, K_prev, D_prev, lam, fs[F_TS], fs[F_EPS], fs[F_MARGIN], floor
        ):
            flags[I_UNMET] = 1
        else:
            code, hint = vet_raise(
                lam,
                K_t,
                D_t,
                floor,
                fs[F_ZETA],
                beta,
                t_peak,
                corner,
                ceiling,
                fs[F_HINT] if flags[I_LIMITED_BEFORE] == 1 else 0.0,
                flags[I_STEPS],
                K_out,
                D_out,
            )
            fs[F_HINT] = hint
            if code:
                flags[I_LIMITED] = 1
    flags[I_AT_TARGET] = 1 - flags[I_LIMITED]
    lam_prev[:, :] = lam
    b_prev[:] = b
    K_prev[:, :] = K_out
    D_prev[:, :] = D_out
    flags[I_HAVE_PREV] = 1
    flags[I_HAVE_OUT] = 1
    if flags[I_HAS_DINT] == 1:  # the controller commands the total less the robot's own
        for i in range(n):
            D_out[i, i] -= d_int[i]
    return DONE


@compiled
def safe_step(
    lam: FloatArray,
    b: FloatArray,
    fs: FloatArray,
    flags: IntArray,
    bounds: FloatArray,
    beta: FloatArray,
    d_int: FloatArray,
    K_base: FloatArray,
    t_exact: FloatArray,
    c_exact: FloatArray,
    t_ab: FloatArray,
    c_ab: FloatArray,
    form: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    K_t: FloatArray,
    D_t: FloatArray,
    lam_prev: FloatArray,
    b_prev: FloatArray,
    K_prev: FloatArray,
    D_prev: FloatArray,
    K_out: FloatArray,
    D_out: FloatArray,
    peak: FloatArray,
) -> int:
    """A step while the design for a changed bound is under way: ``K_base``'s modal
    frequencies scaled to keep ``b`` (:func:`~.safe_kernels.scaled_target`), then the rate
    limit, whose raise is a further uniform scaling (``K = s_max K*``, ``D = sqrt(s_max) D*``
    with ``s_max`` the largest eigenvalue of ``K*^-1 floor``), which never raises a peak.
    Returns ``DONE``, ``BAD_LAMBDA``, ``BAD_B`` or ``NEED_FULL`` (no scaling keeps ``b``);
    ``flags[I_B_CHANGED]`` tells whether ``b`` differs from the previous step's."""
    n = lam.shape[0]
    if not valid_inertia(lam, fs[F_SYM_RTOL]):
        return BAD_LAMBDA
    for i in range(n):
        if not (b[i] > 0.0 and b[i] < math.inf):
            return BAD_B
    flags[I_B_CHANGED] = 0
    for i in range(n):
        if b[i] != b_prev[i]:
            flags[I_B_CHANGED] = 1
    s = scaled_target(
        lam,
        b,
        K_base,
        fs[F_ZETA],
        beta,
        flags[I_LINEAR] == 1,
        t_exact,
        c_exact,
        t_ab,
        c_ab,
        bounds,
        d_int,
        flags[I_HAS_DINT] == 1,
        fs[F_FLOOR],
        fs[F_RTOL],
        form,
        K_t,
        D_t,
        peak,
    )
    if s == 0.0:
        return NEED_FULL
    fs[F_SCALE] = s
    fs[F_W_MAX] = s * form[0][n - 1]
    flags[I_SINCE] += 1
    flags[I_FULL] = 0
    flags[I_LIMITED_BEFORE] = flags[I_LIMITED]
    flags[I_LIMITED] = 0
    flags[I_UNMET] = 0
    K_out[:, :] = K_t
    D_out[:, :] = D_t
    if flags[I_HAVE_OUT] == 1:
        floor = np.empty((n, n))
        if not stiffness_floor(
            lam_prev, K_prev, D_prev, lam, fs[F_TS], fs[F_EPS], fs[F_MARGIN], floor
        ):
            flags[I_UNMET] = 1
        else:
            s_max = largest_ratio(K_t, floor)
            if s_max > 1.0:  # the target below the floor: scaled up to it
                K_out[:, :] = s_max * K_t
                D_out[:, :] = math.sqrt(s_max) * D_t
                fs[F_W_MAX] *= math.sqrt(s_max)
                flags[I_LIMITED] = 1
    flags[I_AT_TARGET] = 0  # the next target is the design's: the rate limit runs
    lam_prev[:, :] = lam
    b_prev[:] = b
    K_prev[:, :] = K_out
    D_prev[:, :] = D_out
    flags[I_HAVE_PREV] = 1
    flags[I_HAVE_OUT] = 1
    if flags[I_HAS_DINT] == 1:
        for i in range(n):
            D_out[i, i] -= d_int[i]
    return DONE
