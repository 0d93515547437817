"""Trial detection, release detection and rejection on synthetic experiments."""

from __future__ import annotations

import numpy as np
import pytest

from impplan_cli.core.dynamics.free_response import response
from impplan_cli.core.identification.release import (
    find_release,
    locate_release,
    noise_sigma,
    split_holds,
)
from impplan_cli.core.identification.trials import (
    CLIPPED,
    GAP,
    NO_DECAY,
    NO_STIFFNESS,
    SATURATED,
    TOO_SHORT,
    Detection,
    TrialCriteria,
    TrialSpan,
    extract_trials,
    spans_from_events,
    spans_from_gains,
)
from tests.identify_synth import PAPER_D, Experiment, experiment

M = {"x": 30.0, "y": 30.0, "z": 30.0, "roll": 1.2}
D = {**PAPER_D, "roll": 4.0}
DESIGN = [("x", 800.0, 0.02), ("x", 1000.0, 0.01), ("y", 1200.0, 0.05), ("z", 1000.0, 0.1)]


def detect_by_events(exp: Experiment) -> tuple[list[TrialSpan], Detection]:
    spans, _ = spans_from_events(exp.events, t_end=float(exp.t[-1]))
    return spans, extract_trials(exp.t, exp.x, spans, valid=exp.valid)


