"""``replay_log`` on simulated logs: validity, agreement with the simulator, checks, bad input."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from impplan_cli.api.replay import (
    FIT_WARN_PERCENT,
    Contact,
    parse_contact,
    parse_gains,
    replay_log,
)
from impplan_cli.api.simulate import simulate
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.errors import ConfigError, SignalError
from impplan_cli.files.schedule_write import write_schedule
from impplan_cli.logs.formats import LogFormat
from impplan_cli.naming import AXES
from tests.logbuilder import trajectory, write_walk_log

D_INTRINSIC = [50.4885, 64.4859, 75.6533, 0.0, 0.0, 0.0]
QUIET = {"defaults": {"noise": {"enabled": False}, "touchdown": {"enabled": False}}}
M = np.array([30.0, 30.0, 30.0, 0.6, 1.6, 1.8])


def constant_schedule(
    b: float | list[float] = 0.04, *, d: float = 230.0, k: float = 440.0
) -> Schedule:
    bb = np.broadcast_to(np.asarray(b, np.float64), (6,)).copy()
    dd = np.array([d, d, d, 19.0, 36.0, 38.0])
    kk = np.array([k, k, k, 200.0, 200.0, 200.0])
    return Schedule(ts=0.0025, t=np.zeros(1), m=M[None], b=bb[None], d=dd[None], k=kk[None])


@pytest.fixture(scope="module")
def push_quiet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("push") / "push.mcap"
    simulate("push", path, duration_s=20.0, overrides=QUIET)
    return path


@pytest.fixture(scope="module")
def push_noisy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("pushn") / "push.mcap"
    simulate("push", path, duration_s=20.0)
    return path


def test_logged_gains_reproduce_the_noise_free_log(push_quiet: Path) -> None:
    sched = constant_schedule(0.5)
    exact = replay_log(push_quiet, sched, reconstruction="zoh", d_intrinsic=D_INTRINSIC)
    moving = np.isfinite(exact.reconstruction_fit)
    # Only y (the step force) and z (the obstacle) move in this quiet log.
    np.testing.assert_array_equal(moving, [False, True, True, False, False, False])
    assert np.all(exact.reconstruction_fit[moving] >= 99.0), exact.reconstruction_fit
    smooth = replay_log(push_quiet, sched, d_intrinsic=D_INTRINSIC)
    assert np.all(smooth.reconstruction_fit[moving] >= 96.0), smooth.reconstruction_fit
    assert exact.to_json()["axes"]["x"]["reconstruction_fit_percent"] is None
    assert exact.warnings == []  # axes that do not move are not warned about


def test_noisy_log_with_the_exact_model_passes(push_noisy: Path) -> None:
    # Sensor noise (0.5 mm, 5 mm/s) bounds what any replay can reproduce; translations stay high.
    result = replay_log(push_noisy, constant_schedule(0.5), d_intrinsic=D_INTRINSIC)
    assert np.all(result.reconstruction_fit[:3] >= 90.0), result.reconstruction_fit
    # The small rotational errors are mostly noise: their fit is low, but the residual is the
    # noise the simulator added (0.5 mm, 1 mrad), so the replay is trusted there.
    low = [a for a, f in zip(AXES, result.reconstruction_fit, strict=True) if f < FIT_WARN_PERCENT]
    assert low
    sigma = np.array([5e-4] * 3 + [1e-3] * 3)
    np.testing.assert_allclose(result.validity.noise_rms, sigma, rtol=0.1)
    assert np.all(result.validity.noise_ratio < 2.0), result.validity.noise_ratio
    assert result.validity.trusted.all()
    assert result.verdict.verdict == "pass", result.verdict
    js = result.to_json()
    assert js["verdict"] == "pass"
    assert js["pass"] is True
    for axis in low:
        assert js["axes"][axis]["verdict"] == "pass"
        assert "the rest is noise" in js["axes"][axis]["reason"]
    assert result.warnings == js["warnings"] == []


def _drop(log: Path, out: Path, topic: str, t0_s: float, t1_s: float) -> Path:
    """``log`` rewritten with mcap's own Writer, without ``topic``'s messages in [t0, t1] s."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with log.open("rb") as f_in, out.open("wb") as f_out:
        reader = make_reader(f_in)
        writer = Writer(f_out)
        writer.start(profile="ros2", library="test")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        start = None
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            start = message.log_time if start is None else start
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic,
                    channel.message_encoding,
                    schemas.get(channel.schema_id, 0),
                    dict(channel.metadata),
                )
            t = (message.log_time - start) / 1e9
            if channel.topic == topic and t0_s <= t <= t1_s:
                continue
            writer.add_message(
                channels[channel.id], message.log_time, message.data, message.publish_time
            )
        writer.finish()
    return out


