"""Compiled plant, forward kinematics and planner sample against the readable reference.

Equality is relative: ``|a - b| <= 1e-12 max(|a|, |b|, tiny, 1e-2 range)``, with ``tiny`` the
scale below which a quantity is round-off of a larger one it is computed from (named at each
use) and ``range`` the quantity's largest magnitude over the run (a value below 1 % of it is a
sum or difference of values of that size and carries their round-off). Counters, iteration
counts and error messages must be identical.

Why not bit for bit: numpy's reference takes its exponentials and small dot products from
the CPU's SIMD and BLAS kernels (OpenBLAS picks its kernel for the CPU it runs on, numpy
uses other exp/log code with AVX-512), so its last bits depend on the machine; on the machine
they were written on both agreed bit for bit, on an AMD EPYC with AVX-512 the plant's nut velocity
differed by 5e-20 m/s (a few ulps of the run's 2e-5 m/s) where it crossed zero.
"""

from __future__ import annotations

import numpy as np
import pytest

from smc_stewart.core import compiled
from smc_stewart.core import rotations as rot
from smc_stewart.core.compiled import kinematics as ck
from smc_stewart.core.compiled.limb_plant import CompiledLimbPlant
from smc_stewart.core.dual_stage_limb import DualStageLimbPlant, make_limb_plant
from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.kinematics import (
    ForwardKinematicsError,
    Pose,
    PoseTracker,
    forward_kinematics,
    lengths_and_jacobian,
    limb_lengths,
)
from smc_stewart.core.motion_planner import MotionPlanner
from smc_stewart.core.params import load_params
from smc_stewart.core.sensors import NOISE_BLOCK
from smc_stewart.core.trajectory import (
    PoseTrajectory,
    SigmoidProfile,
    TrajectoryLimits,
    limb_references,
)

REL = 1e-12
RANGE_SHARE = 1e-2  # below this share of a quantity's range over the run: round-off of it
PERIOD_S = 1e-3
TICKS = 6000
GEOMETRY = PlatformGeometry.default()
HOME = GEOMETRY.home_position_m


