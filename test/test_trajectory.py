"""Point-to-point trajectories: profiles, synchronised pose moves, limits, limb references."""

import numpy as np
import pytest

from smc_stewart.core import rotations as rot
from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.kinematics import Pose, UnreachablePose, inverse_kinematics
from smc_stewart.core.params import ConfigError, load_params
from smc_stewart.core.trajectory import (
    PoseTrajectory,
    QuinticProfile,
    SigmoidProfile,
    TrajectoryLimits,
    limb_references,
)

PARAMS = load_params(('system', 'platform'))
GEOMETRY = PlatformGeometry.from_params(PARAMS)
LIMITS = TrajectoryLimits.from_params(PARAMS)
HOME = Pose.home(GEOMETRY)
PROFILES = [SigmoidProfile(1.0), SigmoidProfile(3.0), QuinticProfile()]


def _moved(dx=0.0, dy=0.0, dz=0.0, rpy=(0.0, 0.0, 0.0)):
    return Pose.from_rpy(HOME.position_m + [dx, dy, dz], rpy)


def _peak_norms(sample):
    return [
        float(np.max(np.linalg.norm(v, axis=-1)))
        for v in (
            sample.linear_velocity_m_s,
            sample.angular_velocity_rad_s,
            sample.linear_acceleration_m_s2,
            sample.angular_acceleration_rad_s2,
        )
    ]


def _within_limits(sample, slack=1e-6):
    limits = [
        LIMITS.max_velocity_m_s,
        LIMITS.max_angular_velocity_rad_s,
        LIMITS.max_acceleration_m_s2,
        LIMITS.max_angular_acceleration_rad_s2,
    ]
    return all(p <= lim * (1 + slack) for p, lim in zip(_peak_norms(sample), limits, strict=True))


@pytest.mark.parametrize('profile', PROFILES, ids=lambda p: f'{p.name}')
def test_profiles_go_from_zero_to_one_with_zero_end_derivatives(profile):
    s, s1, s2 = profile.evaluate(np.array([0.0, 1.0]))
    np.testing.assert_array_equal(s, [0.0, 1.0])
    np.testing.assert_allclose(s1, 0.0, atol=1e-12)
    np.testing.assert_allclose(s2, 0.0, atol=1e-12)
    tau = np.linspace(0, 1, 1001)
    s, _, _ = profile.evaluate(tau)
    assert np.all(np.diff(s) >= 0)
    np.testing.assert_allclose(s + s[::-1], 1.0, atol=1e-15)  # point symmetric about 1/2