def test_a_force_the_replay_does_not_see_makes_it_inconclusive(
    push_noisy: Path, tmp_path: Path
) -> None:
    # The pose stream stops for 0.15 s during the walk and the push: the replay has no input
    # there, so after the gap it no longer follows the log. On x (the walking's forces) its
    # residual is far above the noise and the fit far below 80 %: the verdict would be the
    # model's, not the robot's.
    gapped = _drop(push_noisy, tmp_path / "gap.mcap", "/odom", 1.4, 1.55)
    result = replay_log(gapped, constant_schedule(0.5), d_intrinsic=D_INTRINSIC)
    assert result.data.gaps
    assert result.validity.noise_ratio[0] > 4 * result.validity.noise_ratio_max
    assert result.reconstruction_fit[0] < FIT_WARN_PERCENT
    assert not result.validity.trusted[0]
    verdict = result.axis_verdict(0)
    assert verdict.verdict == "inconclusive"
    assert "the replay does not reproduce the log" in verdict.reason
    assert result.verdict.verdict == "inconclusive"
    assert result.verdict.reason.startswith("the replay cannot vouch for x")
    assert result.to_json()["axes"]["x"]["verdict"] == "inconclusive"
    # y's push is large against what the gap takes from it: its fit still vouches for it.
    assert result.validity.trusted[1]
    # With a tight bound the axis fails: a broken bound is a failure whatever the model.
    tight = replay_log(gapped, constant_schedule(0.01), d_intrinsic=D_INTRINSIC)
    assert tight.axis_verdict(1).verdict == "fail"
    assert tight.axis_verdict(0).verdict in ("fail", "inconclusive")
    assert tight.verdict.verdict == "fail"


@pytest.mark.parametrize("name", ["walk-rough.bag", "walk-rough-ros2-sqlite3"])
def test_the_exact_model_with_noise_is_trusted_from_the_first_second(name: str) -> None:
    """On 4 s of walking simulated with the replay's own model, the residual is the noise on
    every axis: the fitted initial state leaves no start transient (the first samples' state
    was 0.027 m/s off in y, which rang for a second: 2.8 times the noise)."""
    log = Path(__file__).resolve().parents[2] / "sample_logs" / name
    result = replay_log(log, constant_schedule(0.5))
    assert np.all(result.validity.noise_ratio < 1.2), result.validity.noise_ratio
    assert np.all(result.validity.trusted)
    t, x, valid = result.t, result.data.x, result.data.valid
    first = (t - t[0] < 1.0) & valid
    residual = x - result.logged.states()[0]
    early = np.sqrt(np.mean(residual[first] ** 2, axis=0))
    assert np.all(early < 1.5 * result.validity.noise_rms), early / result.validity.noise_rms


def test_replay_low_under_high_matches_the_simulator_for_the_step_force(push_quiet: Path) -> None:
    # The push log runs the same step force (y, 170 N at 2 s) with low gains in its first half
    # and with high gains in its second half (from 10 s).
    result = replay_log(
        push_quiet,
        constant_schedule(0.5),
        compare=["high"],
        reconstruction="zoh",
        d_intrinsic=D_INTRINSIC,
    )
    t = result.t
    first = (t >= 0.0) & (t < 4.9)
    second = (t >= 10.0) & (t < 14.9)
    assert first.sum() == second.sum() > 1900
    predicted = result.compare[0].x[first, 1]
    simulated = result.data.x[second, 1]
    assert np.abs(simulated).max() > 0.05
    np.testing.assert_allclose(predicted, simulated, atol=1e-6)