def assert_close(name: str, a, b, tiny: float) -> None:
    """``|a - b| <= REL max(|a|, |b|, tiny, RANGE_SHARE max|b|)`` element by element (the
    maximum over all of ``b``: the run), naming the worst one."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f'{name}: shapes {a.shape} and {b.shape}'
    floor = max(tiny, RANGE_SHARE * float(np.max(np.abs(b), initial=0.0)))
    scale = np.maximum(np.maximum(np.abs(a), np.abs(b)), floor)
    excess = np.abs(a - b) / scale
    worst = np.unravel_index(np.argmax(excess), excess.shape) if excess.size else ()
    assert np.all(excess <= REL), (
        f'{name}: relative difference {excess[worst]:.3g} > {REL:g} at {worst}: '
        f'{a[worst]!r} against {b[worst]!r}'
    )


@pytest.fixture(scope='module', autouse=True)
def kernels_compiled():
    """Compile (or load from the cache) once for the module, not inside the first test."""
    compiled.warm_up()


# ---- plant ------------------------------------------------------------------------------


def _plant_params(contact: bool) -> dict:
    params = load_params(('system', 'limb'))
    params['plant.perturbation.mass_scale'] = [1.0, 1.3, 0.7, 1.0, 1.1, 0.9]
    params['plant.perturbation.friction_scale'] = [1.0, 0.5, 2.0, 1.2, 1.0, 0.8]
    params['plant.perturbation.piezo_gain_scale'] = [1.0, 1.1, 0.9, 1.0, 1.05, 0.95]
    if contact:
        params['plant.environment.stiffness_n_per_m'] = [0.0, 2e6, 0.0, 5e5, 1e6, 0.0]
        params['plant.environment.damping_n_s_per_m'] = [0.0, 50.0, 20.0, 0.0, 10.0, 0.0]
        params['plant.environment.contact_m'] = [0.0, 5e-6, -1e-3, 2e-3, 1e-5, 0.0]
    return params


def _commands(ticks: int):
    """Sigmoid ramps up and down with a ripple: currents (A) and voltages (V), (ticks, 6).

    Limbs 4 and 5 ask for more than the 0.3 A limit, limbs 3-5 run into their end stops,
    limbs 2 and 4 ask for voltages beyond 0-100 V.
    """
    t = np.arange(ticks)[:, None] * PERIOD_S
    s = SigmoidProfile().evaluate
    pulse = s((t - 0.2) / 1.0)[0] - s((t - 3.0) / 1.5)[0]
    amps = np.array([0.05, -0.12, 0.25, 0.4, -0.6, 0.3])
    current = amps * pulse + 0.01 * np.sin(2 * np.pi * 2.0 * t + np.arange(6))
    base = np.array([10.0, 20.0, -10.0, 0.0, 30.0, 5.0])
    swing = np.array([80.0, 60.0, 90.0, 130.0, 50.0, 40.0])
    bump = s((t - 0.5) / 0.8)[0] - s((t - 4.0) / 0.8)[0]
    voltage = base + swing * bump + 5.0 * np.sin(2 * np.pi * 3.0 * t)
    return current, voltage


_TRUE = (
    'macro_position_m',
    'macro_velocity_m_s',
    'piezo_extension_m',
    'tip_position_m',
    'friction_force_n',
    'hysteresis_voltage_v',
    'applied_current_a',
    'applied_voltage_v',
)
# Scale below which a value is round-off of the state it comes from: nut and tip positions
# (mm, around zero at the start), piezo extension (um, from 0 at 0 V), velocities, forces,
# hysteresis voltage (V), commands.
_TINY = {
    'macro_position_m': 1e-9,
    'macro_velocity_m_s': 1e-9,
    'piezo_extension_m': 1e-9,
    'tip_position_m': 1e-9,
    'friction_force_n': 1e-6,
    'hysteresis_voltage_v': 1e-6,
    'applied_current_a': 1e-12,
    'applied_voltage_v': 1e-12,
}


def _run_plant(plant, current, voltage):
    """Every true and measured quantity at every tick, (ticks, 6) each, and the counters."""
    out = {name: [] for name in (*_TRUE, 'encoder', 'tip_sensor')}
    for k in range(current.shape[0]):
        force = None if k % 3 == 0 else 2.0 * np.cos(0.01 * k + np.arange(6))
        plant.step(current[k], voltage[k], force)
        for name in _TRUE:
            out[name].append(getattr(plant, name))
        macro, tip = plant.measure()
        out['encoder'].append(macro)
        out['tip_sensor'].append(tip)
    counters = {
        name: getattr(plant, name).copy()
        for name in ('end_stop_hits', 'current_clip_count', 'voltage_clip_count')
    }
    return {name: np.array(v) for name, v in out.items()}, counters


def _quantised_equal(name, ref, got, true_value, resolution):
    """Readings equal, except by one step where the true value is within 1e-12 of a boundary."""
    differ = ref != got
    if not np.any(differ):
        return 0
    steps = np.abs(ref[differ] - got[differ]) / resolution
    ratio = true_value[differ] / resolution
    boundary = np.floor(ratio) if name == 'encoder' else np.floor(ratio) + 0.5
    near = np.abs(ratio - boundary) <= REL * np.maximum(np.abs(ratio), 1.0)
    assert np.all(np.isclose(steps, 1.0) & near), f'{name}: readings differ away from a boundary'
    return int(np.count_nonzero(differ))


@pytest.mark.parametrize('contact', [False, True], ids=['free', 'contact'])
def test_compiled_plant_equals_the_reference_over_a_long_run(contact):
    params = _plant_params(contact)
    current, voltage = _commands(TICKS)
    ref_plant = DualStageLimbPlant.from_params(params, 6, PERIOD_S, seed=7)
    got_plant = CompiledLimbPlant.from_params(params, 6, PERIOD_S, seed=7)
    ref, ref_counts = _run_plant(ref_plant, current, voltage)
    got, got_counts = _run_plant(got_plant, current, voltage)
    for name in _TRUE:
        assert_close(name, ref[name], got[name], _TINY[name])
    for name, counts in ref_counts.items():
        np.testing.assert_array_equal(got_counts[name], counts, err_msg=name)
        assert got_counts[name].dtype == counts.dtype
    # the run exercises what it claims to
    assert np.count_nonzero(ref_counts['end_stop_hits']) >= 2
    assert np.count_nonzero(ref_counts['current_clip_count']) >= 2
    assert np.count_nonzero(ref_counts['voltage_clip_count']) >= 2
    assert got_plant.time_s == ref_plant.time_s
    # measured: the encoder floors q1, the tip sensor rounds q1 + z + noise (same draws)
    screw_res = ref_plant.screw.encoder_resolution_m
    tip_res = ref_plant._sensors.p.tip_resolution_m
    noise = np.random.default_rng(7).normal(
        0.0, ref_plant._sensors.p.tip_noise_std_m, (TICKS // NOISE_BLOCK + 1) * NOISE_BLOCK * 6
    )
    noisy = ref['tip_position_m'] + noise[: TICKS * 6].reshape(TICKS, 6)
    _quantised_equal('encoder', ref['encoder'], got['encoder'], ref['macro_position_m'], screw_res)
    _quantised_equal('tip_sensor', ref['tip_sensor'], got['tip_sensor'], noisy, tip_res)
    assert np.array_equal(np.rint(noisy / tip_res) * tip_res, ref['tip_sensor'])


def test_compiled_plant_resets_like_the_reference_and_keeps_the_noise_sequence():
    params = _plant_params(contact=True)
    current, voltage = _commands(400)
    plants = [cls.from_params(params, 6, seed=3) for cls in (DualStageLimbPlant, CompiledLimbPlant)]
    for plant in plants:
        _run_plant(plant, current, voltage)
        held = plant.end_stop_hits
        plant.reset()
        assert plant.time_s == 0.0 and not np.any(plant.current_clip_count)
        assert not np.any(plant.macro_position_m) and not np.any(plant.hysteresis_voltage_v)
        assert held is not plant.end_stop_hits
    ref, _ = _run_plant(plants[0], current[:50], voltage[:50])
    got, _ = _run_plant(plants[1], current[:50], voltage[:50])
    np.testing.assert_array_equal(got['tip_sensor'], ref['tip_sensor'])


def test_compiled_plant_takes_scalar_and_list_commands():
    params = _plant_params(contact=False)
    plants = [cls.from_params(params, 6) for cls in (DualStageLimbPlant, CompiledLimbPlant)]
    for plant in plants:
        plant.step(0.1, [10.0, 20.0, 30.0, 40.0, 50.0, 200.0], 1.5)
    # (the reference's applied_current_a keeps the command's shape: 0-d for a scalar)
    for name in _TRUE:
        ref = np.broadcast_to(getattr(plants[0], name), (6,))
        assert_close(name, ref, getattr(plants[1], name), _TINY[name])
    np.testing.assert_array_equal(plants[1].voltage_clip_count, [0, 0, 0, 0, 0, 1])


def test_make_limb_plant_follows_core_implementation():
    params = load_params(('system', 'limb'))
    assert params['core.implementation'] == 'compiled'
    assert isinstance(make_limb_plant(params, 2, PERIOD_S), CompiledLimbPlant)
    params['core.implementation'] = 'reference'
    assert isinstance(make_limb_plant(params, 2, PERIOD_S), DualStageLimbPlant)
    del params['core.implementation']
    assert isinstance(make_limb_plant(params, 2, PERIOD_S), DualStageLimbPlant)


def test_the_kernel_modules_are_listed_for_warm_up():
    assert {'limb_plant', 'kinematics'} <= set(compiled.KERNEL_MODULES)


# ---- forward kinematics -------------------------------------------------------------------


def _random_poses(rng, count):
    """Poses in the README's figure box: +/-10 mm and +/-3 deg around home."""
    p = HOME + rng.uniform(-0.010, 0.010, (count, 3))
    R = rot.rpy_to_matrix(rng.uniform(-np.deg2rad(3), np.deg2rad(3), (count, 3)))
    return p, R


