"""``walk-coupled``'s model against oracles built independently: the inertia from the
parallel-axis theorem and the momentum of a rigid body, the error from an ODE solver, and
the per-axis plant where nothing couples."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from impplan_cli.core.simulation.coupled_walk import coupled_errors, inertia_series
from impplan_cli.core.simulation.disturbances import pulse
from impplan_cli.core.simulation.plant import Plant, StepSeries, simulate_errors
from impplan_cli.core.simulation.registry import build
from impplan_cli.files.scenario_config import scenario_config

MASS = 30.0
I_COM = np.diag([0.325, 1.0, 1.125])


def config(**section: Any) -> dict[str, Any]:
    over: dict[str, Any] = {"defaults": {"noise": {"enabled": False}}, "walk-coupled": section}
    return scenario_config("walk-coupled", overrides=over, duration_s=1.0)


def parallel_axis(mass: float, i_com: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Lambda of a rigid body seen from a point ``c`` away from its centre of mass, by hand:
    the momentum ``p = m (v + w x c)`` gives the translational rows, the angular momentum
    about the point ``h = c x p + I_c w`` the rotational ones; the rotational block is the
    parallel-axis theorem ``I_c + m (|c|^2 I - c c^T)``."""
    lam = np.zeros((6, 6))
    lam[:3, :3] = mass * np.eye(3)
    for j in range(3):  # column j: the momentum of a unit angular velocity about axis j
        w = np.eye(3)[j]
        lam[:3, 3 + j] = mass * np.cross(w, c)
        lam[3:, 3 + j] = np.cross(c, mass * np.cross(w, c)) + i_com @ w
    lam[3:, :3] = lam[:3, 3:].T
    np.testing.assert_allclose(
        lam[3:, 3:], i_com + mass * (c @ c * np.eye(3) - np.outer(c, c)), rtol=1e-14
    )
    return lam


def test_the_inertia_is_the_rigid_body_one_and_couples_the_axes() -> None:
    cfg = config()
    n, ts = 401, 0.0025
    series = inertia_series(cfg, n, ts)
    c0 = np.array(cfg["body"]["com_offset_m"])
    lam0 = series.at(0).reshape(6, 6)
    np.testing.assert_allclose(lam0, parallel_axis(MASS, I_COM, c0), rtol=1e-13, atol=1e-15)
    assert np.abs(lam0[:3, 3:]).max() > 1.0  # kg m: translation and rotation couple
    assert np.all(np.linalg.eigvalsh(lam0) > 0)
    cfg = config(com_shift={"start_s": 0.2, "duration_s": 0.5})
    series = inertia_series(cfg, n, ts)
    c1 = np.array(cfg["com_shift"]["offset_m"])
    np.testing.assert_allclose(series.at(n - 1).reshape(6, 6), parallel_axis(MASS, I_COM, c1))
    mid = series.at(180).reshape(6, 6)  # halfway through the shift (sample 80 + 200/2)
    np.testing.assert_allclose(mid, parallel_axis(MASS, I_COM, 0.5 * (c0 + c1)), rtol=1e-12)