def test_violations_are_real_crossings(push_quiet: Path) -> None:
    tight = replay_log(push_quiet, constant_schedule(0.01), d_intrinsic=D_INTRINSIC)
    run = tight.schedule_run
    crossings = (np.abs(run.x) > 0.01).sum(axis=0)
    np.testing.assert_array_equal(run.bounds.violations, crossings)
    assert crossings[1] > 0
    assert not tight.passed
    loose = replay_log(
        push_quiet, constant_schedule([0.5, 0.5, 0.5, 1.0, 1.0, 1.0]), d_intrinsic=D_INTRINSIC
    )
    assert loose.passed
    js = loose.to_json()
    assert js["pass"] is True
    assert set(js["axes"]["x"]) >= {
        "max_abs_error",
        "bound_min",
        "worst_margin",
        "violations",
        "stability_ok",
        "peak_force",
        "rms_force",
        "reconstruction_fit_percent",
    }
    json.dumps(js, allow_nan=False)


def test_softer_gains_give_smaller_contact_force(push_quiet: Path) -> None:
    result = replay_log(
        push_quiet, constant_schedule(0.5), compare=["low", "high"], d_intrinsic=D_INTRINSIC
    )
    low, high = result.compare
    peak = lambda run: np.max(np.abs(run.force[result.data.valid, 2]))  # noqa: E731
    assert peak(low) < peak(high)
    assert low.figures.peak_force[2] == peak(low)  # the one-pass figure is the series' peak


def test_unstable_schedule_and_limits_are_reported(push_quiet: Path) -> None:
    n = 8000
    d = np.tile([300.0, 300.0, 300.0, 30.0, 60.0, 60.0], (n, 1))
    d[4000:, 0] = 240.0  # an abrupt drop of the damping: eq. 24 is violated there
    k = d**2 / (4 * M)
    sched = Schedule(
        ts=0.0025, t=np.arange(n) * 0.0025, m=np.tile(M, (n, 1)), b=np.full((n, 6), 0.5), d=d, k=k
    )
    result = replay_log(push_quiet, sched, d_intrinsic=[0.0] * 6)
    assert not result.stability_ok[0]
    assert result.stability_ok[1:].all()
    assert not result.passed


def test_bad_inputs(tmp_path: Path, push_quiet: Path) -> None:
    short = Schedule(
        ts=0.0025,
        t=np.arange(10) * 0.0025,
        m=np.tile(M, (10, 1)),
        b=np.full((10, 6), 0.5),
        d=np.full((10, 6), 230.0),
        k=np.full((10, 6), 440.0),
    )
    with pytest.raises(ConfigError, match="does not cover the log"):
        replay_log(push_quiet, short)
    no_gains = write_walk_log(tmp_path / "w.mcap", trajectory(100), LogFormat.MCAP)
    with pytest.raises(SignalError, match="no gains signal"):
        replay_log(no_gains, constant_schedule())
    result = replay_log(no_gains, constant_schedule(), logged_gains="low")
    assert result.inputs["logged_gains"] == "low"
    with pytest.raises(ConfigError, match="12 finite numbers >= 0"):
        parse_gains("1,2,3")
    with pytest.raises(ConfigError, match="AXIS,POSITION,STIFFNESS"):
        parse_contact("q,1,2")
    assert parse_contact("z,-0.02,20000").position == -0.02