def _assert_same_fk(ref, got):
    assert got.iterations == ref.iterations
    assert type(got.iterations) is int and type(got.residual_m) is float
    np.testing.assert_allclose(got.position_m, ref.position_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.rotation, ref.rotation, rtol=0, atol=1e-12)
    assert abs(got.residual_m - ref.residual_m) <= 1e-14


def test_compiled_fk_equals_the_reference_from_home_on_random_poses():
    rng = np.random.default_rng(11)
    p, R = _random_poses(rng, 300)
    lengths = limb_lengths(GEOMETRY, p, R)
    worst = 0.0
    for k in range(p.shape[0]):
        ref = forward_kinematics(GEOMETRY, lengths[k])
        got = ck.forward_kinematics_one(GEOMETRY, lengths[k])
        _assert_same_fk(ref, got)
        worst = max(worst, np.max(np.abs(got.position_m - p[k])))
    assert worst < 1e-12  # both solve the inverse kinematics' lengths


def test_compiled_fk_seeded_near_the_solution_equals_the_reference():
    rng = np.random.default_rng(12)
    p, R = _random_poses(rng, 200)
    for k in range(p.shape[0]):
        direction = rng.uniform(-1, 1, 6)
        seed = Pose(p[k] - 1e-5 * direction[:3], rot.rotvec_to_matrix(-1e-4 * direction[3:]) @ R[k])
        lengths = limb_lengths(GEOMETRY, p[k], R[k])
        ref = forward_kinematics(GEOMETRY, lengths, seed=seed)
        got = ck.forward_kinematics_one(GEOMETRY, lengths, seed)
        _assert_same_fk(ref, got)
        assert ref.iterations <= 2


