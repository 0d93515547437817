"""Event texts as labs write them, and a profile's event patterns, checked strictly."""

from __future__ import annotations

import re

import pytest

from impplan_cli.errors import ConfigError
from impplan_cli.signals.messages import EventPatterns, parse_event
from impplan_cli.signals.profile import parse_profile


def test_json_events_are_kept_as_they_are() -> None:
    text = '{"event": "trial_start", "axis": "x", "k": 800.0, "x0": 0.01, "trial": 3}'
    assert parse_event(text) == {
        "event": "trial_start",
        "axis": "x",
        "k": 800.0,
        "x0": 0.01,
        "trial": 3,
    }
    assert parse_event("[1, 2]") is None


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            "release k=1200 x0=0.050 axis=x rep=3",
            {"event": "trial_start", "k": 1200, "x0": 0.05, "axis": "x", "rep": 3},
        ),
        ("end axis=x rep=3", {"event": "trial_end", "axis": "x", "rep": 3}),
        (
            "RELEASE, k=1200N/m, x0=50mm; axis='y' id=7 kd=20",
            {"event": "trial_start", "k": 1200.0, "x0": 0.05, "axis": "y", "trial": 7, "d": 20},
        ),
        ("push axis=z k=900", {"event": "trial_start", "axis": "z", "k": 900}),
        ("done trial=7", {"event": "trial_end", "trial": 7}),
    ],
)
def test_key_value_events(text: str, expected: dict[str, object]) -> None:
    assert parse_event(text) == expected


@pytest.mark.parametrize("text", ["start recording", "sample 0", "walking k=3", "", "   "])
def test_other_texts_are_plain_events(text: str) -> None:
    assert parse_event(text) is None


def test_patterns_turn_a_labs_sentences_into_trial_events() -> None:
    patterns = EventPatterns(
        (re.compile(r"Trial (?P<trial>\d+): releasing (?P<axis>\w) at k=(?P<k>[\d.]+)"),),
        (re.compile(r"Trial (?P<trial>\d+) done"),),
    )
    assert parse_event("[INFO] Trial 4: releasing y at k=800.0", patterns) == {
        "event": "trial_start",
        "trial": 4,
        "axis": "y",
        "k": 800.0,
    }
    assert parse_event("Trial 4 done", patterns) == {"event": "trial_end", "trial": 4}
    assert parse_event("release axis=x k=1", patterns) == {
        "event": "trial_start",
        "axis": "x",
        "k": 1,
    }


def test_profile_event_patterns() -> None:
    prof = parse_profile(
        {"event_patterns": {"start": ["a (?P<axis>x)", "b (?P<k>\\d+)"], "end": "done"}}
    )
    assert prof.event_patterns is not None
    assert [p.pattern for p in prof.event_patterns.start] == ["a (?P<axis>x)", "b (?P<k>\\d+)"]
    assert [p.pattern for p in prof.event_patterns.end] == ["done"]


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("release", "must be a mapping with start"),
        ({"end": "done"}, "must be a mapping with start"),
        ({"start": "x", "stop": "y"}, "unknown key in profile entry event_patterns"),
        ({"start": "(unclosed"}, "not a valid regular expression"),
        ({"start": "(?P<speed>\\d+)"}, "named groups impplan does not read"),
        ({"start": []}, "event_patterns.start is empty"),
        ({"start": [3]}, "must be a regular expression or a list"),
    ],
)
def test_bad_event_patterns_are_refused(value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        parse_profile({"event_patterns": value})
