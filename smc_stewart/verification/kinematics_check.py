"""Drive the MuJoCo platform to our inverse-kinematics lengths and compare.

The thesis's check (section 6.5.1): limb elongations computed with the inverse kinematics
(6.33) for reference trajectories of P were fed to an MSC.ADAMS model, whose plate motion
was compared with the references (Figures 6.7 and 6.11). Here the model is
:class:`~smc_stewart.verification.mujoco_model.MujocoPlatform`, and for each pose of a set:

1. our :func:`~smc_stewart.core.kinematics.inverse_kinematics` gives the six lengths
   ``d_i``; the slide targets are ``d_i`` minus the model's own home lengths;
2. the targets ramp from the previous pose's (smoothstep), then are held until the plate
   is at rest (quasi-static: the check is of positions, not of dynamics);
3. the plate pose is read from MuJoCo (body ``xpos``/``xmat``) and compared with the
   commanded pose: position error ``|p_mj - p|`` (m) and orientation error, the angle of
   ``R^T R_mj`` (rad); the constraint residual is MuJoCo's largest equality violation;
4. with gravity on, our limb forces for the payload, ``F = J^-T w`` with ``w`` the wrench
   holding the plate's weight at its centre of mass (:mod:`smc_stewart.core.platform_load`),
   are compared with the forces MuJoCo's slide constraints carry.

The pose sets are seeded random poses within our reachability check, and the thesis's two
trajectories (20 mm in x; 10 mm in x and y, Figures 6.4-6.11) sampled along our sigmoid.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smc_stewart.core import rotations
from smc_stewart.core.geometry import N_LIMBS, PlatformGeometry
from smc_stewart.core.kinematics import Pose, inverse_kinematics, jacobian
from smc_stewart.core.params import (
    ConfigError,
    require_array,
    require_float,
    require_int,
    require_str,
)
from smc_stewart.core.platform_load import holding_wrench, limb_forces_from_wrench
from smc_stewart.core.trajectory import PROFILES, PoseTrajectory, TrajectoryLimits
from smc_stewart.verification.mujoco_model import MujocoModelOptions, MujocoPlatform

__all__ = [
    'RANDOM_SET',
    'SettleSettings',
    'Tolerances',
    'CheckConfig',
    'PoseSetResult',
    'KinematicsCheckResult',
    'orientation_error_rad',
    'random_poses',
    'trajectory_poses',
    'run_check',
    'verify_kinematics',
]

# Name of the random pose set in the results.
RANDOM_SET = 'random'
# Random draws per wanted pose in one batch of the rejection sampling, and batches allowed.
_DRAWS_PER_POSE = 4
_MAX_DRAW_BATCHES = 50

LengthsFn = Callable[[PlatformGeometry, np.ndarray, np.ndarray], np.ndarray]


def _positive_int(params, key):
    return require_int(params, key, min_value=1)


@dataclass(frozen=True)
class SettleSettings:
    """How each pose is approached and held (``verification.settle.*``).

    Attributes
    ----------
    ramp_steps : int
        Steps of the smoothstep ramp of the slide targets between poses.
    min_hold_steps, max_hold_steps : int
        Least and most steps the targets are held before the pose is read.
    chunk_steps : int
        Steps between two rest checks.
    speed_tolerance_m_s : float
        At rest: ``|v| + |omega| max|b_i|`` of the plate below this (m/s).
    """

    ramp_steps: int = 100
    min_hold_steps: int = 100
    max_hold_steps: int = 20000
    chunk_steps: int = 50
    speed_tolerance_m_s: float = 1e-9

    def __post_init__(self):
        if self.max_hold_steps < self.min_hold_steps:
            raise ConfigError(
                f"'verification.settle.max_hold_steps' = {self.max_hold_steps}: must be >= "
                f"'verification.settle.min_hold_steps' = {self.min_hold_steps}"
            )

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> SettleSettings:
        """From ``verification.settle.*``; raises ConfigError naming the bad key."""
        key = 'verification.settle.'
        return cls(
            ramp_steps=_positive_int(params, key + 'ramp_steps'),
            min_hold_steps=_positive_int(params, key + 'min_hold_steps'),
            max_hold_steps=_positive_int(params, key + 'max_hold_steps'),
            chunk_steps=_positive_int(params, key + 'chunk_steps'),
            speed_tolerance_m_s=require_float(
                params, key + 'speed_tolerance_m_s', min_value=0.0, min_inclusive=False
            ),
        )


@dataclass(frozen=True)
class Tolerances:
    """Agreement the check must reach (``verification.tolerance.*``).

    Attributes
    ----------
    position_m, orientation_rad : float
        Largest plate position (m) and orientation (rad) error.
    constraint_residual_m : float
        Largest equality constraint violation in the settled model (m).
    force_relative : float
        Largest limb force error relative to the pose's largest limb force.
    """

    position_m: float = 2e-8
    orientation_rad: float = 5e-8
    constraint_residual_m: float = 1e-8
    force_relative: float = 5e-7

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> Tolerances:
        """From ``verification.tolerance.*``; raises ConfigError naming the bad key."""

        def positive(name):
            return require_float(
                params, f'verification.tolerance.{name}', min_value=0.0, min_inclusive=False
            )

        return cls(
            position_m=positive('position_m'),
            orientation_rad=positive('orientation_rad'),
            constraint_residual_m=positive('constraint_residual_m'),
            force_relative=positive('force_relative'),
        )

    def to_json(self) -> dict[str, float]:
        """The tolerances under the names of the figures they bound."""
        return {
            'max_position_error_m': self.position_m,
            'max_orientation_error_rad': self.orientation_rad,
            'max_constraint_residual': self.constraint_residual_m,
            'max_force_relative_error': self.force_relative,
        }


@dataclass(frozen=True)
class CheckConfig:
    """Everything :func:`verify_kinematics` needs besides the geometry.

    Built from ``verification.*`` (config/verification.yaml), ``trajectory.*``
    (platform.yaml) and ``rate_hz`` (system.yaml) by :meth:`from_params`.
    """

    model: MujocoModelOptions = field(default_factory=MujocoModelOptions)
    settle: SettleSettings = field(default_factory=SettleSettings)
    tolerances: Tolerances = field(default_factory=Tolerances)
    pose_count: int = 20
    seed: int = 0
    max_translation_m: np.ndarray = (0.006, 0.006, 0.004)  # type: ignore[assignment]
    max_rotation_rad: np.ndarray = (0.03, 0.03, 0.05)  # type: ignore[assignment]
    trajectory_displacements_m: dict[str, np.ndarray] = field(
        default_factory=lambda: {
            'x_20mm': np.array([0.02, 0.0, 0.0]),
            'xy_10mm': np.array([0.01, 0.01, 0.0]),
        }
    )
    trajectory_samples: int = 21
    trajectory_profile: str = 'sigmoid'
    trajectory_limits: TrajectoryLimits = field(default_factory=TrajectoryLimits)

    @classmethod
    def from_params(
        cls, params: Mapping[str, Any], *, pose_count: int | None = None, seed: int | None = None
    ) -> CheckConfig:
        """From flattened parameters; ``pose_count`` and ``seed`` override the config.

        Raises
        ------
        ConfigError
            Naming the key, the value and the rule.
        """
        key = 'verification.'
        names = params.get(key + 'trajectories.names')
        if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
            raise ConfigError(
                f"parameter '{key}trajectories.names' = {names!r}: must be a list of names"
            )
        if RANDOM_SET in names or len(set(names)) != len(names):
            raise ConfigError(
                f"parameter '{key}trajectories.names' = {names!r}: names must be unique and "
                f"not '{RANDOM_SET}'"
            )
        moves = require_array(params, key + 'trajectories.displacements_m', shape=(len(names), 3))
        count = (
            require_int(params, key + 'poses.count', min_value=0)
            if pose_count is None
            else pose_count
        )
        if count < 0:
            raise ConfigError(f'--poses {count}: must be >= 0')
        return cls(
            model=MujocoModelOptions.from_params(params),
            settle=SettleSettings.from_params(params),
            tolerances=Tolerances.from_params(params),
            pose_count=count,
            seed=require_int(params, key + 'poses.seed') if seed is None else seed,
            max_translation_m=require_array(
                params, key + 'poses.max_translation_m', shape=(3,), min_value=0.0
            ),
            max_rotation_rad=require_array(
                params, key + 'poses.max_rotation_rad', shape=(3,), min_value=0.0
            ),
            trajectory_displacements_m=dict(zip(names, moves, strict=True)),
            trajectory_samples=require_int(params, key + 'trajectories.samples', min_value=2),
            trajectory_profile=require_str(params, key + 'trajectories.profile', choices=PROFILES),
            trajectory_limits=TrajectoryLimits.from_params(params),
        )


def orientation_error_rad(reference, measured) -> np.ndarray:
    """Angle (rad) of ``reference^T measured`` for rotations ``(..., 3, 3)``.

    ``atan2(|vee(E - E^T)| / 2, (tr E - 1) / 2)``: accurate for small angles, where the
    usual ``arccos`` of the trace loses everything below ~1e-8 rad.
    """
    E = np.swapaxes(np.asarray(reference, float), -1, -2) @ np.asarray(measured, float)
    vee = np.stack(
        [E[..., 2, 1] - E[..., 1, 2], E[..., 0, 2] - E[..., 2, 0], E[..., 1, 0] - E[..., 0, 1]],
        axis=-1,
    )
    cos = (np.trace(E, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arctan2(np.linalg.norm(vee, axis=-1) / 2.0, cos)


def random_poses(
    geometry: PlatformGeometry,
    count: int,
    seed: int,
    max_translation_m,
    max_rotation_rad,
) -> Pose:
    """``count`` seeded random reachable poses around home, as one batched :class:`Pose`.

    Translations from home are uniform in ``[-max, max]`` per axis, REP-103 roll, pitch,
    yaw uniform in ``[-max, max]``; draws our reachability check refuses are dropped.

    Raises
    ------
    ValueError
        Fewer than ``count`` reachable poses in a bounded number of draws (the ranges
        exceed the workspace).
    """
    rng = np.random.default_rng(seed)
    t_max = np.asarray(max_translation_m, dtype=float)
    r_max = np.asarray(max_rotation_rad, dtype=float)
    positions: list[np.ndarray] = []
    rpys: list[np.ndarray] = []
    kept = 0
    for _ in range(_MAX_DRAW_BATCHES):
        if kept >= count:
            break
        n = _DRAWS_PER_POSE * max(count - kept, 1)
        p = geometry.home_position_m + rng.uniform(-1.0, 1.0, (n, 3)) * t_max
        rpy = rng.uniform(-1.0, 1.0, (n, 3)) * r_max
        ok = np.asarray(inverse_kinematics(geometry, p, rotations.rpy_to_matrix(rpy)).reachable)
        positions.append(p[ok])
        rpys.append(rpy[ok])
        kept += int(np.count_nonzero(ok))
    if kept < count:
        raise ValueError(
            f'only {kept} of {count} random poses were reachable within translations '
            f'{t_max.tolist()} m and rotations {r_max.tolist()} rad: reduce the ranges'
        )
    p = np.concatenate(positions)[:count] if positions else np.empty((0, 3))
    rpy = np.concatenate(rpys)[:count] if rpys else np.empty((0, 3))
    return Pose.from_rpy(p, rpy)


def trajectory_poses(
    geometry: PlatformGeometry,
    displacement_m,
    samples: int,
    limits: TrajectoryLimits,
    profile: str = 'sigmoid',
) -> Pose:
    """``samples`` poses along a move of P by ``displacement_m`` (3,) from home (batched).

    The move is our :class:`~smc_stewart.core.trajectory.PoseTrajectory` (orientation held),
    sampled evenly in time from start to goal inclusive.
    """
    home = Pose.home(geometry)
    goal = Pose(home.position_m + np.asarray(displacement_m, dtype=float), np.eye(3))
    move = PoseTrajectory.plan(home, goal, limits, profile=profile)
    sample = move.sample(np.linspace(0.0, move.duration_s, samples))
    return Pose(sample.position_m, sample.rotation)


def _our_lengths(geometry: PlatformGeometry, position_m, rotation) -> np.ndarray:
    return inverse_kinematics(geometry, position_m, rotation).lengths_m


@dataclass(frozen=True, eq=False)
class PoseSetResult:
    """Per-pose figures of one pose set (arrays over the ``n`` poses of the set).

    Attributes
    ----------
    commanded : Pose
        The poses, batch ``(n,)``.
    measured_position_m : ndarray (n, 3)
    measured_rotation : ndarray (n, 3, 3)
        Plate pose MuJoCo settled at.
    position_error_m, orientation_error_rad : ndarray (n,)
    constraint_residual_m : ndarray (n,)
        Largest equality violation of the settled model (m).
    our_forces_n, mujoco_forces_n : ndarray (n, 6)
        ``F = J^-T w`` for the payload, and MuJoCo's slide constraint forces (N, pushing
        positive); our forces are zero when gravity is off.
    lateral_forces_n : ndarray (n, 6)
        Force across each limb at its plate joint in MuJoCo (N).
    settle_steps : ndarray (n,) of int
        Hold steps taken; ``settled`` (n,) of bool says whether the plate came to rest.
    """

    commanded: Pose
    measured_position_m: np.ndarray
    measured_rotation: np.ndarray
    position_error_m: np.ndarray
    orientation_error_rad: np.ndarray
    constraint_residual_m: np.ndarray
    our_forces_n: np.ndarray
    mujoco_forces_n: np.ndarray
    lateral_forces_n: np.ndarray
    settle_steps: np.ndarray
    settled: np.ndarray

    @property
    def count(self) -> int:
        """Number of poses in the set."""
        return int(self.position_error_m.shape[0])

    @property
    def force_error_n(self) -> np.ndarray:
        """``|F_mujoco - F_ours|`` per pose and limb (n, 6) (N)."""
        return np.abs(self.mujoco_forces_n - self.our_forces_n)

    @property
    def force_relative_error(self) -> np.ndarray:
        """Largest force error of each pose over its largest limb force (n,); NaN at 0 load."""
        scale = np.max(np.abs(self.our_forces_n), axis=1)
        with np.errstate(invalid='ignore', divide='ignore'):
            rel = np.max(self.force_error_n, axis=1) / scale
        return np.where(scale > 0, rel, np.nan)

    def figures(self) -> dict[str, Any]:
        """The set's worst figures under the JSON names."""
        return _figures([self])


