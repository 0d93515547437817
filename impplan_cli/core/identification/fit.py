"""Least-squares identification of an axis's intrinsic mass and damping from free responses.

:func:`identify_axis` fits one ``m`` and one ``d_intrinsic`` to all trials of an axis
(trials of different k, each a free response of ``m x'' + d_intrinsic x' + k x = 0``)
with both estimators (:mod:`impplan_cli.core.identification.estimators`,
:mod:`impplan_cli.core.identification.output_error`), and cross-validates them
by leaving out one stiffness value at a time (docs/identify.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.identification.estimators import (
    CrossValidation,
    Estimate,
    FreeResponse,
    Implied,
    TrialData,
    TrialSet,
    fit_linear,
    fit_percent,
)
from impplan_cli.core.identification.output_error import fit_output_error, predict
from impplan_cli.errors import InputError

__all__ = [
    "K_RTOL",
    "AxisIdentification",
    "CrossValidation",
    "Estimate",
    "FreeResponse",
    "Implied",
    "TrialData",
    "check_identifiable",
    "distinct_k",
    "fit_linear",
    "fit_output_error",
    "fit_percent",
    "identify_axis",
    "predict",
    "same_k",
]

FloatArray = NDArray[np.float64]

K_RTOL = 1e-6
"""Stiffness values closer than this (relative) count as the same k."""


@dataclass(frozen=True, eq=False)
class AxisIdentification:
    """Both estimates of one axis, on the trials they come from.

    Attributes:
        trials: The accepted trials, in the order of the per-trial arrays.
        linear: The integrated-ODE linear least-squares estimate.
        output_error: The output-error refinement (the recommended estimate).
        k_values: The distinct stiffness values, ascending.
    """

    trials: tuple[FreeResponse, ...]
    linear: Estimate
    output_error: Estimate
    k_values: tuple[float, ...]


def distinct_k(trials: Sequence[FreeResponse]) -> tuple[float, ...]:
    """The distinct stiffness values of ``trials`` (within :data:`K_RTOL`), ascending."""
    values: list[float] = []
    for k in sorted(float(tr.k) for tr in trials):
        if not values or abs(k - values[-1]) > K_RTOL * max(abs(k), 1.0):
            values.append(k)
    return tuple(values)


def same_k(a: float, b: float) -> bool:
    """Whether two stiffness values count as the same (within :data:`K_RTOL`)."""
    return abs(a - b) <= K_RTOL * max(abs(a), abs(b), 1.0)


def check_identifiable(trials: Sequence[FreeResponse], *, mass: float | None, axis: str) -> None:
    """Raise :class:`InputError` when m and d_intrinsic cannot both be fitted from ``trials``."""
    if not trials:
        raise InputError(f"no accepted trials on axis {axis}")
    ks = distinct_k(trials)
    if mass is None and len(ks) < 2:
        raise InputError(
            f"m and d_intrinsic are not separately identifiable on axis {axis} from a single "
            "stiffness value",
            value=f"k = {ks[0]:g}",
            hint="record trials with at least two different k, or fix the mass with --mass",
        )
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise InputError("the fixed mass must be positive", value=mass)


def identify_axis(
    trials: Sequence[FreeResponse],
    *,
    mass: float | None = None,
    axis: str = "x",
    cross_validate: bool = True,
) -> AxisIdentification:
    """Fit one ``m`` and one ``d_intrinsic`` to all trials of an axis, both estimators.

    Args:
        trials: Free responses with known k (at least two distinct k unless ``mass``).
        mass: Fix the mass to this value, kg (kg m²), and fit ``d_intrinsic`` only.
        axis: The axis name, for messages.
        cross_validate: Also run the leave-one-stiffness-out cross-validation.

    Raises:
        InputError: No trials, a single stiffness value without ``mass``, a bad mass.
    """
    check_identifiable(trials, mass=mass, axis=axis)
    problem = TrialSet(trials)
    lin = fit_linear(trials, mass=mass, trial_set=problem)
    oe = fit_output_error(trials, start=lin, mass=mass, trial_set=problem)
    if cross_validate:
        lin, oe = _cross_validate(trials, lin, oe, mass=mass)
    return AxisIdentification(tuple(trials), lin, oe, distinct_k(trials))


def _cross_validate(
    trials: Sequence[FreeResponse], lin: Estimate, oe: Estimate, *, mass: float | None
) -> tuple[Estimate, Estimate]:
    """Both estimates with their leave-one-stiffness-out cross-validation attached."""
    ks = distinct_k(trials)
    needed = 1 if mass is not None else 2
    if len(ks) - 1 < needed:
        return lin, oe
    results: dict[str, list[tuple[float, float, float, float]]] = {"linear": [], "oe": []}
    held: dict[str, list[tuple[FloatArray, FloatArray]]] = {"linear": [], "oe": []}
    for k in ks:
        train = [tr for tr in trials if not same_k(tr.k, k)]
        test = [tr for tr in trials if same_k(tr.k, k)]
        problem = TrialSet(train)
        f_lin = fit_linear(train, mass=mass, window_mass=lin.m, trial_set=problem)
        # The estimate from every trial is a good start for the fold's refinement.
        f_oe = fit_output_error(train, start=oe, mass=mass, trial_set=problem)
        y = np.concatenate([np.asarray(tr.x, dtype=float) for tr in test])
        for key, est in (("linear", f_lin), ("oe", f_oe)):
            pred = np.concatenate(predict(test, m=est.m, d_intrinsic=est.d_intrinsic))
            held[key].append((y, pred))
            results[key].append((k, fit_percent(y, pred), est.m, est.d_intrinsic))
    out = []
    for key, est in (("linear", lin), ("oe", oe)):
        y_all = np.concatenate([y for y, _ in held[key]])
        p_all = np.concatenate([pr for _, pr in held[key]])
        cv = CrossValidation(fit_percent(y_all, p_all), tuple(results[key]))
        out.append(_with_cv(est, cv))
    return out[0], out[1]


def _with_cv(est: Estimate, cv: CrossValidation) -> Estimate:
    return replace(est, cv=cv)
