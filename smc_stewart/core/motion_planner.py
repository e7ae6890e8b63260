"""The trajectory node's logic: accept or refuse pose setpoints, plan moves, sample references.

A setpoint is a pose of the platform frame in frame ``base`` with a start time. It is
refused, with a reason naming the limb, the limit and the excess, when it is non-finite,
has a bad quaternion, is in another frame, is scheduled absurdly far ahead (a wall-clock
stamp sent to a simulated-time graph), or when the goal or any point of the planned path is
unreachable (stroke, joint angles, Jacobian condition number: thesis ch. 6 inverse
kinematics 6.33 through :func:`~smc_stewart.core.trajectory.limb_references`). A refused
setpoint changes nothing: the platform keeps its last valid plan.

Moves are :class:`~smc_stewart.core.trajectory.PoseTrajectory` point-to-point profiles; a
setpoint arriving during a move re-plans from the reference's current pose, velocity and
acceleration, so the reference stays smooth. Setpoints whose start time is in the future are
queued and start exactly at that time (deterministic in lockstep).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smc_stewart.core import rotations
from smc_stewart.core.compiled import IMPLEMENTATIONS, implementation
from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.kinematics import Pose, UnreachablePose, check_reachable
from smc_stewart.core.params import require_float, require_int
from smc_stewart.core.trajectory import (
    PoseTrajectory,
    TrajectoryLimits,
    TrajectorySample,
    limb_references,
)
from smc_stewart.interfaces import BASE_FRAME

__all__ = ['RejectedSetpoint', 'Setpoint', 'MotionPlanner', 'Reference']


class RejectedSetpoint(ValueError):  # noqa: N818 (reads as a verdict at call sites)
    """A setpoint that was refused; ``reason`` is the sentence shown to the user."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclass(order=True)
class Setpoint:
    """A validated goal pose and the time (s, on the graph's clock) its move starts."""

    start_time_s: float
    sequence: int
    goal: Pose = field(compare=False)
    stamp_ns: int = field(compare=False, default=0)


@dataclass
class Reference:
    """What the trajectory node publishes for one tick."""

    time_s: float
    sample: TrajectorySample
    elongations_m: np.ndarray  # (6,)
    elongation_rates_m_s: np.ndarray  # (6,)


