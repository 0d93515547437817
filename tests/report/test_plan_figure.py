"""The plan figure: decimation keeps the envelope, and the figure is written."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from impplan_cli.api.plan import plan
from impplan_cli.report.plan_figure import envelope, plot_plan

X0 = [0.0218, 0.0160, 0.0057, 0.0192, 0.0097, 0.0301]
XDOT0 = [0.1729, 0.1240, 0.0635, 0.4331, 0.2396, 0.1633]


def test_envelope_keeps_extremes() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(100_003) * 0.0025
    y = rng.normal(size=t.size)
    y[54_321] = 40.0  # a one-sample spike survives
    td, yd = envelope(t, y, 2000)
    assert len(td) <= 2100
    assert yd.max() == 40.0
    assert yd.min() == y.min()
    assert np.all(np.diff(td) >= 0)
    short_t, short_y = envelope(t[:10], y[:10])
    assert len(short_t) == 10
    assert np.array_equal(short_y, y[:10])


def test_plot_is_written(tmp_path: Path) -> None:
    bounds = tmp_path / "bounds.yaml"
    bounds.write_text(
        "- {t: 0, b: [0.06, 0.055, 0.05, 0.5236, 0.5236, 0.5236]}\n"
        "- {t: 1, b: [0.02, 0.04, 0.04, 0.01, 0.01, 0.01]}\n"
    )
    result = plan(
        x0_max=X0,
        xdot0_max=XDOT0,
        inertia=[30, 30, 30, 1.2, 2.5, 2.8],
        bounds=bounds,
        duration=2.0,
        identified=None,
    )
    assert not result.feasible
    path = plot_plan(result, tmp_path / "plan.svg", force=False)
    text = path.read_text()
    assert "<svg" in text


def test_envelope_leaves_gaps_out() -> None:
    """Samples inside a gap are never a bucket's extreme, and a bucket wholly in a gap is a
    break (NaN); the valid extremes survive."""
    from impplan_cli.report.figure import envelope as shared

    rng = np.random.default_rng(1)
    t = np.arange(100_000) * 0.0025
    y = rng.normal(size=t.size)
    valid = np.ones(t.size, dtype=bool)
    valid[40_000:60_000] = False
    y[50_000] = 99.0  # inside the gap: must not show
    y[70_123] = 12.0  # a valid spike: must show
    td, yd = shared(t, y, 2000, valid=valid)
    assert np.nanmax(yd) == 12.0
    assert np.nanmin(yd) == y[valid].min()
    inside = (td > t[40_100]) & (td < t[59_900])
    assert np.isnan(yd[inside]).all()
    assert len(td) <= 2100
    _, short_y = shared(t[:10], y[:10], valid=np.array([True] * 9 + [False]))
    assert np.isnan(short_y[-1])
    assert np.array_equal(short_y[:9], y[:9])


def test_the_damping_panel_draws_what_the_limits_bound() -> None:
    """With intrinsic damping the solid line is d_total (inside the l_d..u_d band) and the
    controller's d is dashed; without, the solid line is d."""
    from impplan_cli.report.plan_figure import plan_figure

    args = {"x0_max": X0, "xdot0_max": XDOT0, "inertia": [30, 30, 30, 1.2, 2.5, 2.8]}
    args["b"] = [0.04, 0.04, 0.04, 0.5236, 0.5236, 0.5236]
    with_int = plan(**args, d_intrinsic=[60.0, 60.0, 60.0, 0.0, 0.0, 0.0])
    s = with_int.schedule
    assert s.d_total is not None
    fig = plan_figure(with_int)
    ax = fig.axes[2]  # row 1 (damping), translational: the axes are row-major, two columns
    assert ax.get_ylabel().startswith("d_total, d ")
    solid = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    assert np.allclose(solid[0].get_ydata(), s.d_total[0, 0])  # x first
    assert np.allclose(dashed[0].get_ydata(), s.d[0, 0])
    assert s.d_total[0, 0] == s.d[0, 0] + 60.0
    assert "solid d_total (what the limits bound)" in fig.texts[0].get_text()
    without = plan_figure(plan(**args))
    solid = [ln for ln in without.axes[2].get_lines() if ln.get_linestyle() == "-"]
    assert np.allclose(solid[0].get_ydata(), plan(**args).schedule.d[0, 0])
    assert "d_total" not in without.texts[0].get_text()
