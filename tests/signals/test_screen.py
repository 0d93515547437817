"""Value checks limited to the samples a window uses (``impplan_cli.signals.screen``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from impplan_cli.signals.screen import MARGIN_STAMPS, NON_FINITE, ZERO_NORM, checked_rows, screen


def _poses(n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.column_stack([rng.normal(size=(n, 3)), rng.normal(size=(n, 4))])


def test_without_a_window_every_row_is_checked() -> None:
    t = np.arange(10, dtype=np.int64)
    values = _poses(10)
    assert screen("pose", t, values, None).values is values  # clean: no copy
    values[9, 0] = np.nan
    got = screen("pose", t, values, None)
    assert (got.bad_row, got.bad_what) == (9, NON_FINITE)
    values[9, 0] = 0.0
    values[4, 3:] = 0.0
    got = screen("pose", t, values, None)
    assert (got.bad_row, got.bad_what) == (4, ZERO_NORM)
    # a zero quaternion is not a problem for a twist (six plain values)
    assert screen("twist", t, values[:, 1:], None).bad_row is None


def test_rows_beyond_the_margin_are_replaced_and_counted() -> None:
    t = np.arange(100, dtype=np.int64) * 10
    values = _poses(100)
    values[2, 1] = np.inf
    values[95, 3:] = 0.0
    clean = values.copy()
    got = screen("pose", t, values, (400, 600))
    assert got.bad_row is None
    assert got.skipped == 2
    first, stop = checked_rows(t, (400, 600))
    assert (first, stop) == (40 - MARGIN_STAMPS, 61 + MARGIN_STAMPS)
    np.testing.assert_array_equal(got.values[2], clean[first])
    np.testing.assert_array_equal(got.values[95], clean[stop - 1])
    others = np.setdiff1d(np.arange(100), [2, 95])
    np.testing.assert_array_equal(got.values[others], clean[others])
    np.testing.assert_array_equal(values[2, 1], np.inf)  # the input is not modified


def test_margin_counts_distinct_stamps() -> None:
    # stamps 0 0 1 1 2 2 ... : the margin of three stamps is six rows
    t = np.repeat(np.arange(50, dtype=np.int64), 2)
    first, stop = checked_rows(t, (20, 30))
    assert t[first] == 20 - MARGIN_STAMPS
    assert first == 2 * (20 - MARGIN_STAMPS)
    assert t[stop - 1] == 30 + MARGIN_STAMPS
    assert t[stop] == 31 + MARGIN_STAMPS


def test_window_beyond_the_signal_checks_its_nearest_samples() -> None:
    # what a zero-order hold reads there
    t = np.arange(10, dtype=np.int64)
    assert checked_rows(t, (100, 200)) == (10 - MARGIN_STAMPS, 10)
    assert checked_rows(t, (-20, -10)) == (0, MARGIN_STAMPS)
    assert checked_rows(t[:0], (0, 1)) == (0, 0)
    assert checked_rows(t, (None, 4)) == (0, 4 + 1 + MARGIN_STAMPS)
    assert checked_rows(t, (5, None)) == (5 - MARGIN_STAMPS, 10)


@given(
    n=st.integers(1, 60),
    lo=st.integers(-5, 70),
    width=st.integers(0, 40),
    bad=st.lists(st.integers(0, 59), max_size=4),
    dup=st.integers(1, 3),
)
def test_bad_rows_inside_the_checked_rows_are_found(
    n: int, lo: int, width: int, bad: list[int], dup: int
) -> None:
    t = np.repeat(np.arange(n, dtype=np.int64), dup)
    values = np.ones((len(t), 6))
    rows = sorted({b for b in bad if b < len(t)})
    values[rows, 0] = np.nan
    got = screen("vector", t, values, (lo, lo + width))
    first, stop = checked_rows(t, (lo, lo + width))
    used = [r for r in rows if first <= r < stop]
    if used:
        assert got.bad_row == used[0]
    else:
        assert got.bad_row is None
        assert got.skipped == len(rows)
        assert np.all(np.isfinite(got.values))
        np.testing.assert_array_equal(got.values[first:stop], values[first:stop])
    # every sample inside the window is among the checked ones
    inside = np.flatnonzero((t >= lo) & (t <= lo + width))
    assert len(inside) == 0 or (first <= inside[0] and inside[-1] < stop)


@pytest.mark.parametrize("kind", ["pose", "twist", "vector"])
def test_huge_values_are_not_an_orientation_problem_unless_a_pose(kind: str) -> None:
    t = np.arange(4, dtype=np.int64)
    values = np.ones((4, 7))
    values[1, 3:5] = 1e200  # squared norm overflows
    got = screen(kind, t, values, None)
    assert (got.bad_row == 1) is (kind == "pose")