class MotionPlanner:
    """Setpoint validation, a schedule of future setpoints and the active move.

    Parameters
    ----------
    geometry : PlatformGeometry
    limits : TrajectoryLimits
    max_schedule_ahead_s : float
        A setpoint starting further ahead than this (s) is refused as a clock mix-up.
    path_check_points : int
        Points of a planned move checked for reachability before it is accepted.
    max_queue : int
        Setpoints the schedule holds.
    implementation : str
        ``'reference'`` (default) or ``'compiled'``: :meth:`step` samples the move and its
        limb references in one compiled call
        (:class:`~smc_stewart.core.compiled.kinematics.PlannerKernels`, equal to the
        reference to round-off); planning and the path checks are the reference's either way.
    """

    def __init__(
        self,
        geometry: PlatformGeometry,
        limits: TrajectoryLimits,
        max_schedule_ahead_s: float = 3600.0,
        path_check_points: int = 65,
        max_queue: int = 256,
        implementation: str = 'reference',
    ) -> None:
        self.geometry = geometry
        self.limits = limits
        self.max_schedule_ahead_s = max_schedule_ahead_s
        self.path_check_points = path_check_points
        self.max_queue = max_queue
        self._queue: list[Setpoint] = []
        self._sequence = 0
        self._traj: PoseTrajectory | None = None
        self._traj_start_s = 0.0
        self._hold = Pose.home(geometry)
        self.now_s = 0.0
        self.accepted = 0
        self.rejected = 0
        self.last_rejection = ''
        if implementation not in IMPLEMENTATIONS:
            raise ValueError(
                f'implementation = {implementation!r}: must be one of {list(IMPLEMENTATIONS)}'
            )
        self.implementation = implementation
        self._kernels = None
        if implementation == 'compiled':
            from smc_stewart.core.compiled.kinematics import PlannerKernels

            self._kernels = PlannerKernels(geometry)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> MotionPlanner:
        return cls(
            PlatformGeometry.from_params(params),
            TrajectoryLimits.from_params(params),
            max_schedule_ahead_s=require_float(
                params, 'setpoints.max_schedule_ahead_s', 3600.0, min_value=0.0
            ),
            path_check_points=require_int(
                params, 'setpoints.path_check_points', 65, min_value=2, max_value=100000
            ),
            max_queue=require_int(params, 'setpoints.max_queue', 256, min_value=1),
            implementation=implementation(params),
        )

    # ---- setpoints ------------------------------------------------------------------------

    def validate(self, position_m, quaternion_xyzw, frame_id: str) -> Pose:
        """The goal pose of a setpoint, or :class:`RejectedSetpoint` saying why not."""
        if frame_id != BASE_FRAME:
            shown = repr(frame_id) if frame_id else 'empty'
            raise RejectedSetpoint(
                f"frame_id is {shown}: setpoints must be poses in frame '{BASE_FRAME}'"
            )
        position = np.asarray(position_m, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise RejectedSetpoint(f'position {position.tolist()} is not finite')
        reason = rotations.quaternion_error(quaternion_xyzw)
        if reason:
            raise RejectedSetpoint(reason)
        q = rotations.normalize_quaternion(quaternion_xyzw)
        goal = Pose(position, rotations.quaternion_to_matrix(q))
        try:
            check_reachable(self.geometry, goal.position_m, goal.rotation)
        except UnreachablePose as exc:
            raise RejectedSetpoint(f'goal unreachable: {exc.reason}') from exc
        return goal

    def submit(
        self, position_m, quaternion_xyzw, frame_id: str, start_time_s: float, stamp_ns: int = 0
    ) -> str:
        """Accept a setpoint (returns a one-line description) or raise RejectedSetpoint.

        A start time at or before :attr:`now_s` starts the move at once (planned and
        path-checked now); a later one is queued and checked when it starts.
        """
        try:
            goal = self.validate(position_m, quaternion_xyzw, frame_id)
            if not math.isfinite(start_time_s):
                raise RejectedSetpoint(f'start time {start_time_s} is not finite')
            ahead = start_time_s - self.now_s
            if ahead > self.max_schedule_ahead_s:
                raise RejectedSetpoint(
                    f'start time {start_time_s:.9g} s is {ahead:.6g} s ahead of the clock '
                    f'({self.now_s:.9g} s), more than setpoints.max_schedule_ahead_s = '
                    f'{self.max_schedule_ahead_s:g} s (wall-clock stamp sent to a '
                    'simulated-time graph?)'
                )
            if ahead <= 0:
                self._start(goal, self.now_s)
                self.accepted += 1
                return f'moving, {self._traj.duration_s:.6g} s'
            if len(self._queue) >= self.max_queue:
                raise RejectedSetpoint(f'schedule full ({self.max_queue} setpoints queued)')
            self._sequence += 1
            bisect.insort(self._queue, Setpoint(start_time_s, self._sequence, goal, stamp_ns))
            self.accepted += 1
            return f'scheduled at t = {start_time_s:.9g} s'
        except RejectedSetpoint as exc:
            self.rejected += 1
            self.last_rejection = exc.reason
            raise

    def _state_at(self, t_s: float) -> tuple[Pose, np.ndarray | None, np.ndarray | None]:
        if self._traj is None:
            return self._hold, None, None
        local = t_s - self._traj_start_s
        if local >= self._traj.duration_s:
            return self._traj.goal, None, None
        s = self._traj.sample(local)
        accel = np.concatenate([s.linear_acceleration_m_s2, s.angular_acceleration_rad_s2])
        return s.pose, s.twist, accel

    def _start(self, goal: Pose, t_s: float) -> None:
        """Plan from the reference state at ``t_s``, check the whole path, then adopt it."""
        start, velocity, acceleration = self._state_at(t_s)
        traj = PoseTrajectory.plan(
            start, goal, self.limits, start_velocity=velocity, start_acceleration=acceleration
        )
        times = np.linspace(0.0, traj.duration_s, self.path_check_points)
        try:
            limb_references(self.geometry, traj.sample(times), check=True)
        except UnreachablePose as exc:
            raise RejectedSetpoint(f'path unreachable: {exc.reason}') from exc
        self._traj = traj
        self._traj_start_s = t_s

    def hold_at(self, pose: Pose, t_s: float) -> None:
        """Drop the move and the schedule; hold ``pose`` (the measured pose after a safe hold)."""
        self._traj = None
        self._queue.clear()
        self._hold = pose
        self.now_s = t_s

    @property
    def queued(self) -> int:
        return len(self._queue)

    @property
    def moving(self) -> bool:
        return self._traj is not None and self.now_s - self._traj_start_s < self._traj.duration_s

    # ---- per tick -------------------------------------------------------------------------

    def step(self, t_s: float) -> tuple[Reference, list[tuple[Setpoint, str]]]:
        """The reference at tick time ``t_s``; starts due setpoints first.

        Returns the reference and the verdicts on setpoints that started (or were refused)
        at this tick, as ``(setpoint, '')`` for a start or ``(setpoint, reason)``.
        """
        verdicts: list[tuple[Setpoint, str]] = []
        while self._queue and self._queue[0].start_time_s <= t_s:
            sp = self._queue.pop(0)
            try:
                # Start at the scheduled time itself (not the tick), so timing is exact.
                self._start(sp.goal, max(sp.start_time_s, self.now_s))
                verdicts.append((sp, ''))
            except RejectedSetpoint as exc:
                self.rejected += 1
                self.last_rejection = exc.reason
                verdicts.append((sp, exc.reason))
        self.now_s = t_s
        if self._kernels is not None:
            return self._compiled_reference(t_s), verdicts
        if self._traj is None:
            sample = _rest_sample(self._hold, t_s)
        else:
            sample = self._traj.sample(t_s - self._traj_start_s)
        elongations, rates = limb_references(self.geometry, sample, check=False)
        return Reference(t_s, sample, elongations, rates), verdicts

    def _compiled_reference(self, t_s: float) -> Reference:
        """The reference of :meth:`step` at ``t_s`` through the compiled kernels."""
        if self._traj is None:
            sample = _rest_sample(self._hold, t_s)
            elongations, rates = self._kernels.rest(self._hold)
        else:
            sample, elongations, rates = self._kernels.sample(self._traj, t_s - self._traj_start_s)
        return Reference(t_s, sample, elongations, rates)


def _rest_sample(pose: Pose, t_s: float) -> TrajectorySample:
    zero = np.zeros(3)
    return TrajectorySample(
        time_s=np.asarray(t_s),
        position_m=pose.position_m,
        rotation=pose.rotation,
        linear_velocity_m_s=zero,
        angular_velocity_rad_s=zero,
        linear_acceleration_m_s2=zero,
        angular_acceleration_rad_s2=zero,
    )
