"""Orientation error and frame conversions: properties (hypothesis) and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from impplan_cli.core.geometry import rotations
from impplan_cli.core.tracking.errors import error_maxima, tracking_errors

finite = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = arrays(np.float64, (5, 3), elements=finite)
quats = arrays(np.float64, (5, 4), elements=finite).filter(
    lambda q: bool(np.all(np.linalg.norm(q, axis=1) > 0.1))
)


@settings(max_examples=200, deadline=None)
@given(error=vec3, q_ref=quats)
def test_orientation_error_recovers_the_applied_rotation_vector(
    error: np.ndarray, q_ref: np.ndarray
) -> None:
    # Rotation vectors with norm below pi are recovered exactly (the log map's principal branch).
    e = error * 1.5  # norms up to 2.6 rad
    q_meas = (Rotation.from_rotvec(e) * Rotation.from_quat(q_ref)).as_quat()
    np.testing.assert_allclose(rotations.orientation_error(q_meas, q_ref), e, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(q=quats, v=vec3)
def test_body_world_round_trip_and_norms(q: np.ndarray, v: np.ndarray) -> None:
    world = rotations.to_world(q, v)
    np.testing.assert_allclose(rotations.to_body(q, world), v, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(world, axis=1), np.linalg.norm(v, axis=1), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(q=quats)
def test_heading_frame_is_pure_yaw_with_the_same_heading(q: np.ndarray) -> None:
    h = rotations.heading_only(q)
    x_axis = Rotation.from_quat(h).apply([1.0, 0.0, 0.0])
    np.testing.assert_allclose(x_axis[:, 2], 0.0, atol=1e-12)  # stays horizontal
    z_axis = Rotation.from_quat(h).apply([0.0, 0.0, 1.0])
    np.testing.assert_allclose(z_axis, np.tile([0.0, 0.0, 1.0], (len(q), 1)), atol=1e-12)


def test_base_frame_errors_are_the_world_errors_rotated() -> None:
    rng = np.random.default_rng(1)
    n = 50
    q_meas = Rotation.random(n, random_state=2).as_quat()
    q_ref = (
        Rotation.from_rotvec(rng.normal(scale=0.05, size=(n, 3))) * Rotation.from_quat(q_meas)
    ).as_quat()
    args = [rng.normal(size=(n, 3)) for _ in range(6)]
    x_w, xd_w = tracking_errors(args[0], q_meas, args[1], q_ref, *args[2:], frame="world")
    x_b, xd_b = tracking_errors(args[0], q_meas, args[1], q_ref, *args[2:], frame="base")
    rot = Rotation.from_quat(q_meas)
    np.testing.assert_allclose(x_b[:, :3], rot.apply(x_w[:, :3], inverse=True), atol=1e-12)
    np.testing.assert_allclose(xd_b[:, 3:], rot.apply(xd_w[:, 3:], inverse=True), atol=1e-12)


def test_slerp_hits_samples_and_midpoints() -> None:
    t = np.array([0.0, 1.0, 2.0])
    q = Rotation.from_euler("Z", [[0.0], [0.4], [1.0]]).as_quat()
    out = rotations.slerp(t, q, np.array([0.0, 0.5, 1.0, 1.5, 2.0]))
    yaw = Rotation.from_quat(out).as_euler("ZYX")[:, 0]
    np.testing.assert_allclose(yaw, [0.0, 0.2, 0.4, 0.7, 1.0], atol=1e-12)


def test_angular_velocity_of_constant_rate_rotation() -> None:
    t = np.linspace(0.0, 1.0, 401)
    rate = np.array([0.3, -0.2, 0.5])
    q = Rotation.from_rotvec(t[:, None] * rate).as_quat()
    np.testing.assert_allclose(
        rotations.angular_velocity_world(t, q), np.tile(rate, (401, 1)), atol=1e-9
    )


def test_maxima_and_percentile() -> None:
    t = np.arange(6) * 0.5
    x = np.zeros((6, 6))
    x[:, 0] = [0.1, -0.5, 0.2, 0.3, -0.05, 0.0]
    xd = np.ones((6, 6))
    xd[3, 2] = -4.0
    m = error_maxima(t, x, xd)
    assert m.x0_max[0] == 0.5
    assert m.t_x0[0] == 0.5
    assert m.xdot0_max[2] == 4.0
    assert m.t_xdot0[2] == 1.5
    valid = np.array([True, False, True, True, True, True])
    assert error_maxima(t, x, xd, valid=valid).x0_max[0] == 0.3
    p = error_maxima(t, x, xd, percentile=50.0)
    assert p.x0_max[0] == np.percentile(np.abs(x[:, 0]), 50.0)
    assert p.t_x0[0] == 1.0  # |0.2| is the smallest sample at or above the median 0.15


def _random_quats(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4)) * rng.uniform(0.2, 5.0, size=(n, 1))  # not normalised
    q[::5, :3] *= 1e-5  # small angles (the Taylor branches)
    q[1::7] = [0.0, 0.0, 0.0, -1.0]  # identity with w < 0
    return q


def test_kernels_agree_with_scipy_rotation() -> None:
    n = 2000
    qa, qb = _random_quats(n, 1), _random_quats(n, 2)
    qb[::3] = qa[::3] * -2.0  # the same rotation: zero error
    v = np.random.default_rng(3).normal(size=(n, 3))
    ra, rb = Rotation.from_quat(qa), Rotation.from_quat(qb)
    np.testing.assert_allclose(
        rotations.orientation_error(qa, qb), (ra * rb.inv()).as_rotvec(), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(rotations.to_world(qa, v), ra.apply(v), rtol=0, atol=1e-13)
    np.testing.assert_allclose(
        rotations.to_body(qa, v), ra.apply(v, inverse=True), rtol=0, atol=1e-13
    )
    forward = ra.apply([1.0, 0.0, 0.0])
    want = Rotation.from_euler("Z", np.arctan2(forward[:, 1], forward[:, 0])[:, None])
    got = Rotation.from_quat(rotations.heading_only(qa))
    np.testing.assert_allclose((got * want.inv()).magnitude(), 0.0, atol=1e-12)


def test_slerp_agrees_with_scipy_slerp() -> None:
    from scipy.spatial.transform import Slerp

    rng = np.random.default_rng(4)
    t_src = np.cumsum(rng.uniform(0.001, 0.01, size=300))
    rotvecs = np.cumsum(rng.normal(scale=0.3, size=(300, 3)), axis=0)
    q = Rotation.from_rotvec(rotvecs).as_quat() * rng.choice([-1.0, 1.0], size=(300, 1))
    t_dst = np.sort(rng.uniform(t_src[0], t_src[-1], size=1000))
    t_dst[:20] = t_src[50:70]  # exact sample times
    t_dst.sort()
    want = Slerp(t_src, Rotation.from_quat(q))(t_dst)
    got = Rotation.from_quat(rotations.slerp(t_src, q, t_dst))
    np.testing.assert_allclose((got * want.inv()).magnitude(), 0.0, atol=1e-12)


def test_rotation_inputs_are_checked() -> None:
    good = np.array([[0.0, 0.0, 0.0, 1.0]] * 3)
    with pytest.raises(ValueError, match="zero or non-finite"):
        rotations.orientation_error(good, np.array([[0.0, 0.0, 0.0, 0.0]] * 3))
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        rotations.to_world(np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="within the samples"):
        rotations.slerp(np.array([0.0, 1.0, 2.0]), good, np.array([2.5]))
    with pytest.raises(ValueError, match="strictly increasing"):
        rotations.slerp(np.array([0.0, 1.0, 1.0]), good, np.array([0.5]))


@pytest.mark.parametrize("seed", range(6))
def test_maxima_are_numpys_argmax_of_the_valid_samples(seed: int) -> None:
    """The compiled pass picks what np.argmax(np.abs(x[valid])) picks: first maximum, first NaN."""
    rng = np.random.default_rng(seed)
    n = 200
    wide = rng.choice([-2.0, -1.0, 0.0, 1.0, 2.0, -0.0], size=(n, 7))  # many ties
    if seed % 2:
        wide[rng.integers(0, n, 5), rng.integers(0, 7, 5)] = np.nan
    x, xd = wide[:, :6], wide[:, 1:]  # strided views, as the callers may pass
    t = np.arange(n) * 0.01
    valid = rng.random(n) < 0.7
    m = error_maxima(t, x, xd, valid=valid)
    for got, got_t, series in ((m.x0_max, m.t_x0, x), (m.xdot0_max, m.t_xdot0, xd)):
        absolute = np.abs(series[valid])
        idx = np.argmax(absolute, axis=0)
        np.testing.assert_array_equal(got, absolute[idx, np.arange(6)])
        np.testing.assert_array_equal(got_t, t[valid][idx])
    assert m.samples == int(valid.sum())
    with pytest.raises(ValueError, match="no valid samples"):
        error_maxima(t, x, xd, valid=np.zeros(n, bool))


def _quaternion_pairs(seed: int, n: int = 5000) -> tuple[np.ndarray, np.ndarray]:
    """Pairs far apart, close (the series branch), opposite (w < 0) and unnormalised."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, 4)) * rng.uniform(0.1, 10.0, size=(n, 1))
    spread = rng.choice([1e-9, 1e-5, 1e-3, 0.3, 3.0], size=(n, 1))
    b = a + rng.normal(size=(n, 4)) * spread * np.abs(a).max(axis=1, keepdims=True)
    b[::7] *= -1.0
    return a, b


