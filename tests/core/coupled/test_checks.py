"""Bad matrices and vectors are refused with one-line ConfigErrors that say what is wrong."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from impplan_cli.core.coupled.design import design_gains
from impplan_cli.core.coupled.online import CoupledPlanner
from impplan_cli.core.coupled.peaks.worst_case import worst_case
from impplan_cli.core.coupled.replay_step import reconstruct, simulate
from impplan_cli.core.coupled.series import plan_series
from impplan_cli.errors import ConfigError
from tests.core.coupled.example import FREE, X0, XDOT0, B, base_inertia

GOOD = base_inertia()


def _asymmetric() -> np.ndarray:
    bad = GOOD.copy()
    bad[0, 5] += 0.5
    return np.asarray(bad)


def _indefinite() -> np.ndarray:
    bad = GOOD.copy()
    bad[3, 3] = -1.0
    return np.asarray(bad)


def _nan() -> np.ndarray:
    bad = GOOD.copy()
    bad[2, 4] = bad[4, 2] = np.nan
    return np.asarray(bad)


BAD = [
    pytest.param(_asymmetric(), r"Lambda is not symmetric \(.*\[x, yaw\]", id="asymmetric"),
    pytest.param(
        _indefinite(), r"Lambda is not positive definite \(smallest eigenvalue -", id="indefinite"
    ),
    pytest.param(_nan(), r"Lambda must be finite \(nan at \[z, pitch\]", id="nan"),
    pytest.param(GOOD[:5, :5], r"Lambda must be 6x6.*\(shape \(5, 5\)\)", id="shape"),
]


def _entry_points() -> dict[str, Callable[[np.ndarray], object]]:
    K, D = np.diag([300.0] * 3 + [20.0] * 3), np.diag([150.0] * 3 + [8.0] * 3)
    planner = CoupledPlanner(x0_max=X0, xdot0_max=XDOT0, ts=0.0025, limits=FREE)
    return {
        "design": lambda lam: design_gains(lam, B, x0_max=X0, xdot0_max=XDOT0, limits=FREE),
        "worst_case": lambda lam: worst_case(lam, K, D, X0, XDOT0),
        "simulate": lambda lam: simulate(lam, K, D, np.zeros((3, 6)), np.zeros(12), 0.0025),
        "reconstruct": lambda lam: reconstruct(
            np.zeros((3, 6)), np.zeros((3, 6)), lam, K, D, 0.0025
        ),
        "step": lambda lam: planner.step(lam, B),
    }


@pytest.mark.parametrize("entry", list(_entry_points()))
@pytest.mark.parametrize(("lam", "message"), BAD)
def test_bad_inertia_is_refused(entry: str, lam: np.ndarray, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as err:
        _entry_points()[entry](lam)
    assert "\n" not in str(err.value)


def test_a_bad_sample_of_a_series_is_named() -> None:
    lam = np.stack([GOOD] * 5)
    lam[3] = _asymmetric()
    with pytest.raises(ConfigError, match=r"Lambda is not symmetric \(.* at sample 3"):
        plan_series(lam, B, x0_max=X0, xdot0_max=XDOT0, ts=0.0025, limits=FREE)
    K = np.stack([np.diag([300.0] * 3 + [20.0] * 3)] * 5)
    K[2, 1, 1] = -5.0
    with pytest.raises(ConfigError, match=r"K is not positive definite \(.*at sample 2"):
        simulate(GOOD, K, np.eye(6), np.zeros((5, 6)), np.zeros(12), 0.0025)
    with pytest.raises(ConfigError, match=r"D must be 6x6 or 5 x 6 x 6"):
        simulate(GOOD, K[0], np.eye(5), np.zeros((5, 6)), np.zeros(12), 0.0025)


def test_bad_vectors_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"b must be > 0 on roll"):
        design_gains(GOOD, [0.04, 0.04, 0.04, -0.1, 0.1, 0.1], x0_max=X0, xdot0_max=XDOT0)
    with pytest.raises(ConfigError, match=r"x0_max needs 6 values"):
        worst_case(GOOD, np.eye(6), np.eye(6), [0.1, 0.1], XDOT0)
    with pytest.raises(ConfigError, match=r"per-axis plan gives no finite gain on x"):
        design_gains(
            GOOD, [0.01, 0.04, 0.04, 0.1, 0.1, 0.1], x0_max=X0, xdot0_max=XDOT0, limits=FREE
        )