def test_a_schedule_a_latency_short_is_held(push_quiet: Path) -> None:
    """Header stamps a latency ahead of the receive times the schedule was planned on: the
    schedule's first and last gains are held there, and said so; beyond HOLD_S it is an error."""
    from impplan_cli.api.replay import HOLD_S

    whole = replay_log(push_quiet, constant_schedule())
    t0, t1 = float(whole.t[0]), float(whole.t[-1])

    def covering(start: float, end: float) -> Schedule:
        n = round((end - start) / 0.0025)
        one = constant_schedule()
        return Schedule(
            ts=0.0025,
            t=start + np.arange(n) * 0.0025,
            m=np.repeat(one.m, n, axis=0),
            b=np.repeat(one.b, n, axis=0),
            d=np.repeat(one.d, n, axis=0),
            k=np.repeat(one.k, n, axis=0),
        )

    short = replay_log(push_quiet, covering(t0 + 0.05, t1 - 0.1))
    held = short.inputs["schedule_held"]
    # Time-varying: holding the first and last rows is the replay of the schedule with those
    # rows written out over the held stretches.
    n_in = round((t1 - 0.1 - t0 - 0.05) / 0.0025)
    ramp = np.linspace(200.0, 300.0, n_in)
    varying = covering(t0 + 0.05, t1 - 0.1)
    varying = dataclasses.replace(
        varying, d=np.column_stack([ramp] * 3 + [varying.d[:, 3:][:, j] for j in range(3)])
    )
    varying = dataclasses.replace(varying, k=varying.d**2 / (4 * varying.m))
    n_before, n_after = 20, round(0.1 / 0.0025) + 1
    spread = np.r_[np.zeros(n_before, int), np.arange(n_in), np.full(n_after, n_in - 1)]
    written = dataclasses.replace(
        varying,
        t=np.r_[
            varying.t[0] - np.arange(n_before, 0, -1) * 0.0025,
            varying.t,
            varying.t[-1] + np.arange(1, n_after + 1) * 0.0025,
        ],
        m=varying.m[spread],
        b=varying.b[spread],
        d=varying.d[spread],
        k=varying.k[spread],
    )
    a, b = replay_log(push_quiet, varying), replay_log(push_quiet, written)
    assert "schedule_held" in a.inputs
    assert "schedule_held" not in b.inputs
    assert np.array_equal(a.schedule_run.max_abs_all, b.schedule_run.max_abs_all)
    assert not np.array_equal(a.schedule_run.max_abs_all, short.schedule_run.max_abs_all)
    assert held["before_s"] == pytest.approx(0.05, abs=1e-9)
    assert held["after_s"] == pytest.approx(0.1, abs=1e-9)
    (text,) = [w for w in short.warnings if w.startswith("the log runs 0.05 s before it and ")]
    assert "first or last gains are held" in text
    # the same constant gains: the same replay
    assert np.array_equal(short.schedule_run.max_abs_all, whole.schedule_run.max_abs_all)
    assert "schedule_held" not in whole.inputs
    with pytest.raises(ConfigError, match="does not cover the log"):
        replay_log(push_quiet, covering(t0 + HOLD_S + 0.01, t1))


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"reconstruction": "bogus"}, "reconstruction must be savgol or zoh"),
        ({"window": 4}, "odd and >= 5"),
        ({"compare": "lo"}, "12 finite numbers"),
        ({"logged_gains": "1,2"}, "12 finite numbers"),
        ({"d_intrinsic": [1.0, 2.0]}, "d_intrinsic must be six finite numbers"),
        ({"d_intrinsic": [1.0] * 5 + [float("nan")]}, "d_intrinsic must be six finite"),
        ({"d_intrinsic": [-1.0] * 6}, "d_intrinsic must be >= 0"),
        ({"contacts": ["z,-0.02,20000"]}, "contacts must be Contact objects"),
    ],
)
def test_bad_options_are_refused_before_the_log_is_read(
    tmp_path: Path, options: dict[str, Any], message: str
) -> None:
    missing = tmp_path / "not-read.mcap"  # reading it would be a LogError
    with pytest.raises(ConfigError, match=message):
        replay_log(missing, constant_schedule(), **options)


def test_contacts_are_checked() -> None:
    with pytest.raises(ConfigError, match="axis must be one of"):
        Contact("Z", -0.02, 2e4)
    with pytest.raises(ConfigError, match="finite non-zero position"):
        Contact("z", 0.0, 2e4)
    with pytest.raises(ConfigError, match="stiffness > 0"):
        Contact("z", -0.02, -1.0)
    with pytest.raises(ConfigError, match="must be numbers"):
        Contact("x", "a", 1)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="must be numbers"):
        Contact("z", "-0.02", "2e4")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="must be numbers"):
        Contact("x", True, 1e4)
    numpy_numbers = Contact("z", np.float32(-0.02), np.int64(20000))  # type: ignore[arg-type]
    assert type(numpy_numbers.position) is float
    assert type(numpy_numbers.stiffness) is float


