"""Replay under a coupled schedule: the 12-state model, checked against scipy's integrator,
and a diagonal inertia replays exactly as the per-axis schedule does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from impplan_cli.api.plan import plan
from impplan_cli.api.replay import replay_log
from impplan_cli.api.simulate import simulate
from impplan_cli.core.coupled.matrices import closed_loop
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.errors import ConfigError
from impplan_cli.files.schedule_write import write_schedule
from tests.core.coupled.example import FREE, X0, XDOT0, B, base_inertia

QUIET = {
    "defaults": {"noise": {"enabled": False}, "touchdown": {"enabled": False}},
    "push": {
        "step_forces": [
            {"axis": "y", "start_s": 0.05, "duration_s": 0.3, "force": 170.0},
            {"axis": "yaw", "start_s": 0.1, "duration_s": 0.2, "force": 4.0},
        ],
        "obstacles": [],
    },
}


@pytest.fixture(scope="module")
def push(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("push") / "push.mcap"
    simulate("push", path, duration_s=1.5, overrides=QUIET)
    return path


@pytest.fixture(scope="module")
def coupled(tmp_path_factory: pytest.TempPathFactory) -> Path:
    s = plan(inertia_matrix=base_inertia(), b=B, limits=FREE, x0_max=X0, xdot0_max=XDOT0)
    return write_schedule(s.schedule, tmp_path_factory.mktemp("s") / "coupled.json")


def _integrate(
    lam: np.ndarray, K: np.ndarray, D: np.ndarray, u: np.ndarray, s0: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """The 12-state model with ``u`` held over each step, by scipy's integrator: (N, 6)."""
    A = closed_loop(lam, K, D)
    Bm = np.vstack([np.zeros((6, 6)), np.linalg.inv(lam)])
    z = np.concatenate([s0[:, 0], s0[:, 1]])
    out = [z[:6]]
    for n in range(len(u)):
        sol = solve_ivp(
            lambda _t, y, f=Bm @ u[n]: A @ y + f, (t[n], t[n + 1]), z, rtol=1e-11, atol=1e-13
        )
        z = sol.y[:, -1]
        out.append(z[:6])
    return np.array(out)


def test_coupled_replay_is_the_12_state_model(push: Path, coupled: Path) -> None:
    result = replay_log(push, coupled, reconstruction="zoh")
    assert result.inputs["coupled"] is True
    # the logged gains under the full inertia nearly give the log back (its simulator is the
    # per-axis plant, with intrinsic damping this replay is not told about)
    moving = np.ptp(result.data.x, axis=0) > 1e-9
    assert np.all(result.reconstruction_fit[moving] > 99.5)
    from impplan_cli.files.schedule_read import read_schedule

    s = read_schedule(coupled)
    lam, K, D = (s.matrix(name)[0] for name in ("Lambda", "K", "D"))
    n = 120  # the first 0.3 s by the integrator
    s0 = np.stack([result.data.x[0], result.data.xdot[0]], axis=-1)
    ref = _integrate(lam, K, D, result.u[: n - 1], s0, result.t[:n])
    scale = np.abs(ref).max(axis=0)
    err = np.abs(result.schedule_run.x[:n] - ref).max(axis=0)
    assert np.all(err <= 1e-7 * scale + 1e-12), err / scale
    assert np.array_equal(result.schedule_run.d[0], np.diagonal(D))
    # and the coupling matters: the per-axis model on the diagonals answers otherwise
    import dataclasses

    per_axis = replay_log(push, dataclasses.replace(s, matrices=None), reconstruction="zoh")
    apart = np.abs(per_axis.schedule_run.x - result.schedule_run.x).max(axis=0)
    assert np.any(apart > 0.05 * np.abs(result.schedule_run.x).max(axis=0)), apart


def test_diagonal_inertia_replays_as_per_axis(push: Path) -> None:
    base = replay_log(push, _per_axis(np.ones(6)), reconstruction="zoh")
    m = np.asarray(base.m[0])
    assert np.all(base.m == m)  # a constant inertia in this log
    axis = _per_axis(m)
    diag = _with_matrices(axis)
    for reconstruction in ("zoh", "savgol"):
        a = replay_log(push, axis, reconstruction=reconstruction)
        c = replay_log(push, diag, reconstruction=reconstruction)
        np.testing.assert_allclose(c.u, a.u, rtol=1e-9, atol=1e-9 * np.abs(a.u).max())
        for run in ("logged", "schedule_run"):
            xa, xc = getattr(a, run).x, getattr(c, run).x
            np.testing.assert_allclose(xc, xa, rtol=1e-9, atol=1e-9 * np.abs(xa).max())
        assert [v.verdict for v in c.axis_verdicts] == [v.verdict for v in a.axis_verdicts]
        np.testing.assert_allclose(
            c.schedule_run.figures.peak_force, a.schedule_run.figures.peak_force, rtol=1e-9
        )


def test_contacts_are_refused(push: Path, coupled: Path) -> None:
    from impplan_cli.api.replay import parse_contact

    with pytest.raises(ConfigError, match="contacts are replayed per axis"):
        replay_log(push, coupled, contacts=[parse_contact("z,-0.02,20000")])


def _per_axis(m: np.ndarray) -> Schedule:
    d = np.array([230.0, 230.0, 230.0, 19.0, 36.0, 38.0])
    k = np.array([440.0, 440.0, 440.0, 200.0, 200.0, 200.0])
    b = np.full(6, 0.5)
    return Schedule(ts=0.0025, t=np.zeros(1), m=m[None], b=b[None], d=d[None], k=k[None])


def _with_matrices(s: Schedule) -> Schedule:
    import dataclasses

    mats = {"K": np.diag(s.k[0])[None], "D": np.diag(s.d[0])[None], "Lambda": np.diag(s.m[0])[None]}
    return dataclasses.replace(s, matrices=mats)