@pytest.mark.parametrize('profile', PROFILES, ids=lambda p: f'{p.name}')
def test_profile_derivatives_match_finite_differences(profile):
    tau, h = np.linspace(0.01, 0.99, 99), 1e-6
    s, s1, s2 = profile.evaluate(tau)
    sp, s1p, _ = profile.evaluate(tau + h)
    sm, s1m, _ = profile.evaluate(tau - h)
    np.testing.assert_allclose(s1, (sp - sm) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(s2, (s1p - s1m) / (2 * h), atol=1e-5)


def test_profile_peaks_are_the_known_values():
    quintic = QuinticProfile()
    assert quintic.peak_velocity == 15 / 8
    assert quintic.peak_acceleration == pytest.approx(10 / np.sqrt(3))
    assert SigmoidProfile(1.0).peak_velocity == pytest.approx(2.0, rel=1e-9)  # 2k at tau = 1/2
    assert SigmoidProfile(2.0).peak_velocity == pytest.approx(4.0, rel=1e-9)


def test_sigmoid_is_flat_at_its_ends_beyond_any_polynomial():
    s, s1, s2 = SigmoidProfile(1.0).evaluate(np.array([1e-3, 0.02]))
    assert s[0] == 0.0 and s1[0] == 0.0  # exp(-1000) underflows: exactly at rest
    assert 0 < s[1] < 1e-20


@pytest.mark.parametrize('steepness', [0.0, -1.0, float('nan')])
def test_bad_sigmoid_steepness_is_refused(steepness):
    with pytest.raises(ValueError, match='sigmoid steepness'):
        SigmoidProfile(steepness)


def test_velocity_limited_move_reaches_exactly_the_speed_limit():
    traj = PoseTrajectory.plan(HOME, _moved(dx=0.02), LIMITS, profile='quintic')
    assert traj.duration_s == pytest.approx(0.02 * 15 / 8 / LIMITS.max_velocity_m_s, abs=1e-3)
    peaks = _peak_norms(traj.sample(np.linspace(0, traj.duration_s, 2001)))
    assert peaks[0] == pytest.approx(LIMITS.max_velocity_m_s, rel=1e-3)
    assert peaks[0] <= LIMITS.max_velocity_m_s


def test_short_move_is_stretched_by_the_acceleration_limit():
    traj = PoseTrajectory.plan(HOME, _moved(dx=50e-6), LIMITS, profile='quintic')
    expected = np.sqrt(50e-6 * 10 / np.sqrt(3) / LIMITS.max_acceleration_m_s2)
    assert traj.duration_s == pytest.approx(max(expected, LIMITS.min_duration_s), abs=1e-3)
    assert _within_limits(traj.sample(np.linspace(0, traj.duration_s, 2001)))


def test_rotation_limited_move_honours_the_angular_limits():
    goal = _moved(rpy=(0.0, 0.0, 0.04))
    traj = PoseTrajectory.plan(HOME, goal, LIMITS)
    sample = traj.sample(np.linspace(0, traj.duration_s, 4001))
    peaks = _peak_norms(sample)
    assert peaks[1] == pytest.approx(LIMITS.max_angular_velocity_rad_s, rel=2e-3)
    assert _within_limits(sample)


def test_duration_is_a_whole_number_of_loop_periods_and_samples_land_on_the_goal():
    traj = PoseTrajectory.plan(HOME, _moved(dx=0.0013, dy=-0.0007), LIMITS)
    periods = traj.duration_s * LIMITS.rate_hz
    assert periods == pytest.approx(round(periods), abs=1e-9)
    times = traj.sample_times(LIMITS.rate_hz)
    np.testing.assert_allclose(np.diff(times), 1e-3, rtol=1e-9)
    end = traj.sample(times[-1])
    np.testing.assert_allclose(end.position_m, traj.goal.position_m, atol=1e-15)
    np.testing.assert_allclose(end.linear_velocity_m_s, 0.0, atol=1e-15)


def test_move_to_the_current_pose_takes_the_minimum_duration():
    traj = PoseTrajectory.plan(HOME, HOME, LIMITS)
    assert traj.duration_s == pytest.approx(LIMITS.min_duration_s)
    np.testing.assert_allclose(traj.sample(0.05).position_m, HOME.position_m)


def test_all_six_coordinates_are_synchronised_on_a_straight_line():
    goal = _moved(dx=0.004, dy=-0.002, dz=0.001, rpy=(0.01, -0.02, 0.015))
    traj = PoseTrajectory.plan(HOME, goal, LIMITS)
    sample = traj.sample(np.linspace(0, traj.duration_s, 101))
    progress_p = (sample.position_m - HOME.position_m) / (goal.position_m - HOME.position_m)
    r_goal = rot.matrix_to_rotvec(goal.rotation)
    progress_r = rot.matrix_to_rotvec(sample.rotation) / r_goal
    np.testing.assert_allclose(progress_p, progress_p[:, :1] * np.ones(3), atol=1e-12)
    np.testing.assert_allclose(progress_r, progress_p, atol=1e-9)
    np.testing.assert_allclose(sample.rotation[-1], goal.rotation, atol=1e-15)


def test_angular_velocity_and_acceleration_match_finite_differences():
    start = _moved(dx=0.001, rpy=(0.2, -0.1, 0.3))
    goal = _moved(dx=-0.002, rpy=(-0.1, 0.2, -0.2))
    traj = PoseTrajectory.plan(start, goal, LIMITS, start_velocity=[0.001, 0, 0, 0.01, -0.02, 0.01])
    t, h = np.linspace(0.2, traj.duration_s - 0.2, 9), 1e-5
    now, plus, minus = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
    W = (plus.rotation - minus.rotation) / (2 * h) @ np.swapaxes(now.rotation, -1, -2)
    omega = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=-1)
    np.testing.assert_allclose(omega, now.angular_velocity_rad_s, atol=1e-9)
    alpha = (plus.angular_velocity_rad_s - minus.angular_velocity_rad_s) / (2 * h)
    np.testing.assert_allclose(alpha, now.angular_acceleration_rad_s2, atol=1e-8)
    accel = (plus.linear_velocity_m_s - minus.linear_velocity_m_s) / (2 * h)
    np.testing.assert_allclose(accel, now.linear_acceleration_m_s2, atol=1e-10)