def test_the_error_follows_the_coupled_ode() -> None:
    ts, n = 0.0025, 161
    c = np.array([0.03, -0.02, -0.05])
    lam = parallel_axis(MASS, I_COM, c)
    k = np.array([500.0, 400.0, 600.0, 40.0, 60.0, 50.0])
    d = np.array([60.0, 50.0, 70.0, 3.0, 5.0, 4.0])
    force = np.array([20.0, -15.0, 10.0, 2.0, -1.5, 1.0])
    plant = Plant(
        m=StepSeries.constant(lam.ravel()),
        gains=StepSeries.constant(np.r_[k, d]),
        d_intrinsic=np.zeros(6),
        forcing=pulse(10, 40, force),
    )
    x0 = np.stack([np.full(6, 0.01), np.zeros(6)], axis=1)
    got = coupled_errors(plant, n, ts, x0=x0)
    inv = np.linalg.inv(lam)

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        f = force if 10 * ts <= t < 50 * ts else np.zeros(6)
        return np.r_[z[6:], inv @ (-f - d * z[6:] - k * z[:6])]

    t = ts * np.arange(n)
    for span in ((0, 10), (10, 50), (50, n - 1)):  # the pulse's edges on step boundaries
        a, b = span
        z0 = np.r_[got.x[a], got.xdot[a]] if a else np.r_[x0[:, 0], x0[:, 1]]
        sol = solve_ivp(
            rhs, (t[a], t[b]), z0, t_eval=t[a : b + 1], rtol=1e-11, atol=1e-13, method="DOP853"
        )
        np.testing.assert_allclose(sol.y[:6].T, got.x[a : b + 1], atol=1e-9)
        np.testing.assert_allclose(sol.y[6:].T, got.xdot[a : b + 1], atol=1e-8)
    assert np.abs(got.x[:, 3:]).max() > 0.01  # the rotations moved


def test_an_impulse_changes_the_velocity_by_lambda_inverse_times_it() -> None:
    from impplan_cli.core.simulation.disturbances import Forcing

    lam = parallel_axis(MASS, I_COM, np.array([0.02, 0.02, -0.04]))
    kick = np.array([3.0, 0.0, 0.0, 0.0, 0.2, 0.0])
    plant = Plant(
        m=StepSeries.constant(lam.ravel()),
        gains=StepSeries.constant(np.full(12, 1e-9)),  # next to no spring or damping
        d_intrinsic=np.zeros(6),
        forcing=Forcing(kick_index=np.array([5]), kick=kick[None]),
    )
    got = coupled_errors(plant, 20, 0.0025)
    jump = -np.linalg.solve(lam, kick)
    np.testing.assert_allclose(got.xdot[6], jump, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(got.xdot[:6], 0.0, atol=0)
    np.testing.assert_allclose(got.x[19], jump * 14 * 0.0025, rtol=1e-6, atol=1e-12)  # free flight


def test_no_offset_is_the_per_axis_plant() -> None:
    """With the centre of mass at the base frame Lambda is diagonal: the scenario's error is
    the per-axis model's on the same disturbances, to rounding."""
    cfg = config(body={"com_offset_m": [0.0, 0.0, 0.0]}, com_shift={"offset_m": [0.0, 0.0, 0.0]})
    data = build("walk-coupled", cfg)
    lam = data.inertia.at(0).reshape(6, 6)
    assert np.array_equal(lam, np.diag(np.diagonal(lam)))
    n, ts = data.n, data.ts
    from impplan_cli.core.simulation.scenarios import walk_rough

    per_axis_cfg = scenario_config(
        "walk-rough",
        duration_s=1.0,
        overrides={
            "defaults": {"noise": {"enabled": False}},
            "walk-rough": {
                "robot": {"m": np.diagonal(lam).tolist(), "d_intrinsic": [0.0] * 6},
                "walk": {"turn_every_s": 0.0},
            },
        },
    )
    axis = walk_rough(per_axis_cfg)
    assert axis.n == n
    np.testing.assert_allclose(data.errors.x, axis.errors.x, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(data.errors.xdot, axis.errors.xdot, rtol=1e-9, atol=1e-13)
    assert ts > 0
    plant = Plant(
        m=StepSeries.constant(np.diagonal(lam)),
        gains=axis.gains,
        d_intrinsic=np.zeros(6),
        forcing=pulse(3, 7, np.ones(6)),
    )
    per_axis = simulate_errors(plant, 50, ts)
    coupled = coupled_errors(
        Plant(
            m=StepSeries.constant(lam.ravel()),
            gains=axis.gains,
            d_intrinsic=np.zeros(6),
            forcing=pulse(3, 7, np.ones(6)),
        ),
        50,
        ts,
    )
    np.testing.assert_allclose(coupled.x, per_axis.x, rtol=1e-9, atol=1e-15)
