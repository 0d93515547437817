"""The closed-form derivatives of the design's conditions against central differences of
the followed worst cases: coupled and diagonal inertias, both constraints, coinciding and
nearly coinciding modal frequencies, and the design's own sensitivity at its result."""

from __future__ import annotations

import numpy as np
import pytest

from impplan_cli.core.coupled.design import design_gains
from impplan_cli.core.coupled.design_kernels import measure_into
from impplan_cli.core.coupled.jacobian_kernels import jacobian_into
from impplan_cli.core.coupled.modal_kernels import mode_functions
from impplan_cli.core.planning.peaks import Constraint
from tests.core.coupled.example import FREE, X0, XDOT0, B, base_inertia

BETA = np.concatenate([X0, XDOT0])
_H = 1e-5


def _form() -> tuple[np.ndarray, ...]:
    return np.empty(6), np.empty((6, 6)), np.empty((6, 6)), np.empty((6, 6, 6)), np.empty((6, 6))


def _measured(
    lam: np.ndarray, v: np.ndarray, zeta: float, linear: bool, t: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, tuple[np.ndarray, ...], np.ndarray]:
    """The followed measure at ``v`` from the maxima ``t``: (measure, form, maxima)."""
    form, out, t_new = _form(), np.empty(6), np.empty_like(t)
    measure_into(lam, v, zeta, BETA, linear, t, c, form, out, t_new)
    return out, form, t_new


def _signs_at(form: tuple[np.ndarray, ...], t: np.ndarray, zeta: float, c: np.ndarray) -> None:
    """The sign patterns ``c`` (P, 6, 12) made those of the responses at the followed times
    (where the global search leaves them; a stale pattern makes the followed time a
    stationary point of another function than the worst case)."""
    w, C = form[0], form[3]
    for p in range(t.shape[0]):
        for i in range(6):
            if np.isfinite(t[p, i]):
                f = np.array([mode_functions(t[p, i], w[j], zeta)[:2] for j in range(6)])
                row = np.concatenate([f[:, 0] @ C[i], f[:, 1] @ C[i]])
                c[p, i] = np.where(row < 0.0, -1.0, 1.0)


def _check(lam: np.ndarray, v: np.ndarray, zeta: float, constraint: Constraint) -> None:
    g = design_gains(
        lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE, constraint=constraint, zeta=zeta,
        compare=False,
    )  # fmt: skip
    linear = constraint == "linear"
    t, c = g.track[0].copy(), g.track[1].copy()
    for _ in range(3):  # the maxima followed to v
        measure, form, t = _measured(lam, v, zeta, linear, t, c)
        _signs_at(form, t, zeta, c)
    jm, jd = np.empty((6, 6)), np.empty((6, 6))
    jacobian_into(v, zeta, BETA, linear, t, form, measure, jm, jd)
    cm, cd = np.empty((6, 6)), np.empty((6, 6))
    for j in range(6):
        up, down = v.copy(), v.copy()
        up[j] += _H
        down[j] -= _H
        m_up, f_up, _ = _measured(lam, up, zeta, linear, t, c)
        m_down, f_down, _ = _measured(lam, down, zeta, linear, t, c)
        cm[:, j] = (np.log(m_up) - np.log(m_down)) / (2 * _H)
        cd[:, j] = (np.log(np.diag(f_up[4])) - np.log(np.diag(f_down[4]))) / (2 * _H)
    assert np.abs(jm).max() > 0.1  # the measure depends on the stiffnesses
    np.testing.assert_allclose(jm, cm, atol=1e-8)
    np.testing.assert_allclose(jd, cd, atol=1e-8)


@pytest.mark.parametrize("constraint", ["exact", "linear"])
@pytest.mark.parametrize("zeta", [1.0, 0.7, 1.3])
def test_coupled_derivatives_match_central_differences(constraint: Constraint, zeta: float) -> None:
    rng = np.random.default_rng(3)
    for scale in (1.0, 2.0):
        lam = base_inertia(scale)
        g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)
        v = np.log(np.diagonal(g.K)) + 0.05 * rng.normal(size=6)
        _check(lam, v, zeta, constraint)


@pytest.mark.parametrize("gap", [0.0, 1e-9, 1e-4])
def test_coinciding_modal_frequencies(gap: float) -> None:
    """A diagonal inertia whose first two axes have the same (or nearly the same) k / m:
    the divided differences meet the derivative there."""
    m = np.array([30.0, 30.0, 29.0, 1.2, 2.5, 2.8])
    lam = np.diag(m)
    k = np.array([1500.0, 1500.0 * (1.0 + gap), 2000.0, 60.0, 50.0, 40.0])
    _check(lam, np.log(k), 1.0, "exact")
    # and coupled, with two modes brought together by the stiffness
    _check(base_inertia(), np.log(k * np.array([1.0, 1.0, 1.0, 0.5, 1.0, 1.0])), 1.0, "exact")


def test_design_sensitivity_is_the_derivative_at_its_result() -> None:
    lam = base_inertia()
    g = design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE, compare=False)
    v = np.log(np.diagonal(g.K))
    t, c = g.track[0].copy(), g.track[1].copy()
    measure, form, t = _measured(lam, v, 1.0, False, t, c)
    jm, jd = np.empty((6, 6)), np.empty((6, 6))
    jacobian_into(v, 1.0, BETA, False, t, form, measure, jm, jd)
    np.testing.assert_allclose(g.sensitivity[0], jm, atol=1e-10)
    np.testing.assert_allclose(g.sensitivity[1], jd, atol=1e-10)
    assert np.all(np.diagonal(jm) < 0.0)  # a stiffer axis has a smaller worst case
