"""Kinematics figures: FK round trip, iteration counts, IK batch and per-call costs.

``smc-stewart bench kinematics`` prints :func:`run_kinematics_benchmark`'s dict as JSON.
Timings are the median of ``repeats`` runs on this machine; accuracies and iteration counts
are exact maxima over the sampled poses. Costs are CPU time (``time.process_time``), so a
busy machine does not inflate them; the IK batch reports the wall time too.

- Round trip: ``poses`` random poses in a +/-10 mm, +/-3 deg box around home; IK lengths,
  then FK from the home seed; worst position error (m), orientation error (rad, angle of
  ``R_fk^T R``) and iteration count.
- Tracking: a chain of point-to-point moves between random poses of the same box, sampled at
  ``rate_hz`` (config), each sample's FK seeded by the previous solution (what the bridge
  does every tick); worst iteration count, at the configured motion limits and at ten times
  them.
- IK batch: ``inverse_kinematics`` (lengths, elongations and the full reachability verdict
  incl. the condition-number test) of ``ik_batch`` poses (100,000), and the bare lengths.
- Per-call cost (us): one pose through ``inverse_kinematics``, ``limb_lengths`` and
  ``forward_kinematics`` seeded by the previous sample (the readable reference), and the
  same solve through the compiled kernel the graph runs per tick
  (:func:`~smc_stewart.core.compiled.kinematics.forward_kinematics_one`,
  ``core.implementation: compiled``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import numpy as np

from smc_stewart.core import rotations as rot
from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.kinematics import (
    Pose,
    forward_kinematics,
    inverse_kinematics,
    limb_lengths,
)
from smc_stewart.core.params import load_params
from smc_stewart.core.trajectory import PoseTrajectory, TrajectoryLimits

__all__ = ['run_kinematics_benchmark']

BOX_POSITION_M = 0.010
BOX_ANGLE_RAD = np.deg2rad(3.0)
POSES = 10_000  # round-trip poses
REPEATS = 5  # timing runs (median)
SEED = 2026
IK_BATCH = 100_000  # poses of the IK batch
TRACKING_TICKS = 10_000  # samples of the tracking chain
CALLS = 2_000  # calls per timing run of the per-call costs


def _random_poses(geometry, rng, n):
    p = geometry.home_position_m + rng.uniform(-BOX_POSITION_M, BOX_POSITION_M, (n, 3))
    rpy = rng.uniform(-BOX_ANGLE_RAD, BOX_ANGLE_RAD, (n, 3))
    return p, rot.rpy_to_matrix(rpy)


def _median_time(fn, repeats, number=1):
    """Median over ``repeats`` runs of the CPU time (s) of one call, and of its wall time.

    CPU time (``time.process_time``) is what the call costs; the wall time also counts
    whatever else the machine runs meanwhile.
    """
    cpu, wall = [], []
    for _ in range(repeats):
        start_cpu, start_wall = time.process_time(), time.perf_counter()
        for _ in range(number):
            fn()
        cpu.append((time.process_time() - start_cpu) / number)
        wall.append((time.perf_counter() - start_wall) / number)
    return float(np.median(cpu)), float(np.median(wall))


def _round_trip(geometry, rng, n):
    p, R = _random_poses(geometry, rng, n)
    fk = forward_kinematics(geometry, limb_lengths(geometry, p, R))
    position_error = np.max(np.abs(fk.position_m - p))
    orientation_error = np.max(
        np.linalg.norm(rot.matrix_to_rotvec(np.swapaxes(fk.rotation, -1, -2) @ R), axis=-1)
    )
    return {
        'poses': n,
        'max_position_error_m': float(position_error),
        'max_orientation_error_rad': float(orientation_error),
        'max_iterations_from_home': int(np.max(fk.iterations)),
        'mean_iterations_from_home': float(np.mean(fk.iterations)),
    }


def _tracking(geometry, limits, rng, ticks):
    """Max FK iterations when each 1/rate_hz sample is seeded by the previous solution."""
    p, R = _random_poses(geometry, rng, 64)
    times = []
    samples_p, samples_R = [], []
    start = Pose(geometry.home_position_m, np.eye(3))
    k = 0
    while sum(len(t) for t in times) < ticks:
        goal = Pose(p[k % len(p)], R[k % len(R)])
        traj = PoseTrajectory.plan(start, goal, limits)
        t = traj.sample_times(limits.rate_hz)[1:]
        s = traj.sample(t)
        times.append(t)
        samples_p.append(s.position_m)
        samples_R.append(s.rotation)
        start, k = goal, k + 1
    positions = np.concatenate(samples_p)[:ticks]
    rotations = np.concatenate(samples_R)[:ticks]
    lengths = limb_lengths(geometry, positions, rotations)
    seed = Pose(geometry.home_position_m, np.eye(3))
    iterations = np.empty(ticks, dtype=int)
    started = time.process_time()
    for i in range(ticks):
        result = forward_kinematics(geometry, lengths[i], seed=seed)
        iterations[i] = result.iterations
        seed = result.pose
    per_call = (time.process_time() - started) / ticks
    return iterations, per_call, lengths, positions, rotations


def run_kinematics_benchmark(
    poses: int = POSES,
    repeats: int = REPEATS,
    seed: int = SEED,
    ik_batch: int = IK_BATCH,
    tracking_ticks: int = TRACKING_TICKS,
    calls: int = CALLS,
    params_files: Sequence[str] = (),
    progress: Callable[[str], None] | None = None,
) -> dict:
    """The kinematics figures as a dict (see the module docstring); ``progress(stage)``
    before each stage. Raises ValueError for a count below 1 (2 for ``tracking_ticks``)."""
    for name, value, least in (('poses', poses, 1), ('repeats', repeats, 1),
                               ('ik_batch', ik_batch, 1), ('tracking_ticks', tracking_ticks, 2),
                               ('calls', calls, 1)):  # fmt: skip
        if value < least:
            raise ValueError(f'{name} = {value}: must be at least {least}')
    say = progress or (lambda _stage: None)
    params = load_params(('system', 'platform'), params_files)
    geometry = PlatformGeometry.from_params(params)
    limits = TrajectoryLimits.from_params(params)
    fast_limits = dataclasses.replace(
        limits,
        max_velocity_m_s=10 * limits.max_velocity_m_s,
        max_angular_velocity_rad_s=10 * limits.max_angular_velocity_rad_s,
        max_acceleration_m_s2=10 * limits.max_acceleration_m_s2,
        max_angular_acceleration_rad_s2=10 * limits.max_angular_acceleration_rad_s2,
    )
    rng = np.random.default_rng(seed)

    say('round trip')
    report: dict = {'round_trip': _round_trip(geometry, rng, poses)}

    say('tracking at the loop rate')
    slow, per_call_s, lengths, positions, rotations = _tracking(
        geometry, limits, rng, tracking_ticks
    )
    fast = _tracking(geometry, fast_limits, rng, tracking_ticks)[0]
    report['tracking'] = {
        'rate_hz': limits.rate_hz,
        'ticks': tracking_ticks,
        'max_iterations_from_previous_sample': int(slow.max()),
        'mean_iterations_from_previous_sample': float(slow.mean()),
        'max_iterations_from_previous_sample_at_10x_limits': int(fast.max()),
        'mean_iterations_from_previous_sample_at_10x_limits': float(fast.mean()),
        'limits': {
            'max_velocity_m_s': limits.max_velocity_m_s,
            'max_angular_velocity_rad_s': limits.max_angular_velocity_rad_s,
            'max_acceleration_m_s2': limits.max_acceleration_m_s2,
            'max_angular_acceleration_rad_s2': limits.max_angular_acceleration_rad_s2,
        },
    }

    say('IK batch')
    p, R = _random_poses(geometry, rng, ik_batch)
    inverse_kinematics(geometry, p, R)  # warm-up
    full_cpu, full_wall = _median_time(lambda: inverse_kinematics(geometry, p, R), repeats)
    bare_cpu, bare_wall = _median_time(lambda: limb_lengths(geometry, p, R), repeats)
    reachable = float(np.mean(inverse_kinematics(geometry, p, R).reachable))
    report['ik_batch'] = {
        'poses': ik_batch,
        'cpu_seconds_with_verdict': full_cpu,
        'wall_seconds_with_verdict': full_wall,
        'cpu_seconds_lengths_only': bare_cpu,
        'wall_seconds_lengths_only': bare_wall,
        'reachable_fraction_in_box': reachable,
    }

    say('per-call costs')
    k = max(1, int(np.argmax(slow == slow.max())))  # a tick that needs the most updates
    previous = Pose(positions[k - 1], rotations[k - 1])
    from smc_stewart.core.compiled.kinematics import forward_kinematics_one

    forward_kinematics_one(geometry, lengths[k], seed=previous)  # compiled or cache-loaded
    timed = {
        'inverse_kinematics': lambda: inverse_kinematics(geometry, p[0], R[0]),
        'limb_lengths': lambda: limb_lengths(geometry, p[0], R[0]),
        'forward_kinematics_from_previous_sample': lambda: forward_kinematics(
            geometry, lengths[k], seed=previous
        ),
        'forward_kinematics_compiled_from_previous_sample': lambda: forward_kinematics_one(
            geometry, lengths[k], seed=previous
        ),
    }
    report['per_call_cpu_us'] = {
        name: 1e6 * _median_time(fn, repeats, calls)[0] for name, fn in timed.items()
    }
    report['per_call_cpu_us']['forward_kinematics_tracking_loop_mean'] = 1e6 * per_call_s
    report['settings'] = {
        'poses': poses, 'repeats': repeats, 'seed': seed, 'ik_batch': ik_batch,
        'tracking_ticks': tracking_ticks, 'calls': calls,
    }  # fmt: skip
    return report