@pytest.mark.parametrize("seed", range(3))
def test_numpy_orientation_error_is_the_compiled_loop_to_rounding(seed: int) -> None:
    from impplan_cli.core.geometry import quaternions as qk

    wide_a, wide_b = (np.column_stack([q, q[:, :1]]) for q in _quaternion_pairs(seed))
    a, b = wide_a[:, :4], wide_b[:, :4]  # strided rows, as the aligned views are
    loop = np.empty((len(a), 3))
    qk.relative_log_into(np.ascontiguousarray(a), np.ascontiguousarray(b), loop)
    got = rotations.orientation_error(a, b)
    scale = np.linalg.norm(loop, axis=1, keepdims=True)
    assert np.all(np.abs(got - loop) <= 4 * np.finfo(float).eps * np.maximum(scale, 1e-300))


@pytest.mark.parametrize("inverse", [False, True])
def test_numpy_rotation_is_the_compiled_loop_bit_for_bit(inverse: bool) -> None:
    from impplan_cli.core.geometry import quaternions as qk

    q, _ = _quaternion_pairs(3)
    v = np.random.default_rng(4).normal(size=(len(q), 3)) * 5.0
    loop = np.empty((len(q), 3))
    qk.rotate_into(q, v, inverse, loop)
    got = rotations.to_body(q, v) if inverse else rotations.to_world(q, v)
    np.testing.assert_array_equal(got, loop)