def test_a_schedule_file_one_compare_string_and_array_damping(tmp_path: Path) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(100), LogFormat.MCAP)
    path = write_schedule(constant_schedule(), tmp_path / "s.json")
    d = np.array(D_INTRINSIC)
    from_file = replay_log(log, path, logged_gains="low", compare="high", d_intrinsic=d)
    in_memory = replay_log(
        log, constant_schedule(), logged_gains="low", compare=["high"], d_intrinsic=D_INTRINSIC
    )
    assert from_file.inputs["schedule"] == str(path)
    assert from_file.inputs["schedule_sha256"] is not None
    assert in_memory.inputs["schedule"] == "<schedule>"
    assert in_memory.inputs["schedule_sha256"] is None
    assert [r.name for r in from_file.compare] == ["high"]
    assert json.dumps(from_file.to_json()["axes"]) == json.dumps(in_memory.to_json()["axes"])
    with pytest.raises(ConfigError, match="must be a Schedule or a schedule file"):
        replay_log(log, {"d": 1})  # type: ignore[arg-type]


def test_a_bag_folder_is_hashed(tmp_path: Path) -> None:
    bag = write_walk_log(tmp_path / "bag", trajectory(100), LogFormat.ROS2_SQLITE3)
    first = replay_log(bag, constant_schedule(), logged_gains="low").inputs["log_sha256"]
    assert isinstance(first, str)
    assert len(first) == 64
    again = replay_log(bag, constant_schedule(), logged_gains="low").inputs["log_sha256"]
    assert again == first
    db = next(bag.glob("*.db3"))
    db.write_bytes(db.read_bytes() + b"\0")  # any change to a file of the bag shows
    assert replay_log(bag, constant_schedule(), logged_gains="low").inputs["log_sha256"] != first


@pytest.mark.parametrize("scenario", ["crawl", "bound-change"])
def test_planned_schedule_on_crawl_and_bound_change(tmp_path: Path, scenario: str) -> None:
    from impplan_cli.api.errors import compute_errors
    from impplan_cli.api.plan import plan

    log = tmp_path / f"{scenario}.mcap"
    simulate(scenario, log, duration_s=40.0)
    errors = compute_errors(log)
    # Feasible: bounds with room above x0_max; the plan covers the log's inertia and its events.
    roomy = np.maximum(4.0 * errors.x0_max, [0.06, 0.06, 0.06, 0.5, 0.5, 0.5])
    planned = plan(
        x0_max=errors.x0_max, xdot0_max=errors.xdot0_max, inertia_log=log, b=roomy, identified=None
    )
    assert planned.feasible
    result = replay_log(log, planned.schedule)
    assert result.schedule_run.bounds.violations.sum() == 0
    assert result.stability_ok.all()
    # Infeasibly tight on x: the violations reported are real crossings of b by the replay.
    tight = roomy.copy()
    tight[0] = 0.05 * errors.x0_max[0]
    planned = plan(x0_max=errors.x0_max, xdot0_max=errors.xdot0_max, inertia_log=log, b=tight)
    assert not planned.feasible
    result = replay_log(log, planned.schedule)
    run = result.schedule_run
    crossings = int((np.abs(run.x[:, 0]) > result.b[:, 0]).sum())
    assert run.bounds.violations[0] == crossings > 0


def test_contact_model_limits_the_replayed_penetration(push_quiet: Path) -> None:
    from impplan_cli.api.replay import Contact

    soft = constant_schedule(0.5, d=120.0, k=200.0)
    plain = replay_log(push_quiet, soft, d_intrinsic=D_INTRINSIC, reconstruction="zoh")
    surface = -0.01
    contact = Contact("z", surface, 20000.0)
    with_contact = replay_log(
        push_quiet, soft, d_intrinsic=D_INTRINSIC, reconstruction="zoh", contacts=[contact]
    )
    z_plain = plain.schedule_run.x[:, 2].min()
    z_contact = with_contact.schedule_run.x[:, 2].min()
    assert z_plain < surface  # without the contact the softer gains sink through the surface
    assert z_plain < z_contact  # the contact spring holds the base up
    assert with_contact.to_json()["contacts"] == [
        {"axis": "z", "position": surface, "stiffness": 20000.0}
    ]


