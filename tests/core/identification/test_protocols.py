"""Finding the free response of every protocol, on logs' arrays made independently
(tests/identify_protocols.py), and the estimates' intervals over many seeds."""

from __future__ import annotations

import re

import numpy as np
import pytest

from impplan_cli.core.dynamics.free_response import response
from impplan_cli.core.identification.fit import fit_linear, fit_output_error, identify_axis
from impplan_cli.core.identification.protocols import find_jump, find_push
from impplan_cli.core.identification.trials import (
    Detection,
    TrialSpan,
    extract_trials,
    spans_from_events,
    spans_from_gains,
)
from impplan_cli.signals.messages import EventPatterns, parse_event
from tests.identify_protocols import PATTERNS, ProtocolLog, protocol_log

LAB = EventPatterns((re.compile(PATTERNS["start"]),), (re.compile(PATTERNS["end"]),))
LABELS = {"hold": "hold", "step": "step", "push": "push", "switch": "switch"}


def detect(exp: ProtocolLog) -> Detection:
    """As ``identify`` does: events when there are any, else the logged gains."""
    events = [(t, parse_event(text, LAB)) for t, text in exp.events]
    spans, _ = spans_from_events(events, t_end=float(exp.t[-1]), gains=(exp.gains_t, exp.gains))
    if not spans:
        spans = spans_from_gains(exp.gains_t, exp.gains, t_end=float(exp.t[-1]))
    return extract_trials(exp.t, exp.x, spans)


@pytest.mark.parametrize("events", ["kv", "lab", "json", "none"])
@pytest.mark.parametrize("protocol", ["hold", "step", "push", "switch"])
def test_every_protocol_is_found_with_every_kind_of_event(protocol: str, events: str) -> None:
    exp = protocol_log(protocol, events=events, seed=3)
    det = detect(exp)
    assert not det.rejected
    expected = len(exp.releases) * (2 if protocol == "switch" and events == "none" else 1)
    assert len(det.trials) == expected
    found = {tr.protocol for tr in det.trials}
    if protocol == "switch" and events == "none":
        # From the gains alone, the swing before the switch is a trial too: it starts with a
        # jump from rest (as a step does) under the earlier stiffness.
        assert found == {"switch", "step"}
    elif protocol == "switch":
        # An event says where the trial is; a span that starts mid-swing is taken from its
        # first extremum.
        assert found == {"hold"}
    else:
        assert found == {LABELS[protocol]}
    for tr in det.trials:  # never before the free response starts
        start = (
            max(r for a, r in exp.releases if r <= tr.release_s + 1e-9)
            if protocol != "switch"
            else None
        )
        if start is not None:
            assert tr.release_s >= start - 1e-9
    fit = identify_axis(det.trials, cross_validate=False).output_error
    assert fit.m == pytest.approx(exp.m, rel=0.01)
    assert fit.d_intrinsic == pytest.approx(exp.d, rel=0.01)


def test_step_starts_at_the_first_sample_after_the_jump() -> None:
    exp = protocol_log("step", events="none", seed=1, noise=0.0)
    det = detect(exp)
    for tr, (_, release) in zip(det.trials, exp.releases, strict=True):
        assert tr.release_s == pytest.approx(release, abs=1e-9)
        assert tr.protocol == "step"


def test_a_jump_spread_over_a_few_samples_and_no_jump_in_a_free_response() -> None:
    t = np.arange(600) / 400.0
    y = np.zeros_like(t)
    y[100:] = response(30.0, 50.0, 1000.0, t[100:] - t[100], x0=0.03)
    y[98], y[99] = 0.01, 0.02  # an interpolated reference spreads the step over 3 intervals
    assert find_jump(y, sigma=1e-4, first=0, last=200) == 100
    free = response(30.0, 50.0, 1000.0, t, x0=0.03)
    assert find_jump(free, sigma=1e-4, first=0, last=len(t) - 1) is None


def test_a_push_needs_rest_before_it() -> None:
    t = np.arange(1000) / 400.0
    moving = response(30.0, 50.0, 1000.0, t, x0=0.03)
    assert find_push(t, moving, sigma=1e-4, first=0) is None
    exp = protocol_log("push", events="none", seed=2, noise=2e-4, reps=1, ks=(1000.0,), x0s=(0.03,))
    i0 = int(np.searchsorted(exp.t, exp.releases[0][1] - 0.5))
    start = find_push(exp.t[i0:], exp.x[i0:, 0], sigma=2e-4, first=0)
    assert start is not None
    assert exp.t[i0 + start] > exp.releases[0][1]  # after the push has ended


def test_controller_damping_comes_from_the_gains_and_is_fitted_out() -> None:
    exp = protocol_log("hold", events="kv", seed=4, d_cs=(20.0, 60.0))
    det = detect(exp)
    assert sorted({tr.d_c for tr in det.trials}) == [20.0, 60.0]
    fit = identify_axis(det.trials, cross_validate=False).output_error
    assert fit.d_intrinsic == pytest.approx(exp.d, rel=0.01)
    assert fit.m == pytest.approx(exp.m, rel=0.01)


def test_a_damped_span_that_only_moves_is_no_trial() -> None:
    t = np.arange(1200) / 400.0
    x = np.zeros((len(t), 6))
    x[:, 0] = 0.01 * np.sin(2 * np.pi * 1.3 * t)  # walking-like motion under damped gains
    span = TrialSpan("x", 500.0, 0.0, 3.0, "gains", d_c=90.0)
    det = extract_trials(t, x, [span])
    assert not det.trials
    assert not det.rejected
    assert len(det.unexcited) == 1


@pytest.mark.slow
@pytest.mark.parametrize(
    ("protocol", "d_cs"),
    [
        ("hold", (0.0,)),
        ("step", (0.0,)),
        ("push", (0.0,)),
        ("switch", (0.0,)),
        ("hold", (20.0, 60.0)),
    ],
)
def test_intervals_cover_the_truth_in_nine_of_ten_seeds(
    protocol: str, d_cs: tuple[float, ...]
) -> None:
    """Found from the gains alone, 50 seeds: m and d_intrinsic within 1 % every time, and
    each 95 % interval covering the truth at least 45 times."""
    hits = [0, 0]
    for seed in range(50):
        exp = protocol_log(protocol, events="none", seed=seed, d_cs=d_cs)
        trials = detect(exp).trials
        est = fit_output_error(trials, start=fit_linear(trials))
        assert est.m == pytest.approx(exp.m, rel=0.01)
        assert est.d_intrinsic == pytest.approx(exp.d, rel=0.01)
        hits[0] += est.m_ci95[0] <= exp.m <= est.m_ci95[1]
        hits[1] += est.d_intrinsic_ci95[0] <= exp.d <= est.d_intrinsic_ci95[1]
    assert min(hits) >= 45, hits
