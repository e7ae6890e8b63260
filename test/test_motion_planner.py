"""The trajectory node's core: setpoint refusals with reasons, schedule, smooth re-planning."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smc_stewart.core.kinematics import Pose
from smc_stewart.core.motion_planner import MotionPlanner, RejectedSetpoint
from smc_stewart.core.params import load_params

IDENTITY_Q = (0.0, 0.0, 0.0, 1.0)
RATE_HZ = 1000.0


@pytest.fixture
def planner() -> MotionPlanner:
    return MotionPlanner.from_params(load_params(['system', 'platform', 'trajectory']))


def _run(planner, t0, t1):
    """References from t0 to t1 (s) at the loop rate."""
    times = np.arange(int(round(t0 * RATE_HZ)), int(round(t1 * RATE_HZ))) / RATE_HZ
    return [planner.step(t)[0] for t in times]


def _home(planner):
    return planner.geometry.home_position_m


def test_at_rest_the_reference_is_home_with_zero_elongations(planner):
    ref = _run(planner, 0.0, 0.01)[-1]
    np.testing.assert_allclose(ref.sample.position_m, _home(planner))
    np.testing.assert_allclose(ref.elongations_m, 0.0, atol=1e-15)
    np.testing.assert_allclose(ref.elongation_rates_m_s, 0.0, atol=1e-15)


@pytest.mark.parametrize(
    ('position', 'quaternion', 'frame', 'reason'),
    [
        ([np.nan, 0.0, 0.3], IDENTITY_Q, 'base', 'not finite'),
        ([0.0, 0.0, np.inf], IDENTITY_Q, 'base', 'not finite'),
        ([0.0, 0.0, 0.3], (0.0, 0.0, 0.0, 2.0), 'base', 'norm'),
        ([0.0, 0.0, 0.3], (0.0, 0.0, 0.0, 0.0), 'base', 'norm'),
        ([0.0, 0.0, 0.3], (np.nan, 0.0, 0.0, 1.0), 'base', 'not finite'),
        ([0.0, 0.0, 0.3], IDENTITY_Q, 'world', "frame_id is 'world'"),
        ([0.0, 0.0, 0.3], IDENTITY_Q, '', 'frame_id is empty'),
        ([0.05, 0.0, 0.3], IDENTITY_Q, 'base', r'goal unreachable: .*limb \d'),
        ([0.0, 0.0, 0.35], IDENTITY_Q, 'base', 'goal unreachable'),
    ],
)
def test_bad_setpoint_is_refused_with_reason_and_changes_nothing(
    planner, position, quaternion, frame, reason
):
    _run(planner, 0.0, 0.005)
    with pytest.raises(RejectedSetpoint, match=reason):
        planner.submit(position, quaternion, frame, start_time_s=-1.0)
    assert planner.rejected == 1 and planner.accepted == 0
    ref = _run(planner, 0.005, 0.05)[-1]
    np.testing.assert_allclose(ref.sample.position_m, _home(planner))


def test_wall_clock_stamp_on_a_simulated_clock_is_refused(planner):
    with pytest.raises(RejectedSetpoint, match='ahead of the clock'):
        planner.submit(_home(planner), IDENTITY_Q, 'base', start_time_s=1.7e9)


def test_accepted_move_reaches_the_goal_at_rest(planner):
    goal = _home(planner) + [1e-4, 0.0, 0.0]
    verdict = planner.submit(goal, IDENTITY_Q, 'base', start_time_s=-1.0)
    assert verdict.startswith('moving')
    refs = _run(planner, 0.0, 1.0)
    np.testing.assert_allclose(refs[-1].sample.position_m, goal, atol=1e-15)
    np.testing.assert_allclose(refs[-1].elongation_rates_m_s, 0.0, atol=1e-12)


def test_scheduled_setpoint_starts_exactly_at_its_time(planner):
    goal = _home(planner) + [5e-5, 0.0, 0.0]
    assert planner.submit(goal, IDENTITY_Q, 'base', start_time_s=0.2).startswith('scheduled')
    refs = _run(planner, 0.0, 0.25)
    before = [r for r in refs if r.time_s <= 0.2]
    after = [r for r in refs if r.time_s > 0.2]
    assert all(np.allclose(r.sample.position_m, _home(planner)) for r in before)
    assert after[-1].sample.position_m[0] > _home(planner)[0]


def test_new_setpoint_during_a_move_replans_without_a_velocity_step(planner):
    planner.submit(_home(planner) + [2e-4, 0.0, 0.0], IDENTITY_Q, 'base', start_time_s=-1.0)
    refs = _run(planner, 0.0, 0.05)
    planner.submit(_home(planner) + [-1e-4, 1e-4, 0.0], IDENTITY_Q, 'base', start_time_s=-1.0)
    refs += _run(planner, 0.05, 0.2)
    rates = np.array([r.elongation_rates_m_s for r in refs])
    accel = np.diff(rates, axis=0) * RATE_HZ
    # Continuous acceleration: the elongation-rate increments stay as small across the
    # re-plan as within a move (no jump in velocity).
    step_at_replan = np.abs(np.diff(rates, axis=0))[49]
    assert np.all(step_at_replan <= 3 * np.abs(np.diff(rates, axis=0))[40:48].max() + 1e-9)
    assert np.all(np.isfinite(accel))


def test_hold_at_drops_the_plan_and_the_schedule(planner):
    planner.submit(_home(planner) + [2e-4, 0.0, 0.0], IDENTITY_Q, 'base', start_time_s=-1.0)
    planner.submit(_home(planner), IDENTITY_Q, 'base', start_time_s=5.0)
    _run(planner, 0.0, 0.1)
    measured = Pose(_home(planner) + [3e-5, 0.0, 0.0], np.eye(3))
    planner.hold_at(measured, planner.now_s)
    assert planner.queued == 0 and not planner.moving
    ref = _run(planner, 0.1, 0.2)[-1]
    np.testing.assert_allclose(ref.sample.position_m, measured.position_m)


def test_full_schedule_is_refused(planner):
    small = MotionPlanner(planner.geometry, planner.limits, max_queue=2)
    for k in range(2):
        small.submit(_home(planner), IDENTITY_Q, 'base', start_time_s=1.0 + k)
    with pytest.raises(RejectedSetpoint, match='schedule full'):
        small.submit(_home(planner), IDENTITY_Q, 'base', start_time_s=9.0)


_any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
_near_home = st.floats(-0.03, 0.03)


@given(
    position=st.tuples(_near_home, _near_home, st.floats(0.25, 0.35))
    | st.tuples(*[_any_float] * 3),
    quaternion=st.tuples(*[_any_float] * 4) | st.tuples(*[st.floats(-1, 1)] * 4),
    frame=st.sampled_from(['base', 'world', '', 'base ']),
    start=_any_float,
)
def test_any_setpoint_is_either_accepted_or_refused_with_a_reason(
    position, quaternion, frame, start
):
    """Nothing a user sends may raise anything but RejectedSetpoint, or corrupt the reference."""
    planner = MotionPlanner.from_params(load_params(['system', 'platform', 'trajectory']))
    try:
        planner.submit(position, quaternion, frame, start_time_s=start)
    except RejectedSetpoint as exc:
        assert exc.reason
    ref, _ = planner.step(0.001)
    assert np.all(np.isfinite(ref.elongations_m))
    assert np.all(np.isfinite(ref.sample.position_m))