def test_compiled_pose_tracker_follows_the_reference_tick_by_tick():
    # 2 s of a measured tip: a circle of 5 mm, a 2 deg wobble, plus nanometre sensor noise.
    rng = np.random.default_rng(13)
    t = np.arange(2000) * PERIOD_S
    p = HOME + 5e-3 * np.stack([np.sin(2 * t), np.cos(2 * t) - 1, 0.2 * np.sin(5 * t)], -1)
    R = rot.rotvec_to_matrix(np.deg2rad(2) * np.stack([np.sin(3 * t), 0 * t, np.sin(t)], -1))
    lengths = limb_lengths(GEOMETRY, p, R) + rng.normal(0.0, 1e-9, (t.size, 6))
    trackers = [PoseTracker(GEOMETRY, impl) for impl in ('reference', 'compiled')]
    iterations = []
    for k in range(t.size):
        ref, got = (tracker.update(lengths[k]) for tracker in trackers)
        np.testing.assert_allclose(got.position_m, ref.position_m, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.rotation, ref.rotation, rtol=0, atol=1e-12)
        assert trackers[1].iterations == trackers[0].iterations
        iterations.append(trackers[0].iterations)
    assert max(iterations) <= 3 and min(iterations[1:]) >= 1


def test_pose_tracker_keeps_the_last_pose_when_a_solve_fails():
    for impl in ('reference', 'compiled'):
        tracker = PoseTracker(GEOMETRY, impl)
        good = tracker.update(limb_lengths(GEOMETRY, HOME + [0.002, 0, 0], np.eye(3)))
        with pytest.raises(ForwardKinematicsError, match='did not converge'):
            tracker.update(GEOMETRY.home_lengths_m * 0.01)
        with pytest.raises(ValueError, match='finite and positive'):
            tracker.update(GEOMETRY.home_lengths_m * [1, 1, np.nan, 1, 1, 1])
        assert tracker.pose is good
        assert tracker.update(limb_lengths(GEOMETRY, HOME + [0.002, 0, 0], np.eye(3))) is not good
        assert tracker.iterations == 0


def _error(solve, lengths, seed=None, **kwargs):
    try:
        solve(GEOMETRY, lengths, seed, **kwargs)
    except (ValueError, ForwardKinematicsError) as exc:
        cause = type(exc.__cause__).__name__ if exc.__cause__ is not None else None
        return type(exc), str(exc), cause
    return None


H = GEOMETRY.home_lengths_m