@pytest.mark.slow
def test_the_report_says_how_far_its_figures_are(tmp_path: Path, push_quiet: Path) -> None:
    from impplan_cli.report.replay_report import write_report

    calls: list[tuple[int, int]] = []
    result = replay_log(push_quiet, constant_schedule(), end_s=2.0)
    page = write_report(
        result, tmp_path / "r", force=False, progress=lambda d, t: calls.append((d, t))
    )
    assert calls == [(i, 6) for i in range(1, 7)]
    assert page.exists()
    assert len(list((tmp_path / "r").glob("replay_*.png"))) == 6


def test_a_d_intrinsic_other_than_the_schedules_is_warned_about(tmp_path: Path) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(100), LogFormat.MCAP)
    planned = constant_schedule()
    planned = Schedule(**{**vars(planned), "d_intrinsic": np.array(D_INTRINSIC)})
    same = replay_log(log, planned, logged_gains="low", d_intrinsic=D_INTRINSIC)
    assert not [w for w in same.warnings if "intrinsic damping" in w]
    rounded = [float(f"{v:.4g}") for v in D_INTRINSIC]  # as a file might hold them
    close = replay_log(log, planned, logged_gains="low", d_intrinsic=rounded)
    assert not [w for w in close.warnings if "intrinsic damping" in w]
    other = replay_log(log, planned, logged_gains="low", d_intrinsic=np.array(D_INTRINSIC) * 2)
    notes = [w for w in other.warnings if "intrinsic damping" in w]
    assert len(notes) == 1
    assert "(x 101, y 129" in notes[0]
    assert "planned with (x 50.49, y 64.49" in notes[0]
    assert other.inputs["schedule_d_intrinsic"] == D_INTRINSIC


def test_a_replay_shows_as_a_line(push_quiet: Path) -> None:
    result = replay_log(push_quiet, constant_schedule(), end_s=2.0)
    text = repr(result)
    assert len(text) < 400, text
    assert text.startswith(f"ReplayResult({push_quiet.name}: {len(result.t)} samples; ")


def test_a_profiles_absent_gains_topic_is_noted_when_the_logged_gains_are_given(
    tmp_path: Path,
) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(100), LogFormat.MCAP)
    profile = tmp_path / "robot.yaml"
    profile.write_text("gains: {topic: /impedance/gains}\n")  # recorded in other logs only
    result = replay_log(log, constant_schedule(), profile=profile, logged_gains="low")
    assert result.inputs["logged_gains"] == "low"
    assert any("names /impedance/gains, which this log does not have" in w for w in result.warnings)
    with pytest.raises(SignalError, match=r"topic not in log \(/impedance/gains\)"):
        replay_log(log, constant_schedule(), profile=profile)  # needed: an error


def test_the_report_shows_the_verdicts_and_their_reasons(tmp_path: Path, push_quiet: Path) -> None:
    from impplan_cli.report.replay_report import render_html

    # Noise-free: no noise explains the residual, and savgol's smoothing keeps the fit just
    # short of 100 %: the moving axes are inconclusive at --min-fit 100.
    result = replay_log(push_quiet, constant_schedule(0.5), min_fit=100.0)
    summary = result.to_json()
    page = render_html(summary, tmp_path)
    inconclusive = [a for a in AXES if summary["axes"][a]["verdict"] == "inconclusive"]
    assert inconclusive == ["y", "z"]
    assert summary["verdict"] == "inconclusive"
    assert summary["pass"] is False
    assert "<p class=\"verdict\"><span class='v-inconclusive'>inconclusive</span></p>" in page
    for axis in AXES:
        reason = summary["axes"][axis]["reason"]
        assert f"<th>{axis}</th><td><span class='v-" in page
        assert reason.replace("'", "&#x27;").replace(">", "&gt;").replace("<", "&lt;") in page
    plain = replay_log(push_quiet, constant_schedule(0.5)).to_json()
    assert plain["verdict"] == "pass"
    assert "fit 100 % >= 80 %" in plain["axes"]["y"]["reason"]
    still = replay_log(push_quiet, constant_schedule(), end_s=2.0, min_fit=100.0)
    assert np.isnan(still.reconstruction_fit).all()  # nothing moves before the push
    assert still.fit_ok.all()  # no fit: nothing to fail
    for bad in (True, float("nan"), "80", 101):
        with pytest.raises(ConfigError, match="min_fit must be a percentage"):
            replay_log(push_quiet, constant_schedule(), min_fit=bad)  # type: ignore[arg-type]
    assert replay_log(push_quiet, constant_schedule(), end_s=2.0, min_fit=np.int64(80)).passed