@pytest.mark.parametrize('profile', ['sigmoid', 'quintic'])
def test_replanning_mid_move_keeps_pose_velocity_and_acceleration_continuous(profile):
    first = PoseTrajectory.plan(HOME, _moved(dx=0.01, rpy=(0, 0, 0.02)), LIMITS, profile=profile)
    switch = 0.4 * first.duration_s
    second = first.replan(switch, _moved(dy=-0.005, rpy=(0.01, 0, 0)), LIMITS)
    before, after = first.sample(switch), second.sample(0.0)
    np.testing.assert_allclose(after.position_m, before.position_m, atol=1e-15)
    np.testing.assert_allclose(after.rotation, before.rotation, atol=1e-15)
    np.testing.assert_allclose(after.twist, before.twist, atol=1e-15)
    np.testing.assert_allclose(
        after.linear_acceleration_m_s2, before.linear_acceleration_m_s2, atol=1e-15
    )
    np.testing.assert_allclose(
        after.angular_acceleration_rad_s2, before.angular_acceleration_rad_s2, atol=1e-14
    )
    assert second.within_limits
    assert _within_limits(second.sample(np.linspace(0, second.duration_s, 3001)), slack=1e-3)
    # And no longer than needed: the same move (same start state) 2 % faster breaks a limit.
    faster = PoseTrajectory(
        second.start,
        second.goal,
        0.98 * second.duration_s,
        second.profile,
        before.twist,
        np.concatenate([before.linear_acceleration_m_s2, before.angular_acceleration_rad_s2]),
    )
    assert not _within_limits(faster.sample(np.linspace(0, faster.duration_s, 3001)), slack=0.0)
    end = second.sample(second.duration_s)
    np.testing.assert_allclose(end.position_m, second.goal.position_m, atol=1e-15)
    np.testing.assert_allclose(end.twist, 0.0, atol=1e-15)


def test_a_start_faster_than_the_limits_is_flagged():
    traj = PoseTrajectory.plan(HOME, _moved(dx=0.001), LIMITS, start_velocity=[0.05, 0, 0, 0, 0, 0])
    assert not traj.within_limits
    np.testing.assert_allclose(traj.sample(0.0).linear_velocity_m_s, [0.05, 0, 0])


def _elongation_smoothness(goal):
    traj = PoseTrajectory.plan(HOME, goal, LIMITS)
    times = traj.sample_times(LIMITS.rate_hz)
    elongations, rates = limb_references(GEOMETRY, traj.sample(times))
    return traj, times, elongations, rates


@pytest.mark.parametrize(
    ('dx', 'dy'),
    [(0.020, 0.0), (0.010, 0.010)],
    ids=['thesis fig 6.4-6.6: 20 mm in x', 'thesis fig 6.8-6.10: 10 mm in x and y'],
)
def test_thesis_trajectories_give_smooth_limb_elongations(dx, dy):
    goal = _moved(dx=dx, dy=dy)
    traj, times, elongations, rates = _elongation_smoothness(goal)
    # Ends: from home to the goal's inverse kinematics, at rest.
    np.testing.assert_allclose(elongations[0], 0.0, atol=1e-16)
    ik = inverse_kinematics(GEOMETRY, goal.position_m, goal.rotation)
    np.testing.assert_allclose(elongations[-1], ik.elongations_m, atol=1e-15)
    np.testing.assert_allclose(rates[[0, -1]], 0.0, atol=1e-15)
    # Rates from the Jacobian are the time derivative of the elongations.
    numeric = np.gradient(elongations, times, axis=0)
    np.testing.assert_allclose(rates[1:-1], numeric[1:-1], atol=1e-9)
    # No step in the elongation acceleration: between 1 ms samples it changes by under 1 %
    # of its peak (a trapezoidal velocity profile would jump by 100 %), and it starts and
    # ends at zero.
    accel = np.diff(elongations, 2, axis=0) * LIMITS.rate_hz**2
    peak = np.max(np.abs(accel))
    assert np.max(np.abs(np.diff(accel, axis=0))) < 0.01 * peak
    assert np.max(np.abs(accel[[0, -1]])) < 1e-6 * peak
    assert np.all(np.abs(elongations) < GEOMETRY.max_elongation_m)