@pytest.mark.parametrize(
    ('lengths', 'seed', 'kwargs'),
    [
        (H * [1, 1, np.nan, 1, 1, 1], None, {}),
        (H * [1, 1, 1, np.inf, 1, 1], None, {}),
        (H * [1, -1, 1, 1, 1, 1], None, {}),
        (H * [0, 1, 1, 1, 1, 1], None, {}),
        (H[:5], None, {}),
        (H, None, {'tol_m': 0.0}),
        (H * 0.01, None, {}),  # far too short: no solution
        (np.full(6, 1e-9), None, {}),
        (H * [3, 1, 1, 1, 1, 1], None, {}),
        (H + 1e-3, None, {'max_iterations': 1}),
        (H + 1e-3, None, {'max_iterations': 0}),
        (H, Pose(HOME * [1, 1, -1], np.eye(3)), {}),  # the mirrored assembly
        (H, Pose([0.0, 0.0, 0.0], np.eye(3)), {}),  # singular: every limb in the base plane
        (H, Pose(HOME, np.zeros((3, 3))), {}),  # singular: no platform joints
        (H, Pose([np.nan, 0.0, 0.3], np.eye(3)), {}),  # diverged
    ],
    ids=[
        'nan',
        'inf',
        'negative',
        'zero',
        'shape',
        'tolerance',
        'too-short',
        'tiny',
        'one-too-long',
        'one-iteration',
        'no-iteration',
        'mirrored',
        'singular-plane',
        'singular-point',
        'nan-seed',
    ],
)
def test_compiled_fk_raises_the_reference_errors(lengths, seed, kwargs):
    ref = _error(forward_kinematics, lengths, seed, **kwargs)
    assert ref is not None
    assert _error(ck.forward_kinematics_one, lengths, seed, **kwargs) == ref


def test_compiled_fk_of_wandering_iterates_raises_the_same_error_up_to_the_residual():
    # Outside the workspace the Newton iterates wander chaotically: after 20 updates the two
    # implementations' round-off has grown to a different residual, quoted in the message.
    lengths = H * [2, 0.5, 2, 0.5, 2, 0.5]
    ref = _error(forward_kinematics, lengths)
    got = _error(ck.forward_kinematics_one, lengths)
    assert got[0] is ref[0] is ForwardKinematicsError
    assert got[1].split('residual')[0] == ref[1].split('residual')[0]


def test_compiled_fk_refuses_batches_and_negative_iteration_counts():
    with pytest.raises(ValueError, match=r'shape \(6,\) \(one length set\)'):
        ck.forward_kinematics_one(GEOMETRY, np.stack([H, H]))
    with pytest.raises(ValueError, match='seed must be a single pose'):
        ck.forward_kinematics_one(GEOMETRY, H, Pose(np.stack([HOME, HOME]), np.eye(3)))
    with pytest.raises(ValueError, match='max_iterations = -1'):
        ck.forward_kinematics_one(GEOMETRY, H, max_iterations=-1)


# ---- planner ----------------------------------------------------------------------------

# Elongations are lengths (0.3 m) minus home lengths: their round-off is that of a 0.3 m
# length, 5.6e-17 m, i.e. 1e-12 relative of 1e-3 m (1e-15 m absolute allowed). Rates are sums
# of six products of up to ~1e-2 m/s: round-off ~1e-18 m/s, 1e-12 of 1e-4 m/s allowed.
_ELONGATION_TINY_M = 1e-3
_RATE_TINY_M_S = 1e-4


def _planners():
    params = load_params(['system', 'platform', 'trajectory'])
    out = []
    for impl in ('reference', 'compiled'):
        params['core.implementation'] = impl
        out.append(MotionPlanner.from_params(params))
    assert out[1].implementation == 'compiled' and out[0].implementation == 'reference'
    return out


def _compare_sample(a, b, label):
    assert_close(f'{label} elongations', a.elongations_m, b.elongations_m, _ELONGATION_TINY_M)
    assert_close(f'{label} rates', a.elongation_rates_m_s, b.elongation_rates_m_s, _RATE_TINY_M_S)
    sa, sb = a.sample, b.sample
    assert float(sa.time_s) == float(sb.time_s)
    assert_close(f'{label} position', sa.position_m, sb.position_m, 1e-3)
    assert_close(f'{label} rotation', sa.rotation, sb.rotation, 1.0)
    for name in (
        'linear_velocity_m_s',
        'angular_velocity_rad_s',
        'linear_acceleration_m_s2',
        'angular_acceleration_rad_s2',
    ):
        ref, got = getattr(sa, name), getattr(sb, name)
        assert got.shape == ref.shape == (3,)
        assert_close(f'{label} {name}', ref, got, 1e-4)