def _max(values: list[np.ndarray]) -> float | None:
    """Largest finite value of the arrays, None when there is none."""
    flat = np.concatenate([np.ravel(v) for v in values]) if values else np.empty(0)
    flat = flat[np.isfinite(flat)]
    return float(np.max(flat)) if flat.size else None


def _figures(sets: list[PoseSetResult]) -> dict[str, Any]:
    return {
        'poses': int(sum(s.count for s in sets)),
        'max_position_error_m': _max([s.position_error_m for s in sets]),
        'max_orientation_error_rad': _max([s.orientation_error_rad for s in sets]),
        'max_constraint_residual': _max([s.constraint_residual_m for s in sets]),
        'max_force_error_n': _max([s.force_error_n for s in sets]),
        'max_force_relative_error': _max([s.force_relative_error for s in sets]),
        'max_limb_force_n': _max([np.abs(s.our_forces_n) for s in sets]),
        'max_lateral_force_n': _max([s.lateral_forces_n for s in sets]),
        'max_settle_steps': int(
            max((int(np.max(s.settle_steps, initial=0)) for s in sets), default=0)
        ),
        'all_settled': bool(all(np.all(s.settled) for s in sets)),
    }


@dataclass(frozen=True, eq=False)
class KinematicsCheckResult:
    """Outcome of :func:`run_check`: one :class:`PoseSetResult` per set, and the verdict.

    Attributes
    ----------
    sets : dict[str, PoseSetResult]
    tolerances : Tolerances
    options : MujocoModelOptions
    mujoco_version : str
    """

    sets: dict[str, PoseSetResult]
    tolerances: Tolerances
    options: MujocoModelOptions
    mujoco_version: str

    def figures(self) -> dict[str, Any]:
        """Worst figures over every set (JSON names; force figures None when gravity is off)."""
        return _figures(list(self.sets.values()))

    @property
    def failures(self) -> list[str]:
        """Every figure beyond its tolerance, and poses that did not settle, as sentences."""
        fig = self.figures()
        out = []
        for name, limit in self.tolerances.to_json().items():
            value = fig[name]
            if value is not None and not value <= limit:
                out.append(f'{name} = {value:.3g} exceeds the tolerance {limit:.3g}')
        if not fig['all_settled']:
            out.append('some poses did not come to rest within verification.settle.max_hold_steps')
        return out

    @property
    def passed(self) -> bool:
        """Every figure within tolerance and every pose settled."""
        return not self.failures

    def to_json(self) -> dict[str, Any]:
        """The ``verify-kinematics --json`` document (ARCHITECTURE.md keys first)."""
        doc = self.figures()
        doc.update(
            {
                'passed': self.passed,
                'failures': self.failures,
                'tolerances': self.tolerances.to_json(),
                'sets': {name: s.figures() for name, s in self.sets.items()},
                'mujoco_version': self.mujoco_version,
                'timestep_s': self.options.timestep_s,
                'gravity_m_s2': self.options.gravity_m_s2,
                'payload_mass_kg': self.options.payload_mass_kg,
                'payload_com_m': self.options.payload_com_m.tolist(),
            }
        )
        return doc


