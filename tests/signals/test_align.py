"""Alignment onto the measured pose's stamps: interpolation, slerp, repeated stamps, gaps."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from impplan_cli.core.geometry import rotations
from impplan_cli.signals.align import _median, align, seconds
from impplan_cli.signals.series import StampedPoses, StampedTwists

T0 = 1_700_000_000_000_000_000


def _poses(t_ns: np.ndarray, seed: int) -> StampedPoses:
    rng = np.random.default_rng(seed)
    n = len(t_ns)
    q = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.05, size=(n, 3)), axis=0)).as_quat()
    return StampedPoses(t_ns, rng.normal(size=(n, 3)), q * rng.uniform(0.5, 2.0, size=(n, 1)))


def _stamps(n: int, seed: int, period_ns: int = 2_500_000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return T0 + np.cumsum(rng.integers(period_ns // 2, 2 * period_ns, size=n))


def test_reference_is_interpolated_as_numpy_interp_and_slerp() -> None:
    meas = _poses(_stamps(500, 1), 2)
    ref = _poses(np.concatenate([[T0], _stamps(400, 3, 3_000_000)]), 4)
    rng = np.random.default_rng(5)
    twist = StampedTwists(ref.t_ns, rng.normal(size=(401, 3)), rng.normal(size=(401, 3)), "world")
    out = align(T0, meas, ref, None, twist)
    tr, t = seconds(ref.t_ns, T0), out.t
    assert len(t) > 300
    for j in range(3):
        assert np.array_equal(out.p_ref[:, j], np.interp(t, tr, ref.position[:, j]))
        assert np.array_equal(out.v_ref[:, j], np.interp(t, tr, twist.linear[:, j]))
    np.testing.assert_array_equal(out.q_ref, rotations.slerp(tr, ref.quat, t))
    assert out.derived == ("measured.twist",)


def test_repeated_stamps_take_the_last_sample() -> None:
    t_ns = _stamps(300, 6)
    ref = _poses(np.repeat(t_ns, 2), 7)  # every stamp twice
    meas = _poses(t_ns, 8)
    out = align(T0, meas, ref, None, None)
    last = slice(1, None, 2)
    np.testing.assert_array_equal(out.p_ref, ref.position[last])
    np.testing.assert_array_equal(out.q_ref, ref.quat[last])
    assert np.all(out.valid)
    # Every pair differs, inside the overlap (the reference's last pair is past the measured end).
    inside = np.count_nonzero(seconds(t_ns, T0) <= out.t[-1])
    assert out.repeated == {"reference.pose": inside}


def test_repeated_stamps_are_counted_only_where_the_samples_differ() -> None:
    t_ns = _stamps(300, 6)
    ref = _poses(t_ns, 7)
    rows = np.sort(np.concatenate([np.arange(300), [20, 40, 60]]))
    twice = StampedPoses(t_ns[rows], ref.position[rows].copy(), ref.quat[rows].copy())
    meas = _poses(t_ns, 8)
    assert align(T0, meas, twice, None, None).repeated == {}  # exact duplicates hide nothing
    twice.position[40 + 1, 2] += 1e-9  # the first copy of stamp 40 now differs from the second
    twice.quat[60 + 2, 0] *= 1.0001
    out = align(T0, meas, twice, None, None)
    assert out.repeated == {"reference.pose": 2}
    assert align(T0, meas, twice, None, None, end_s=float(out.t[50])).repeated == {
        "reference.pose": 1
    }


def test_repeated_measured_stamps_give_one_time_base_sample() -> None:
    """The time base itself: a repeated stamp counts once (the last sample), so its steps
    are all positive (a replay's recursion needs that) and the rest is as without it."""
    t_ns = _stamps(300, 9)
    twice = np.sort(np.concatenate([t_ns, t_ns[[10, 11, 200]]]))
    meas = _poses(twice, 10)
    ref = _poses(t_ns, 11)
    out = align(T0, meas, ref, None, None)
    assert np.all(np.diff(out.t) > 0)
    np.testing.assert_array_equal(out.t, seconds(t_ns, T0))
    last = np.append(twice[1:] != twice[:-1], True)
    np.testing.assert_array_equal(out.p_meas, meas.position[last])
    np.testing.assert_array_equal(out.q_meas, meas.quat[last])
    once = align(T0, StampedPoses(t_ns, meas.position[last], meas.quat[last]), ref, None, None)
    for name in ("p_ref", "q_ref", "v_meas", "w_meas", "v_ref", "w_ref", "valid"):
        np.testing.assert_array_equal(getattr(out, name), getattr(once, name))


def test_a_gap_is_reported_and_its_samples_marked_invalid() -> None:
    t_ns = T0 + np.arange(400) * 2_500_000
    ref_t = np.concatenate([t_ns[:100], t_ns[160:]])  # 150 ms without reference
    out = align(T0, _poses(t_ns, 9), _poses(ref_t, 10), None, None)
    assert [g.signal for g in out.gaps] == ["reference.pose"]
    assert out.gaps[0].duration == pytest.approx(0.1525)
    # 60 samples inside the gap, and its two edges: the derived reference twist spans it there.
    assert np.count_nonzero(~out.valid) == 62


def test_streams_on_the_same_ticks_are_taken_as_they_are() -> None:
    t_ns = _stamps(400, 11)
    meas, ref = _poses(t_ns, 12), _poses(t_ns, 13)
    twist = StampedTwists(t_ns, ref.position * 2, ref.position * 3, "world")
    out = align(T0, meas, ref, None, twist, start_s=0.1, end_s=0.5)  # a window inside the log
    first = int(np.searchsorted(seconds(t_ns, T0), out.t[0]))
    rows = slice(first, first + len(out.t))
    assert np.shares_memory(out.p_ref, ref.position)  # no interpolation, no copy
    np.testing.assert_array_equal(out.p_ref, ref.position[rows])
    np.testing.assert_array_equal(out.v_ref, twist.linear[rows])
    np.testing.assert_array_equal(out.q_ref, ref.quat[rows])  # as recorded
    np.testing.assert_array_equal(
        rotations.normalized(out.q_ref), rotations.slerp(seconds(t_ns, T0), ref.quat, out.t)
    )


@given(
    arrays(
        np.float64,
        st.integers(1, 60),
        elements=st.floats(-1e6, 1e6) | st.sampled_from([0.0025, 0.0025, 0.005]),
    )
)
def test_median_is_numpys(values: np.ndarray) -> None:
    assert _median(values.copy()) == np.median(values)


def test_seconds_are_the_integer_difference_over_1e9() -> None:
    t_ns = np.array([10**18, 10**18 + 2_500_000, 10**18 + 7_000_000_001], dtype=np.int64)
    assert seconds(t_ns, 10**18).tolist() == [0.0, 2_500_000 / 1e9, 7_000_000_001 / 1e9]
