"""Error series computed when asked for, and their maxima taken block by block."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from impplan_cli.core.tracking.errors import ErrorSeries, error_maxima, tracking_errors


def _inputs(n: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    wide = rng.normal(size=(n, 7)) * 0.1  # strided views, as the aligned columns are
    wide[:, 6] += 1.0
    ref = rng.normal(size=(n, 7)) * 0.1
    ref[:, 6] += 1.0
    twists = [rng.normal(size=(n, 3)) for _ in range(4)]
    if n > 10:  # ties: the first maximum wins
        twists[0][[3, n - 2], 0] = 9.0  # v_meas
        twists[2][[3, n - 2], 0] = 0.0  # v_ref
    return wide[:, :3], wide[:, 3:], ref[:, :3], ref[:, 3:], *twists


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 200),
    block=st.integers(1, 64),
    seed=st.integers(0, 2**16),
    masked=st.booleans(),
    nan=st.booleans(),
    frame=st.sampled_from(["world", "base", "heading"]),
)
def test_block_maxima_are_the_maxima_of_the_series(
    n: int, block: int, seed: int, masked: bool, nan: bool, frame: str
) -> None:
    inputs = list(_inputs(n, seed))
    rng = np.random.default_rng(seed + 1)
    if nan:
        inputs[4] = inputs[4].copy()
        inputs[4][rng.integers(0, n), 1] = np.nan  # a NaN wins, as in np.argmax
    t = np.arange(n) * 0.0025
    valid = rng.random(n) > 0.3 if masked else None
    if valid is not None and not valid.any():
        valid[0] = True
    x, xdot = tracking_errors(*inputs, frame=frame)  # type: ignore[arg-type]
    want = error_maxima(t, x, xdot, valid=valid)
    got = ErrorSeries(tuple(inputs), frame=frame).maxima(t, valid=valid, block=block)  # type: ignore[arg-type]
    for name in ("x0_max", "xdot0_max", "t_x0", "t_xdot0"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    assert got.samples == want.samples


def test_series_are_computed_once_and_release_their_inputs() -> None:
    inputs = _inputs(50, 0)
    series = ErrorSeries(inputs)
    x = series.x
    np.testing.assert_array_equal(x, tracking_errors(*inputs)[0])
    assert series.xdot is series.xdot
    assert series.x is x
    assert series._inputs is None
    t = np.arange(50.0)
    # With the series at hand (or a percentile), the maxima come from them.
    np.testing.assert_array_equal(series.maxima(t).x0_max, error_maxima(t, x, series.xdot).x0_max)
    p90 = ErrorSeries(inputs).maxima(t, percentile=90.0)
    np.testing.assert_array_equal(p90.x0_max, error_maxima(t, x, series.xdot, percentile=90).x0_max)


def test_no_valid_samples() -> None:
    with pytest.raises(ValueError, match="no valid samples"):
        ErrorSeries(_inputs(5, 0)).maxima(np.arange(5.0), valid=np.zeros(5, bool))


def test_an_unknown_frame_is_refused() -> None:
    rows = np.zeros((3, 3))
    q = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    inputs = (rows, q, rows, q, rows, rows, rows, rows)
    with pytest.raises(ValueError, match="frame must be one of world, base, heading"):
        tracking_errors(*inputs, frame="Base")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="frame must be one of"):
        ErrorSeries(inputs, frame="body")  # type: ignore[arg-type]