def test_an_absent_inertia_topic_stays_an_error(tmp_path: Path) -> None:
    log = write_walk_log(tmp_path / "w.mcap", trajectory(100), LogFormat.MCAP)
    profile = tmp_path / "typo.yaml"
    profile.write_text("inertia: {topic: /impedance/inertai}\n")
    with pytest.raises(SignalError, match=r"topic not in log \(/impedance/inertai\)"):
        replay_log(log, constant_schedule(), profile=profile, logged_gains="low")


def test_logged_gains_beside_a_gains_signal_are_warned_about(push_quiet: Path) -> None:
    result = replay_log(push_quiet, constant_schedule(), end_s=2.0, logged_gains="high")
    assert result.inputs["logged_gains"] == "log"
    assert any("--logged-gains high was not" in w for w in result.warnings)


def test_a_schedule_planned_in_another_frame_is_warned_about(push_quiet: Path) -> None:
    sched = dataclasses.replace(constant_schedule(), inputs={"disturbance": {"frame": "base"}})
    result = replay_log(push_quiet, sched)
    assert result.inputs["schedule_frame"] == "base"
    assert any("in the base frame, but the replay checks" in w for w in result.warnings)
    assert "schedule_frame" not in replay_log(push_quiet, constant_schedule()).inputs


def test_identification_and_limits_as_plan_takes_them(tmp_path: Path, push_quiet: Path) -> None:
    """replay_log takes an identification (file, JSON or result) and a limits file, as plan
    and the command line do; d_intrinsic may be keyed by axis."""
    from impplan_cli.report.jsonout import dumps

    ident = {"axes": {a: {"d_intrinsic": d} for a, d in zip(AXES, D_INTRINSIC, strict=True)}}
    (tmp_path / "i.json").write_text(dumps(ident))
    (tmp_path / "lim.yaml").write_text("u_d: [500, 500, 500, 60, 60, 60]\n")
    direct = replay_log(push_quiet, constant_schedule(), d_intrinsic=D_INTRINSIC)
    keyed = replay_log(
        push_quiet, constant_schedule(), d_intrinsic=dict(zip(AXES, D_INTRINSIC, strict=True))
    )
    from_file = replay_log(
        push_quiet,
        constant_schedule(),
        identified=tmp_path / "i.json",
        limits=tmp_path / "lim.yaml",
    )
    from_json = replay_log(push_quiet, constant_schedule(), identified=ident)
    for other in (keyed, from_file, from_json):
        assert other.inputs["d_intrinsic"] == direct.inputs["d_intrinsic"]
        assert np.array_equal(other.schedule_run.max_abs_all, direct.schedule_run.max_abs_all)
    assert from_file.inputs["limits"]["u_d"] == [500.0] * 3 + [60.0] * 3
    with pytest.raises(ConfigError, match="not both"):
        replay_log(push_quiet, constant_schedule(), identified=ident, d_intrinsic=D_INTRINSIC)
    with pytest.raises(ConfigError, match="limits must be Limits or a limits file"):
        replay_log(push_quiet, constant_schedule(), limits=42)  # type: ignore[arg-type]


def test_hand_written_schedule_inputs_of_any_shape_replay(push_quiet: Path) -> None:
    for disturbance in ("walk.mcap", {"frame": ["base"]}, None):
        sched = dataclasses.replace(constant_schedule(), inputs={"disturbance": disturbance})
        result = replay_log(push_quiet, sched)
        assert "schedule_frame" not in result.inputs