@pytest.mark.parametrize("at_release", [False, True])
def test_events_find_every_trial_and_its_exact_release(at_release: bool) -> None:
    exp = experiment(DESIGN, m=M, d=D, start_event_at_release=at_release)
    spans, det = detect_by_events(exp)
    assert [(s.axis, s.k, s.x0, s.label) for s in spans] == [
        (a, k, x0, str(i)) for i, (a, k, x0) in enumerate(DESIGN)
    ]
    assert not det.rejected
    for trial, truth in zip(det.trials, exp.trials, strict=True):
        assert trial.release_s == pytest.approx(truth.release_s, abs=1e-9)
        assert trial.t[0] == 0.0
        assert trial.x[0] == pytest.approx(truth.x0, rel=1e-12)
        assert trial.end_s == pytest.approx(truth.end_s, abs=1e-9)
        expected = response(M[truth.axis], D[truth.axis], truth.k, trial.t, x0=truth.x0)
        np.testing.assert_allclose(trial.x, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("noise", [1e-4, 5e-4])
def test_release_with_noise_is_within_a_few_samples(noise: float) -> None:
    design = [("x", 1000.0, x0) for x0 in (0.01, 0.02, 0.035, 0.05)] * 2
    exp = experiment(design, m=M, d=D, noise=noise, seed=3)
    _, det = detect_by_events(exp)
    assert len(det.trials) == len(design)
    for trial, truth in zip(det.trials, exp.trials, strict=True):
        lag = round((trial.release_s - truth.release_s) * 400)
        # Never more than a few samples early; late by at most the time the response takes
        # to leave the noise band (4 sigma).
        omega = np.sqrt(truth.k / M["x"])
        late = np.arccos(1 - 4 * noise / truth.x0) / omega * 400
        assert -4 <= lag <= late + 5, (truth.x0, lag, late)
        assert trial.sigma == pytest.approx(noise, rel=0.2)


def test_events_pairing_and_notes() -> None:
    events = [
        (1.0, {"event": "trial_start", "axis": "x", "k": 800.0, "trial": 1}),
        (2.0, {"event": "trial_start", "axis": "y", "trial": 2}),  # k from gains
        (3.0, {"event": "trial_end", "axis": "y", "trial": 2}),
        (3.5, {"event": "trial_end", "axis": "x", "trial": 1}),
        (4.0, {"event": "trial_start", "axis": "pitch", "k": 300.0}),  # no end: next start
        (5.0, {"event": "trial_start", "axis": "q", "k": 1.0}),
        (6.0, {"event": "trial_start", "axis": "z", "k": 900.0}),  # no end: log end
        (6.5, {"event": "phase", "name": "crawling"}),
        (7.0, None),
    ]
    gains = (np.array([0.0, 1.5]), np.array([[500.0] * 12, [700.0] * 6 + [0.0] * 6]))
    spans, notes = spans_from_events(events, t_end=9.0, gains=gains, source=2)
    got = [(s.axis, s.k, s.start_s, s.end_s, s.label, s.source) for s in spans]
    assert got == [
        ("x", 800.0, 1.0, 3.5, "1", 2),
        ("y", 700.0, 2.0, 3.0, "2", 2),
        ("pitch", 300.0, 4.0, 5.0, None, 2),
        ("z", 900.0, 6.0, 9.0, None, 2),
    ]
    assert any("'q'" in n for n in notes)
    assert sum("no trial_end" in n for n in notes) == 2
    only_x, _ = spans_from_events(events, t_end=9.0, axes=("x",))
    assert [s.axis for s in only_x] == ["x"]
    no_k, _ = spans_from_events(events[1:3], t_end=9.0)
    assert np.isnan(no_k[0].k)


def test_gains_spans_are_runs_of_constant_gains_with_their_damping() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    k = [1000.0, 800.0, 800.0, 1200.0, 1200.0, 1000.0]
    dx = [200.0, 0.0, 0.0, 0.0, 150.0, 0.0]
    values = np.zeros((6, 12))
    values[:, 0] = k
    values[:, 6] = dx
    values[:, 1] = 900.0
    values[:, 7] = 100.0  # y: one damped span all along
    values[2, 1] = -1.0  # a negative stiffness is no span
    spans = spans_from_gains(t, values, t_end=7.0, axes=("x", "y"))
    got = [(s.axis, s.k, s.d_c, s.start_s, s.end_s, s.search_from_s) for s in spans]
    assert got == [
        ("x", 1000.0, 200.0, 0.0, 1.0, -0.25),
        ("y", 900.0, 100.0, 0.0, 2.0, -0.25),
        ("x", 800.0, 0.0, 1.0, 3.0, 0.75),
        ("x", 1200.0, 0.0, 3.0, 4.0, 2.75),
        ("y", 900.0, 100.0, 3.0, 7.0, 2.75),
        ("x", 1200.0, 150.0, 4.0, 5.0, 3.75),
        ("x", 1000.0, 0.0, 5.0, 7.0, 4.75),
    ]
    # At a rate, a change shows up to a message late: spans end a message earlier.
    fast = np.repeat(values, 100, axis=0)
    t_fast = np.arange(len(fast)) * 0.01
    ends = [s.end_s for s in spans_from_gains(t_fast, fast, t_end=7.0, axes=("x",))]
    assert ends == pytest.approx([0.99, 2.99, 3.99, 4.99, 7.0])
    assert {s.origin for s in spans} == {"gains"}


def test_gains_find_the_same_trials_as_events() -> None:
    exp = experiment(DESIGN, m=M, d=D, noise=2e-4, seed=1)
    spans = spans_from_gains(exp.gains_t, exp.gains, t_end=float(exp.t[-1]))
    det = extract_trials(exp.t, exp.x, spans, valid=exp.valid)
    _, by_events = detect_by_events(exp)
    assert len(det.trials) == len(DESIGN)
    assert not det.rejected
    for a, b in zip(det.trials, by_events.trials, strict=True):
        assert (a.axis, a.k) == (b.axis, b.k)
        assert a.release_s == b.release_s


def test_one_long_gains_span_is_split_at_the_holds() -> None:
    design = [("x", 1000.0, x0) for x0 in (0.01, 0.05, 0.02, 0.035)]
    for noise, tolerance in ((0.0, 1e-9), (2e-4, 0.03)):
        exp = experiment(design, m=M, d=D, noise=noise, seed=2)
        values = np.array([[1000.0] * 6 + [0.0] * 6])  # d = 0 on every axis throughout
        spans = spans_from_gains(np.zeros(1), values, t_end=float(exp.t[-1]) + 0.01)
        assert len(spans) == 6
        det = extract_trials(exp.t, exp.x, spans)
        assert [tr.axis for tr in det.trials] == ["x"] * 4
        assert len(det.unexcited) == 5  # the other axes never moved
        assert not det.rejected
        for i, (trial, truth) in enumerate(zip(det.trials, exp.trials, strict=True)):
            assert trial.release_s == pytest.approx(truth.release_s, abs=tolerance)
            if i + 1 < len(design):
                assert trial.end_s <= exp.trials[i + 1].start_s  # ends before the next push


def test_split_holds_without_holds_keeps_the_span() -> None:
    t = np.arange(800) / 400
    y = response(30.0, 50.0, 1000.0, t, x0=0.0, v0=0.1)
    assert split_holds(t, y, sigma=0.0, min_hold_s=0.3) == [(0, 800)]


def test_find_release_on_plain_arrays() -> None:
    t = np.arange(600) / 400
    y = np.concatenate([np.full(100, 0.03), response(30.0, 50.0, 1000.0, t[:500], x0=0.03)])
    assert find_release(y, sigma=0.0) == 100
    assert find_release(y, sigma=0.0, t=t) == 100
    rel = locate_release(-y, sigma=0.0, t=t)
    assert rel.sample == 100
    assert rel.level == -0.03
    assert rel.t_release == pytest.approx(t[100], abs=0.0025)  # within a sample
    assert find_release(np.zeros(10), sigma=0.0) == 0


def test_noise_sigma_ignores_slow_motion() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(4000) / 400
    y = 0.05 * np.cos(5 * t) + rng.normal(scale=1e-4, size=t.size)
    assert noise_sigma(y) == pytest.approx(1e-4, rel=0.1)
    assert noise_sigma(np.ones(3)) == 0.0


def single(exp: Experiment, span: TrialSpan, criteria: TrialCriteria | None = None) -> Detection:
    return extract_trials(exp.t, exp.x, [span], valid=exp.valid, criteria=criteria)


def base_span(exp: Experiment, **changes: object) -> TrialSpan:
    truth = exp.trials[0]
    fields = {
        "axis": truth.axis,
        "k": truth.k,
        "start_s": truth.start_s,
        "end_s": truth.end_s + 0.001,
        "origin": "events",
    }
    fields.update(changes)
    return TrialSpan(**fields)  # type: ignore[arg-type]


def reasons(det: Detection) -> list[str]:
    return [r.reason for r in det.rejected]


def test_rejects_too_short() -> None:
    exp = experiment(DESIGN[:1], m=M, d=D)
    truth = exp.trials[0]
    det = single(exp, base_span(exp, end_s=truth.release_s + 0.2))
    assert reasons(det) == [TOO_SHORT]
    det = single(exp, base_span(exp, end_s=truth.start_s + 0.004))
    assert reasons(det) == [TOO_SHORT]
    relaxed = TrialCriteria(min_duration_s=0.1, min_samples=20)
    assert (
        len(single(exp, base_span(exp, end_s=truth.release_s + 0.2), criteria=relaxed).trials) == 1
    )


def test_rejects_no_decay() -> None:
    undamped = experiment(DESIGN[:1], m=M, d={"x": 0.0})
    assert reasons(single(undamped, base_span(undamped))) == [NO_DECAY]
    still = experiment(DESIGN[:1], m=M, d=D, noise=1e-4)
    still.x[:, 0] = np.random.default_rng(0).normal(scale=1e-4, size=len(still.t))
    det = single(still, base_span(still))
    assert reasons(det) == [NO_DECAY]
    assert "no motion" in det.rejected[0].detail
    # The same from gains is not a trial at all: nothing moved on that axis.
    det = single(still, base_span(still, origin="gains"))
    assert not det.rejected
    assert not det.trials
    assert len(det.unexcited) == 1


def test_rejects_saturation() -> None:
    # A sensor that clips at 8 mm: the hold at 20 mm reads 8 mm and so does the trough.
    exp = experiment(DESIGN[:1], m=M, d=D)
    exp.x[:, 0] = np.clip(exp.x[:, 0], -0.008, 0.008)
    det = single(exp, base_span(exp))
    assert reasons(det) == [SATURATED]
    assert "x = -0.008" in det.rejected[0].detail


def test_rejects_a_span_that_starts_after_the_release() -> None:
    exp = experiment(DESIGN[:1], m=M, d=D)
    truth = exp.trials[0]
    det = single(exp, base_span(exp, start_s=truth.release_s + 0.1))
    assert reasons(det) == [CLIPPED]
    assert "before the span's first sample" in det.rejected[0].detail


def test_rejects_gaps_and_nan() -> None:
    exp = experiment(DESIGN[:1], m=M, d=D)
    truth = exp.trials[0]
    exp.valid[(exp.t > truth.release_s + 0.5) & (exp.t < truth.release_s + 0.6)] = False
    assert reasons(single(exp, base_span(exp))) == [GAP]
    exp = experiment(DESIGN[:1], m=M, d=D)
    exp.x[np.searchsorted(exp.t, truth.release_s + 1.0), 0] = np.nan
    assert reasons(single(exp, base_span(exp))) == [GAP]
    exp = experiment(DESIGN[:1], m=M, d=D)
    keep = (exp.t < truth.release_s + 0.7) | (exp.t > truth.release_s + 0.8)
    exp.t, exp.x, exp.valid = exp.t[keep], exp.x[keep], exp.valid[keep]
    det = single(exp, base_span(exp))
    assert reasons(det) == [GAP]
    assert "without samples" in det.rejected[0].detail


def test_rejects_a_trial_without_stiffness() -> None:
    exp = experiment(DESIGN[:1], m=M, d=D)
    assert reasons(single(exp, base_span(exp, k=float("nan")))) == [NO_STIFFNESS]


def test_rotational_axis_trials() -> None:
    exp = experiment([("roll", 300.0, 0.05), ("roll", 400.0, 0.1)], m=M, d=D, noise=1e-4)
    _, det = detect_by_events(exp)
    assert [(t.axis, t.k) for t in det.trials] == [("roll", 300.0), ("roll", 400.0)]


def test_velocity_is_carried_when_given() -> None:
    exp = experiment(DESIGN[:1], m=M, d=D)
    spans, _ = spans_from_events(exp.events, t_end=float(exp.t[-1]))
    det = extract_trials(exp.t, exp.x, spans, xdot=exp.xdot)
    (trial,) = det.trials
    assert trial.xdot is not None
    assert trial.xdot.shape == trial.x.shape


def test_a_gains_span_that_begins_mid_motion_is_a_trial_from_its_first_sample() -> None:
    # The gains switch to (k, d = 0) while the axis moves: free from the switch on.
    t = np.arange(1200) / 400
    y = response(30.0, 50.0, 800.0, t + 0.3, x0=0.02)
    x = np.zeros((len(t), 6))
    x[:, 0] = y + np.random.default_rng(1).normal(scale=2e-4, size=len(t))
    span = TrialSpan("x", 800.0, 0.0, 3.0, "gains")
    det = extract_trials(t, x, [span])
    (trial,) = det.trials
    assert (trial.protocol, trial.release_s, len(trial.t)) == ("switch", 0.0, len(t))
    # Said to be a trial by an event, it is taken from its first extremum, where it is at
    # rest: an event marks a release, and this span starts after one.
    det = extract_trials(t, x, [TrialSpan("x", 800.0, 0.0, 3.0, "events")])
    (trial,) = det.trials
    omega_d = np.sqrt(800.0 / 30.0 - (50.0 / 60.0) ** 2)
    assert trial.release_s == pytest.approx(np.pi / omega_d - 0.3, abs=0.03)
    assert trial.protocol == "hold"


def test_times_from_the_release_are_whole_nanoseconds_late_in_a_long_log() -> None:
    """An hour into a log, seconds from its start carry rounding of 1e-13 s; the trial's
    times from its release are the stamps' differences exactly (integer ns / 1e9)."""
    exp = experiment(DESIGN[:2], m=M, d=D)
    late = 3600.0 + np.round(exp.t * 1e9) / 1e9  # seconds from the log's first message
    assert len(np.unique(np.diff(late))) > 1  # the rounding shows in the spacings
    events = [(t + 3600.0, ev) for t, ev in exp.events]
    spans, _ = spans_from_events(events, t_end=float(late[-1]))
    det = extract_trials(late, exp.x, spans, valid=exp.valid)
    assert len(det.trials) == 2
    for trial in det.trials:
        exact = np.arange(len(trial.t)) * 2_500_000 / 1e9
        np.testing.assert_array_equal(trial.t, exact)


def test_the_longest_held_gain_is_the_first_of_the_longest() -> None:
    """The vectorised tally gives what summing each value's durations in a dict gives, ties
    to the value seen first, the sign of a zero and every NaN on its own included."""
    from impplan_cli.core.identification.trials import _longest_held

    def by_dict(values: np.ndarray, durations: np.ndarray) -> float:
        held: dict[float, float] = {}
        for value, dt in zip(values.tolist(), durations.tolist(), strict=True):
            held[value] = held.get(value, 0.0) + dt
        return max(held, key=lambda v: held[v]) if held else float("nan")

    rng = np.random.default_rng(0)
    for _ in range(500):
        n = int(rng.integers(0, 30))
        values = rng.choice([0.0, -0.0, 800.0, 1000.0, np.inf, np.nan], size=n, p=[0.2] * 5 + [0.0])
        if rng.random() < 0.1 and n:
            values[rng.integers(n)] = np.nan
        durations = rng.choice([0.0025, 0.001, 0.0025000001, 0.0], size=n)
        got, want = _longest_held(values, durations), by_dict(values, durations)
        assert (np.isnan(got) and np.isnan(want)) or (
            got == want and np.signbit(got) == np.signbit(want)
        ), (values, durations)