def _run_planners(planners, setpoints, seconds):
    for planner in planners:
        for position, quaternion, start_s in setpoints:
            planner.submit(position, quaternion, 'base', start_s)
    moving = 0
    for k in range(int(round(seconds / PERIOD_S))):
        t = k * PERIOD_S
        (a, va), (b, vb) = (planner.step(t) for planner in planners)
        assert [v[1] for v in va] == [v[1] for v in vb]
        _compare_sample(a, b, f't = {t:.3f} s')
        moving += planners[0].moving
        assert planners[1].moving == planners[0].moving
    return moving


def _quaternion(axis, angle_rad):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return (*(np.sin(angle_rad / 2) * axis), np.cos(angle_rad / 2))


def test_compiled_planner_equals_the_reference_on_a_translation():
    planners = _planners()
    moving = _run_planners(planners, [([0.002, -0.001, 0.301], (0, 0, 0, 1), 0.02)], 1.2)
    assert moving > 500


def test_compiled_planner_equals_the_reference_on_a_rotating_move():
    planners = _planners()
    setpoint = ([0.001, 0.0, 0.3], _quaternion([1, -2, 3], np.deg2rad(1.5)), 0.0)
    assert _run_planners(planners, [setpoint], 1.5) > 500


def test_compiled_planner_equals_the_reference_through_a_replan_mid_move():
    planners = _planners()
    setpoints = [
        ([0.003, 0.001, 0.3], (0, 0, 0, 1), 0.01),
        ([0.001, -0.002, 0.302], _quaternion([0, 1, 1], np.deg2rad(1.0)), 0.35),  # mid-move
        ([0.0, 0.0, 0.3], _quaternion([1, 0, 0], np.deg2rad(0.5)), 0.9),
    ]
    assert _run_planners(planners, setpoints, 2.5) > 1500


@pytest.mark.parametrize('profile', ['sigmoid', 'quintic'])
def test_compiled_sample_equals_the_reference_at_large_angles_and_moving_starts(profile):
    # The exp_with_rates closed forms (angles above 0.5 rad) and the Hermite terms: a
    # trajectory sampled directly (the planner would refuse such a pose as unreachable).
    limits = TrajectoryLimits(max_angular_velocity_rad_s=2.0, max_angular_acceleration_rad_s2=20)
    start = Pose(HOME, rot.rotvec_to_matrix([0.1, 0.2, -0.1]))
    goal = Pose(HOME + [0.01, 0.0, 0.005], rot.rotvec_to_matrix([0.6, -0.5, 0.4]))
    traj = PoseTrajectory.plan(
        start,
        goal,
        limits,
        profile=profile,
        start_velocity=[0.001, 0.0, -0.002, 0.05, -0.02, 0.01],
        start_acceleration=[0.0, 0.01, 0.0, 0.1, 0.0, -0.2],
    )
    kernels = ck.PlannerKernels(GEOMETRY)
    for t in np.linspace(-0.1, traj.duration_s + 0.1, 301):
        sample, elongations, rates = kernels.sample(traj, t)
        ref = traj.sample(t)
        ref_elongations, ref_rates = limb_references(GEOMETRY, ref, check=False)
        assert_close('elongations', ref_elongations, elongations, _ELONGATION_TINY_M)
        assert_close('rates', ref_rates, rates, _RATE_TINY_M_S)
        assert_close('rotation', ref.rotation, sample.rotation, 1.0)
        assert_close('omega', ref.angular_velocity_rad_s, sample.angular_velocity_rad_s, 1e-4)
        assert_close(
            'alpha', ref.angular_acceleration_rad_s2, sample.angular_acceleration_rad_s2, 1e-4
        )
        assert_close('position', ref.position_m, sample.position_m, 1e-3)


def test_compiled_limb_references_of_one_pose_equal_the_reference():
    rng = np.random.default_rng(14)
    p, R = _random_poses(rng, 50)
    twist = rng.uniform(-0.01, 0.01, (50, 6))
    for k in range(50):
        lengths, J = lengths_and_jacobian(GEOMETRY, p[k], R[k])
        elongations, rates = ck.limb_references_one(GEOMETRY, p[k], R[k], twist[k])
        assert_close('elongations', lengths - H, elongations, _ELONGATION_TINY_M)
        assert_close('rates', J @ twist[k], rates, _RATE_TINY_M_S)
