"""Forward kinematics: Newton-Raphson on the six length equations, seeded by a pose."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smc_stewart.core import rotations as rot
from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.kinematics import (
    FkResult,
    ForwardKinematicsError,
    Pose,
    forward_kinematics,
    limb_lengths,
)

GEOMETRY = PlatformGeometry.default()
HOME = GEOMETRY.home_position_m

# The figure box of the README: +/-10 mm and +/-3 deg around home.
offsets = st.tuples(*[st.floats(-0.010, 0.010)] * 3).map(np.array)
tilts = st.tuples(*[st.floats(-np.deg2rad(3), np.deg2rad(3))] * 3).map(np.array)


def _orientation_error(R, R_ref):
    return float(np.linalg.norm(rot.matrix_to_rotvec(R.T @ R_ref)))


@given(offsets, tilts)
def test_ik_fk_round_trip_from_home_is_exact_within_six_iterations(offset, rpy):
    p, R = HOME + offset, rot.rpy_to_matrix(rpy)
    result = forward_kinematics(GEOMETRY, limb_lengths(GEOMETRY, p, R))
    assert np.max(np.abs(result.position_m - p)) < 1e-12
    assert _orientation_error(result.rotation, R) < 1e-12
    assert result.iterations <= 6
    assert result.residual_m <= 1e-14


@given(offsets, tilts, st.tuples(*[st.floats(-1, 1)] * 6).map(np.array))
def test_fk_seeded_by_the_previous_1khz_sample_needs_at_most_two_iterations(offset, rpy, dir_):
    # Previous sample 1 ms earlier at up to 10 mm/s and 0.1 rad/s (twice the default limits).
    p, R = HOME + offset, rot.rpy_to_matrix(rpy)
    direction = dir_ / max(np.linalg.norm(dir_), 1e-9)
    seed = Pose(p - 1e-5 * direction[:3], rot.rotvec_to_matrix(-1e-4 * direction[3:]) @ R)
    result = forward_kinematics(GEOMETRY, limb_lengths(GEOMETRY, p, R), seed=seed)
    assert result.iterations <= 2
    assert np.max(np.abs(result.position_m - p)) < 1e-12


def test_seed_at_the_solution_needs_no_iteration():
    p, R = HOME + [0.001, 0.002, -0.001], rot.rpy_to_matrix([0.01, 0, 0])
    result = forward_kinematics(GEOMETRY, limb_lengths(GEOMETRY, p, R), seed=Pose(p, R))
    assert result.iterations == 0
    np.testing.assert_array_equal(result.position_m, p)


def test_home_lengths_give_the_home_pose():
    result = forward_kinematics(GEOMETRY, GEOMETRY.home_lengths_m)
    np.testing.assert_allclose(result.position_m, HOME, atol=1e-15)
    np.testing.assert_allclose(result.quaternion_xyzw, [0, 0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(result.rpy_rad, 0, atol=1e-15)
    assert isinstance(result.iterations, int)


def test_batch_fk_equals_single_calls():
    rng = np.random.default_rng(2)
    p = HOME + rng.uniform(-0.01, 0.01, (2, 4, 3))
    R = rot.rpy_to_matrix(rng.uniform(-0.05, 0.05, (2, 4, 3)))
    batch = forward_kinematics(GEOMETRY, limb_lengths(GEOMETRY, p, R))
    assert batch.position_m.shape == (2, 4, 3)
    assert batch.iterations.shape == (2, 4)
    for k in [(0, 0), (1, 3)]:
        single = forward_kinematics(GEOMETRY, limb_lengths(GEOMETRY, p[k], R[k]))
        np.testing.assert_allclose(batch.position_m[k], single.position_m, atol=1e-15)
        np.testing.assert_allclose(batch.rotation[k], single.rotation, atol=1e-14)
        assert batch.iterations[k] == single.iterations


def test_result_pose_seeds_the_next_call():
    p, R = HOME + [0.003, 0, 0], np.eye(3)
    first = forward_kinematics(GEOMETRY, limb_lengths(GEOMETRY, p, R))
    assert isinstance(first, FkResult)
    again = forward_kinematics(GEOMETRY, limb_lengths(GEOMETRY, p, R), seed=first.pose)
    assert again.iterations == 0


def test_impossible_lengths_fail_clearly():
    # Limbs far too short to reach from the base to the platform plane: no real solution.
    with pytest.raises(ForwardKinematicsError, match='forward kinematics'):
        forward_kinematics(GEOMETRY, [0.05, 0.5, 0.05, 0.5, 0.05, 0.5])


def test_too_few_iterations_fail_naming_the_residual_and_tolerance():
    lengths = limb_lengths(GEOMETRY, HOME + [0.01, 0, 0], np.eye(3))
    with pytest.raises(ForwardKinematicsError, match=r'did not converge in 1 iterations.*residual'):
        forward_kinematics(GEOMETRY, lengths, max_iterations=1)
    with pytest.raises(ForwardKinematicsError, match='did not converge in 1 iterations'):
        forward_kinematics(GEOMETRY, np.stack([lengths, lengths]), max_iterations=1)


def test_a_seed_below_the_base_converging_to_the_mirror_pose_is_refused():
    mirror = Pose([0, 0, -0.3], np.eye(3))
    with pytest.raises(ForwardKinematicsError, match='mirrored assembly below the base'):
        forward_kinematics(GEOMETRY, GEOMETRY.home_lengths_m, seed=mirror)


@pytest.mark.parametrize(
    ('lengths', 'match'),
    [
        ([0.3] * 5, r'must have shape \(\.\.\., 6\)'),
        ([0.3] * 5 + [np.nan], 'must be finite and positive'),
        ([0.3] * 5 + [-0.3], 'must be finite and positive'),
        ([0.3] * 5 + [0.0], 'must be finite and positive'),
    ],
)
def test_invalid_lengths_are_refused(lengths, match):
    with pytest.raises(ValueError, match=match):
        forward_kinematics(GEOMETRY, lengths)


def test_non_positive_tolerance_is_refused():
    with pytest.raises(ValueError, match='tol_m = 0.0: must be > 0'):
        forward_kinematics(GEOMETRY, GEOMETRY.home_lengths_m, tol_m=0.0)
