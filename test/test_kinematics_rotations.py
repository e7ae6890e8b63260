"""Rotation conventions: quaternion (x, y, z, w), REP-103 rpy, thesis ZYZ (6.35), SO(3) maps."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from smc_stewart.core import rotations as rot

angle = st.floats(-np.pi, np.pi, allow_nan=False)
triples = st.tuples(angle, st.floats(-1.5, 1.5), angle).map(np.array)
quaternions = (
    arrays(float, 4, elements=st.floats(-1, 1))
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: q / np.linalg.norm(q))
)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@given(triples)
def test_rpy_is_rz_yaw_ry_pitch_rx_roll_per_rep103(rpy):
    roll, pitch, yaw = rpy
    expected = _rz(yaw) @ _ry(pitch) @ _rx(roll)
    np.testing.assert_allclose(rot.rpy_to_matrix(rpy), expected, atol=1e-15)


@given(triples)
def test_rpy_quaternion_and_matrix_conventions_agree(rpy):
    q = rot.rpy_to_quaternion(rpy)
    np.testing.assert_allclose(rot.quaternion_to_matrix(q), rot.rpy_to_matrix(rpy), atol=1e-14)
    np.testing.assert_allclose(rot.quaternion_to_rpy(q), rpy, atol=1e-9)


@given(triples)
def test_matrix_to_rpy_inverts_rpy_to_matrix(rpy):
    np.testing.assert_allclose(rot.matrix_to_rpy(rot.rpy_to_matrix(rpy)), rpy, atol=1e-9)


@given(quaternions)
def test_quaternion_matrix_round_trip_keeps_w_non_negative(q):
    back = rot.matrix_to_quaternion(rot.quaternion_to_matrix(q))
    expected = q if q[3] >= 0 else -q
    assert back[3] >= 0
    if abs(q[3]) > 1e-9:  # at w = 0 both signs are the canonical choice
        np.testing.assert_allclose(back, expected, atol=1e-12)
    np.testing.assert_allclose(
        rot.quaternion_to_matrix(back), rot.quaternion_to_matrix(q), atol=1e-14
    )


def test_quaternion_of_a_yaw_rotation_is_the_textbook_value():
    q = rot.rpy_to_quaternion([0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(q, [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-15)


@given(st.tuples(angle, st.floats(0.01, np.pi - 0.01), angle).map(np.array))
def test_zyz_matches_thesis_eq_6_35_and_round_trips(zyz):
    phi, theta, psi = zyz
    c, s = np.cos, np.sin
    cf, ct, cp, sf, st_, sp = c(phi), c(theta), c(psi), s(phi), s(theta), s(psi)
    eq_6_35 = np.array(
        [
            [cf * ct * cp - sf * sp, -cf * ct * sp - sf * cp, cf * st_],
            [sf * ct * cp + cf * sp, -sf * ct * sp + cf * cp, sf * st_],
            [-st_ * cp, st_ * sp, ct],
        ]
    )
    R = rot.zyz_to_matrix(zyz)
    np.testing.assert_allclose(R, eq_6_35, atol=1e-15)
    np.testing.assert_allclose(rot.zyz_to_matrix(rot.matrix_to_zyz(R)), R, atol=1e-12)


def test_zyz_of_identity_is_defined_at_gimbal_lock():
    np.testing.assert_allclose(rot.matrix_to_zyz(np.eye(3)), [0, 0, 0])
    R = rot.zyz_to_matrix([0.3, 0.0, 0.2])  # only phi + psi = 0.5 is defined
    np.testing.assert_allclose(rot.zyz_to_matrix(rot.matrix_to_zyz(R)), R, atol=1e-15)


def test_rpy_at_gimbal_lock_reproduces_the_matrix():
    R = rot.rpy_to_matrix([0.2, np.pi / 2, 0.5])
    np.testing.assert_allclose(rot.rpy_to_matrix(rot.matrix_to_rpy(R)), R, atol=1e-12)


def test_conversions_are_vectorised_over_leading_axes():
    rng = np.random.default_rng(3)
    rpy = rng.uniform(-1, 1, (4, 5, 3))
    R = rot.rpy_to_matrix(rpy)
    assert R.shape == (4, 5, 3, 3)
    assert rot.matrix_to_quaternion(R).shape == (4, 5, 4)
    np.testing.assert_allclose(R[2, 3], rot.rpy_to_matrix(rpy[2, 3]))


@given(arrays(float, 3, elements=st.floats(-3.0, 3.0)))
def test_rotation_vector_exp_log_round_trip(r):
    R = rot.rotvec_to_matrix(r)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(rot.rotvec_to_matrix(rot.matrix_to_rotvec(R)), R, atol=1e-12)


def test_rotation_vector_is_accurate_for_tiny_angles():
    r = np.array([1e-10, -2e-10, 3e-10])
    np.testing.assert_allclose(rot.matrix_to_rotvec(rot.rotvec_to_matrix(r)), r, rtol=1e-9)


@given(
    arrays(float, 3, elements=st.floats(-2.0, 2.0)),
    arrays(float, 3, elements=st.floats(-1.0, 1.0)),
)
def test_right_jacobian_maps_rotation_vector_rate_to_body_angular_velocity(r, r_dot):
    h = 1e-6
    W = (
        rot.rotvec_to_matrix(r).T
        @ (rot.rotvec_to_matrix(r + h * r_dot) - rot.rotvec_to_matrix(r - h * r_dot))
        / (2 * h)
    )
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    np.testing.assert_allclose(omega, rot.right_jacobian(r) @ r_dot, atol=1e-8)


@pytest.mark.parametrize('scale', [1.0, 0.01, 1e-5])
def test_right_jacobian_derivative_matches_finite_differences(scale):
    rng = np.random.default_rng(7)
    r, rd, rdd = rng.normal(size=(3, 3)) * [[scale], [1], [1]]
    h = 1e-6

    def body_rate(t):
        return rot.right_jacobian(r + rd * t + 0.5 * rdd * t * t) @ (rd + rdd * t)

    numeric = (body_rate(h) - body_rate(-h)) / (2 * h)
    analytic = rot.right_jacobian(r) @ rdd + rot.right_jacobian_dot_times(r, rd)
    np.testing.assert_allclose(analytic, numeric, atol=1e-8)


def test_small_angle_series_agree_with_closed_forms_at_the_switch():
    below = rot._coefficients(np.array(rot._SMALL_ANGLE_RAD * (1 - 1e-12)))
    above = rot._coefficients(np.array(rot._SMALL_ANGLE_RAD))
    np.testing.assert_allclose(below, above, rtol=1e-11)


@pytest.mark.parametrize(
    ('q', 'match'),
    [
        ([0, 0, 0], 'must have 4 components'),
        ([0, 0, np.nan, 1], 'not finite'),
        ([0, 0, 0, 1.01], 'has norm 1.01'),
        ([0, 0, 0, 0], 'has norm 0'),
    ],
)
def test_bad_quaternions_are_explained(q, match):
    assert match in rot.quaternion_error(q)
    with pytest.raises(ValueError, match=match):
        rot.normalize_quaternion(q)


def test_a_float32_rounded_quaternion_is_accepted_and_normalised():
    q = np.array([0.1, 0.2, 0.3, 0.9273618495495703], dtype=np.float32)
    assert rot.quaternion_error(q) == ''
    assert abs(np.linalg.norm(rot.normalize_quaternion(q)) - 1) < 1e-15


@pytest.mark.parametrize(
    ('R', 'match'),
    [
        (np.eye(2), 'shape'),
        (np.full((3, 3), np.nan), 'not finite'),
        (2 * np.eye(3), 'not orthonormal'),
        (np.diag([1.0, 1.0, -1.0]), 'reflection'),
    ],
)
def test_bad_rotation_matrices_are_explained(R, match):
    assert match in rot.rotation_matrix_error(R)


@pytest.mark.parametrize('scale', [1.0, 0.01, 0.0])
def test_exp_with_rates_equals_the_separate_maps(scale):
    rng = np.random.default_rng(17)
    r, rd, rdd = rng.normal(size=(3, 5, 3)) * [[[scale]], [[1]], [[1]]]
    R, omega, alpha = rot.exp_with_rates(r, rd, rdd)
    np.testing.assert_allclose(R, rot.rotvec_to_matrix(r), atol=1e-15)
    Jr = rot.right_jacobian(r)
    np.testing.assert_allclose(omega, (Jr @ rd[..., None])[..., 0], atol=1e-15)
    expected = (Jr @ rdd[..., None])[..., 0] + rot.right_jacobian_dot_times(r, rd)
    np.testing.assert_allclose(alpha, expected, atol=1e-14)


@given(quaternions)
def test_one_matrix_takes_the_scalar_path_with_the_batch_result(q):
    R = rot.quaternion_to_matrix(q)
    single = rot.matrix_to_quaternion(R)  # (3, 3): the per-tick scalar code
    batch = rot.matrix_to_quaternion(R[None])[0]
    np.testing.assert_allclose(single, batch, atol=1e-15)
    assert single[3] >= 0.0