def _run_set(
    platform: MujocoPlatform,
    geometry: PlatformGeometry,
    poses: Pose,
    settle: SettleSettings,
    lengths_fn: LengthsFn,
) -> PoseSetResult:
    opt = platform.options
    p = np.asarray(poses.position_m, dtype=float).reshape(-1, 3)
    R = np.asarray(poses.rotation, dtype=float).reshape(-1, 3, 3)
    n = p.shape[0]
    lengths = np.asarray(lengths_fn(geometry, p, R), dtype=float).reshape(n, N_LIMBS)
    targets = lengths - platform.model_home_lengths_m
    # Our statics for the payload (platform_load): the wrench holding the plate's weight at
    # its centre of mass R c (base frame), mapped through the Jacobian at the commanded pose.
    J = jacobian(geometry, p, R)
    ours = np.zeros((n, N_LIMBS))
    if opt.gravity_m_s2 > 0:
        com = R @ opt.payload_com_m
        for k in range(n):
            wrench = holding_wrench(opt.payload_mass_kg, com[k], opt.gravity_m_s2)
            ours[k] = limb_forces_from_wrench(J[k], wrench)
    measured_p = np.empty((n, 3))
    measured_R = np.empty((n, 3, 3))
    residual = np.empty(n)
    forces = np.empty((n, N_LIMBS))
    lateral = np.empty((n, N_LIMBS))
    steps = np.empty(n, dtype=int)
    settled = np.empty(n, dtype=bool)
    platform.reset()
    for k in range(n):
        platform.drive(targets[k], settle.ramp_steps)
        steps[k], settled[k] = platform.settle(
            settle.min_hold_steps,
            settle.max_hold_steps,
            settle.chunk_steps,
            settle.speed_tolerance_m_s,
        )
        measured_p[k], measured_R[k] = platform.plate_pose()
        residual[k] = platform.constraint_residual()
        forces[k] = platform.limb_axial_forces_n()
        lateral[k] = platform.limb_lateral_forces_n()
    return PoseSetResult(
        commanded=Pose(p, R),
        measured_position_m=measured_p,
        measured_rotation=measured_R,
        position_error_m=np.linalg.norm(measured_p - p, axis=1),
        orientation_error_rad=orientation_error_rad(R, measured_R),
        constraint_residual_m=residual,
        our_forces_n=ours,
        mujoco_forces_n=forces if opt.gravity_m_s2 > 0 else np.full((n, N_LIMBS), np.nan),
        lateral_forces_n=lateral,
        settle_steps=steps,
        settled=settled,
    )