def test_limb_references_refuse_an_unreachable_sample_naming_its_time():
    traj = PoseTrajectory.plan(HOME, _moved(dx=0.05), LIMITS)
    sample = traj.sample(traj.sample_times(100.0))
    with pytest.raises(UnreachablePose, match=r'trajectory sample at t = \d.*limb 5 elongation'):
        limb_references(GEOMETRY, sample)
    elongations, _ = limb_references(GEOMETRY, sample, check=False)
    assert elongations.shape == (sample.time_s.size, 6)


def test_single_sample_limb_references():
    traj = PoseTrajectory.plan(HOME, _moved(dx=0.001), LIMITS)
    elongations, rates = limb_references(GEOMETRY, traj.sample(0.5 * traj.duration_s))
    assert elongations.shape == (6,) and rates.shape == (6,)
    assert np.any(rates != 0)


def test_invalid_plans_are_refused():
    with pytest.raises(ValueError, match='start must be a single pose'):
        PoseTrajectory.plan(Pose(np.zeros((2, 3)), np.eye(3)), HOME, LIMITS)
    with pytest.raises(ValueError, match='goal pose is invalid: position is not finite'):
        PoseTrajectory.plan(HOME, Pose([0, 0, np.nan], np.eye(3)), LIMITS)
    with pytest.raises(ValueError, match='goal pose is invalid: rotation matrix is not orth'):
        PoseTrajectory.plan(HOME, Pose([0, 0, 0.3], 2 * np.eye(3)), LIMITS)
    with pytest.raises(ValueError, match='start_velocity must be 6 finite numbers'):
        PoseTrajectory.plan(HOME, HOME, LIMITS, start_velocity=[0, 0, 0])
    with pytest.raises(ValueError, match="unknown profile 'cubic'"):
        PoseTrajectory.plan(HOME, HOME, LIMITS, profile='cubic')


def test_limits_are_read_from_config():
    assert LIMITS.rate_hz == 1000.0
    assert LIMITS.profile == 'sigmoid'
    assert LIMITS.max_velocity_m_s == 0.005
    assert LIMITS.period_s == 1e-3


@pytest.mark.parametrize(
    ('key', 'value', 'match'),
    [
        ('trajectory.max_velocity_m_s', 0.0, "'trajectory.max_velocity_m_s' = 0.0: must be > 0"),
        ('trajectory.max_angular_acceleration_rad_s2', -1.0, 'must be > 0'),
        ('trajectory.profile', 'cubic', "must be one of \\['sigmoid', 'quintic'\\]"),
        ('trajectory.min_duration_s', -0.1, 'must be >= 0'),
        ('trajectory.sigmoid_steepness', 'steep', 'must be a number'),
        ('rate_hz', 0, "'rate_hz' = 0.0: must be > 0"),
    ],
)
def test_invalid_trajectory_parameters_are_refused(key, value, match):
    with pytest.raises(ConfigError, match=match):
        TrajectoryLimits.from_params(dict(PARAMS, **{key: value}))


def test_missing_trajectory_parameter_is_named():
    params = {k: v for k, v in PARAMS.items() if k != 'trajectory.max_acceleration_m_s2'}
    with pytest.raises(ConfigError, match="missing parameter 'trajectory.max_acceleration_m_s2'"):
        TrajectoryLimits.from_params(params)


def test_direct_construction_validates_too():
    with pytest.raises(ConfigError, match="'max_velocity_m_s' = -1.0"):
        TrajectoryLimits(max_velocity_m_s=-1.0)
    with pytest.raises(ConfigError, match="'profile' = 'linear'"):
        TrajectoryLimits(profile='linear')
