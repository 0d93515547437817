"""``plan --inertia-log`` with a matrix inertia signal (a profile's ``layout: full`` or
``upper``): Lambda(t) from the log, planned as the coupled series."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.plan import LogOptions, PlanResult, plan
from impplan_cli.errors import SignalError
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.writers import LogWriter
from tests.core.coupled.example import FREE, OFFSET, X0, XDOT0, B, base_inertia

T0 = 1_700_000_000_000_000_000
TIMES = (0.0, 0.01, 0.02)
LAMS = [base_inertia(offset=OFFSET * (1.0 + 0.05 * i)) for i in range(3)]


def _log(path: Path, rows: list[np.ndarray]) -> Path:
    with LogWriter(path, LogFormat.MCAP) as log:
        topic = log.add_topic("/robot/inertia_matrix", "std_msgs/msg/Float64MultiArray")
        for t, row in zip(TIMES, rows, strict=True):
            log.write(topic, T0 + round(t * 1e9), log.float64_array(np.asarray(row, float)))
    return path


def _profile(path: Path, layout: str) -> Path:
    path.write_text(f"inertia: {{topic: /robot/inertia_matrix, layout: {layout}}}\n")
    return path


def _plan(log: Path, profile: Path) -> PlanResult:
    return plan(
        inertia_log=log,
        b=B,
        limits=FREE,
        x0_max=X0,
        xdot0_max=XDOT0,
        log_options=LogOptions(profile=profile),
    )


def test_full_and_upper_layouts_plan_lambda_of_t(tmp_path: Path) -> None:
    rows, cols = np.triu_indices(6)
    full = _log(tmp_path / "full.mcap", [lam.ravel() for lam in LAMS])
    upper = _log(tmp_path / "upper.mcap", [lam[rows, cols] for lam in LAMS])
    a = _plan(full, _profile(tmp_path / "f.yaml", "full")).schedule
    b = _plan(upper, _profile(tmp_path / "u.yaml", "upper")).schedule
    assert a.matrices is not None
    assert len(a) == 9
    lam = a.matrix("Lambda")
    np.testing.assert_allclose(lam[0], LAMS[0], rtol=1e-14)
    np.testing.assert_allclose(lam[4], LAMS[1], rtol=1e-12)
    np.testing.assert_allclose(lam[2], 0.5 * (LAMS[0] + LAMS[1]), rtol=1e-12)
    np.testing.assert_allclose(a.m, np.diagonal(lam, axis1=1, axis2=2), rtol=0)
    for name in ("K", "D", "Lambda"):
        np.testing.assert_allclose(b.matrix(name), a.matrix(name), rtol=1e-12)
    np.testing.assert_allclose(a.peak[a.limit == 0], a.b[a.limit == 0], rtol=1e-8)
    assert a.inputs["inertia"]["source"]["layout"] == "full"


def test_wrong_width_and_bad_matrix_are_named(tmp_path: Path) -> None:
    short = _log(tmp_path / "short.mcap", [lam.ravel()[:30] for lam in LAMS])
    with pytest.raises(SignalError, match="36 values per message"):
        _plan(short, _profile(tmp_path / "f.yaml", "full"))
    bad = [lam.ravel() for lam in LAMS]
    bad[1] = (LAMS[1] - 50 * np.eye(6)).ravel()
    log = _log(tmp_path / "bad.mcap", bad)
    with pytest.raises(SignalError, match="not positive definite") as err:
        _plan(log, _profile(tmp_path / "g.yaml", "full"))
    assert "at message 2" in err.value.message


def test_unknown_layout_is_refused() -> None:
    from impplan_cli.errors import ConfigError
    from impplan_cli.signals.profile import parse_profile

    with pytest.raises(ConfigError, match=r"inertia\.layout must be diagonal, full or upper"):
        parse_profile({"inertia": {"topic": "/i", "layout": "lower"}})
    with pytest.raises(ConfigError, match="unknown key in profile entry gains"):
        parse_profile({"gains": {"topic": "/g", "layout": "full"}})


def test_matrix_log_plans_the_total_damping_with_intrinsic_damping(tmp_path: Path) -> None:
    """The series over Lambda(t) with intrinsic damping: the schedule's D is the controller's,
    the total less diag(d_intrinsic), positive definite at every sample."""
    from impplan_cli.errors import ConfigError

    log = _log(tmp_path / "full.mcap", [lam.ravel() for lam in LAMS])
    profile = LogOptions(profile=_profile(tmp_path / "f.yaml", "full"))
    common = {"inertia_log": log, "b": B, "limits": FREE, "x0_max": X0, "xdot0_max": XDOT0}
    bare = plan(log_options=profile, **common).schedule
    d_int = 0.5 * bare.d.min(axis=0)  # well below the total: the floor does not bind
    s = plan(d_intrinsic=d_int, log_options=profile, **common).schedule
    assert s.d_total is not None
    assert s.d_intrinsic is not None
    D = s.matrix("D")
    np.testing.assert_allclose(D + np.diag(d_int), bare.matrix("D"), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(s.d_total, bare.d, rtol=1e-9)
    np.testing.assert_allclose(s.d, bare.d - d_int, rtol=1e-9)
    assert np.all(np.linalg.eigvalsh(D)[:, 0] > 0)
    with pytest.raises(ConfigError, match="takes no --mdot"):
        plan(mdot=[1.0] * 6, log_options=profile, **common)