def run_check(
    geometry: PlatformGeometry,
    pose_sets: Mapping[str, Pose],
    options: MujocoModelOptions | None = None,
    settle: SettleSettings | None = None,
    tolerances: Tolerances | None = None,
    *,
    lengths_fn: LengthsFn | None = None,
) -> KinematicsCheckResult:
    """Drive the MuJoCo model through each set of poses and compare (see module docstring).

    Each set starts from the home configuration at rest and visits its poses in order.

    Parameters
    ----------
    geometry : PlatformGeometry
    pose_sets : mapping of str to Pose
        Named batches of poses (position ``(n, 3)``, rotation ``(n, 3, 3)``).
    options, settle, tolerances
        Model options, settling and verdict (defaults: the classes' defaults).
    lengths_fn : callable, optional
        ``lengths_fn(geometry, position_m (n, 3), rotation (n, 3, 3)) -> (n, 6)`` limb
        lengths (m) to drive; default our inverse kinematics (6.33). The check compares
        MuJoCo's plate with the commanded poses, so a wrong function shows up as an error.

    Raises
    ------
    ImportError
        ``mujoco`` is not installed.
    """
    options = MujocoModelOptions() if options is None else options
    settle = SettleSettings() if settle is None else settle
    tolerances = Tolerances() if tolerances is None else tolerances
    platform = MujocoPlatform(geometry, options)
    fn = _our_lengths if lengths_fn is None else lengths_fn
    results = {
        name: _run_set(platform, geometry, poses, settle, fn) for name, poses in pose_sets.items()
    }
    return KinematicsCheckResult(results, tolerances, options, platform.mujoco_version)


def verify_kinematics(geometry: PlatformGeometry, config: CheckConfig) -> KinematicsCheckResult:
    """The whole check of ``smc-stewart verify-kinematics``: random poses and the thesis's
    trajectories, with the model, settling and tolerances of ``config``."""
    sets: dict[str, Pose] = {}
    if config.pose_count > 0:
        sets[RANDOM_SET] = random_poses(
            geometry,
            config.pose_count,
            config.seed,
            config.max_translation_m,
            config.max_rotation_rad,
        )
    for name, displacement in config.trajectory_displacements_m.items():
        sets[name] = trajectory_poses(
            geometry,
            displacement,
            config.trajectory_samples,
            config.trajectory_limits,
            config.trajectory_profile,
        )
    return run_check(geometry, sets, config.model, config.settle, config.tolerances)
