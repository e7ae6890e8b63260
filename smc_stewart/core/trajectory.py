"""Point-to-point platform trajectories in pose space and the limb references they imply.

The thesis drives the platform with "sigmoid" references of the plate coordinates (Figures
6.4-6.11 and 7.4-7.11: ``p_x`` moved, every other coordinate held) and turns each sample
into limb elongations with the inverse kinematics (6.33). It plots the sigmoid but gives no
formula. We use a logistic sigmoid of a warped time, which reaches its end points exactly
with every derivative zero there (so a reference starts and stops without a velocity or
acceleration step), next to the quintic minimum-jerk profile.

A move runs along a straight line in pose space: position ``p(t) = p0 + q_p(t)`` and
orientation ``R(t) = R0 exp([q_r(t)]x)`` with ``q = [q_p; q_r]`` (6,) and one normalised
time ``tau = t / T`` for all six coordinates, so they start and finish together
(synchronised). From rest, ``q(t) = delta s(tau)``. From a moving start with velocity
``v0`` and acceleration ``a0`` (in ``q`` coordinates), the quintic Hermite terms are added:

.. math:: q(t) = \\delta\\, s(\\tau) + T v_0 H_1(\\tau) + T^2 a_0 H_2(\\tau)

with ``H1 = tau - 6 tau^3 + 8 tau^4 - 3 tau^5`` and
``H2 = (tau^2 - 3 tau^3 + 3 tau^4 - tau^5) / 2``: they carry the start velocity and
acceleration and vanish, with their first two derivatives, at ``tau = 1``. A new setpoint
during a move therefore continues the reference with continuous position, velocity and
acceleration. The duration ``T`` is the shortest that keeps the linear and angular speed and
acceleration within the configured limits, rounded up to whole loop periods.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from smc_stewart.core import rotations
from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.kinematics import (
    Pose,
    UnreachablePose,
    inverse_kinematics,
    lengths_and_jacobian,
)
from smc_stewart.core.params import ConfigError, require_float, require_str

__all__ = [
    'PROFILES',
    'SigmoidProfile',
    'QuinticProfile',
    'TrajectoryLimits',
    'TrajectorySample',
    'PoseTrajectory',
    'limb_references',
]

# Points of normalised time on which a moving-start move is checked against the limits.
_LIMIT_CHECK_POINTS = 257
# Duration search for a moving start: bracketing factor, its maximum number of steps
# (1.25^60 ~ 6e5 times the rest-to-rest duration) and bisection steps (1e-4 relative).
_GRID_RATIO = 1.25
_GRID_STEPS = 60
_BISECTION_STEPS = 12
# Relative slack on the limits, for round-off in the peak computations.
_LIMIT_SLACK = 1e-9


class _Profile:
    """Common part of the rest-to-rest profiles ``s(tau)``, ``s(0) = 0``, ``s(1) = 1``."""

    name = ''

    def evaluate(self, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``s``, ``ds/dtau`` and ``d2s/dtau2`` at ``tau`` (clipped to [0, 1])."""
        raise NotImplementedError

    def _peaks(self) -> tuple[float, float]:
        """Peak |s'| and |s''| from a dense grid refined around the maxima."""
        tau = np.linspace(0.0, 1.0, 20001)
        peaks = []
        for order in (1, 2):
            values = np.abs(self.evaluate(tau)[order])
            k = int(np.argmax(values))
            fine = np.linspace(tau[max(k - 1, 0)], tau[min(k + 1, tau.size - 1)], 2001)
            peaks.append(float(np.max(np.abs(self.evaluate(fine)[order]))))
        return peaks[0], peaks[1]


class SigmoidProfile(_Profile):
    """Logistic sigmoid of warped time: ``s = 1 / (1 + exp(-k (2 tau - 1) / (tau (1 - tau))))``.

    The warp ``g(tau) = k (2 tau - 1) / (tau (1 - tau))`` maps (0, 1) onto the whole real
    line, so ``s`` reaches 0 and 1 exactly at the ends with all derivatives zero (it equals
    ``f(tau) / (f(tau) + f(1 - tau))`` with ``f(x) = exp(-k/x)``). ``k = 1`` gives a peak
    ``s'`` of 2 (quintic: 1.875); a larger ``k`` makes the middle steeper.

    Parameters
    ----------
    steepness : float
        ``k > 0``.
    """

    name = 'sigmoid'

    def __init__(self, steepness: float = 1.0):
        if not (math.isfinite(steepness) and steepness > 0):
            raise ValueError(f'sigmoid steepness = {steepness!r}: must be finite and > 0')
        self.steepness = float(steepness)
        self.peak_velocity, self.peak_acceleration = _sigmoid_peaks(self.steepness)

    def evaluate(self, tau):
        t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
        k = self.steepness
        inner = (t > 0) & (t < 1)
        ti = np.where(inner, t, 0.5)
        # Near the ends g, g' and g'' overflow while exp(-|g|) underflows to 0: the
        # derivatives are then exactly 0 (and 0 * inf must not leak out as NaN).
        with np.errstate(over='ignore', divide='ignore', invalid='ignore', under='ignore'):
            D = ti * (1 - ti)
            g = k * (2 * ti - 1) / D
            g1 = k * (2 * ti * ti - 2 * ti + 1) / D**2
            g2 = 2 * k * (2 * ti - 1) * (ti * ti - ti + 1) / D**3
            e = np.exp(-np.abs(g))  # in [0, 1]: no overflow on either side
            sig = np.where(g >= 0, 1 / (1 + e), e / (1 + e))
            dsig = e / (1 + e) ** 2  # sigma (1 - sigma)
            live = inner & (e > 0)
            s1 = np.where(live, dsig * g1, 0.0)
            s2 = np.where(live, dsig * (1 - 2 * sig) * g1 * g1 + dsig * g2, 0.0)
        s = np.where(inner, sig, np.where(t >= 1, 1.0, 0.0))
        return s, s1, s2


@functools.lru_cache(maxsize=16)
def _sigmoid_peaks(steepness: float) -> tuple[float, float]:
    """Peak |s'| and |s''| of the sigmoid (computed once per steepness)."""
    profile = SigmoidProfile.__new__(SigmoidProfile)
    profile.steepness = steepness
    return profile._peaks()


class QuinticProfile(_Profile):
    """Minimum-jerk quintic ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` (peaks s' 15/8, s'' 10/sqrt 3)."""

    name = 'quintic'

    def __init__(self):
        self.peak_velocity = 15 / 8
        self.peak_acceleration = 10 / math.sqrt(3)

    def evaluate(self, tau):
        t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
        t2 = t * t
        s = t2 * t * (10 - 15 * t + 6 * t2)
        s1 = 30 * t2 * (1 - 2 * t + t2)
        s2 = 60 * t * (1 - 3 * t + 2 * t2)
        return s, s1, s2


PROFILES = ('sigmoid', 'quintic')


def _hermite(tau):
    """Quintic Hermite terms for the start velocity (H1) and acceleration (H2) and derivatives."""
    t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    t2, t3 = t * t, t * t * t
    h1 = t - 6 * t3 + 8 * t2 * t2 - 3 * t3 * t2
    h1d = 1 - 18 * t2 + 32 * t3 - 15 * t2 * t2
    h1dd = -36 * t + 96 * t2 - 60 * t3
    h2 = 0.5 * (t2 - 3 * t3 + 3 * t2 * t2 - t3 * t2)
    h2d = 0.5 * (2 * t - 9 * t2 + 12 * t3 - 5 * t2 * t2)
    h2dd = 0.5 * (2 - 18 * t + 36 * t2 - 20 * t3)
    return (h1, h1d, h1dd), (h2, h2d, h2dd)


@dataclass(frozen=True)
class TrajectoryLimits:
    """Motion limits and profile of point-to-point moves (``trajectory.*`` in platform.yaml).

    Attributes
    ----------
    max_velocity_m_s, max_acceleration_m_s2 : float
        Limits on the speed and acceleration of P (Euclidean norm).
    max_angular_velocity_rad_s, max_angular_acceleration_rad_s2 : float
        Limits on the norm of the angular velocity and acceleration.
    min_duration_s : float
        Shortest move.
    rate_hz : float
        Loop rate: durations are whole periods, samples fall on ticks.
    profile : str
        ``'sigmoid'`` or ``'quintic'``.
    sigmoid_steepness : float
        ``k`` of :class:`SigmoidProfile`.
    """

    max_velocity_m_s: float = 0.005
    max_angular_velocity_rad_s: float = 0.05
    max_acceleration_m_s2: float = 0.05
    max_angular_acceleration_rad_s2: float = 0.5
    min_duration_s: float = 0.1
    rate_hz: float = 1000.0
    profile: str = 'sigmoid'
    sigmoid_steepness: float = 1.0

    def __post_init__(self):
        for name in (
            'max_velocity_m_s',
            'max_angular_velocity_rad_s',
            'max_acceleration_m_s2',
            'max_angular_acceleration_rad_s2',
            'rate_hz',
            'sigmoid_steepness',
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"'{name}' = {value!r}: must be finite and > 0")
        if not (math.isfinite(self.min_duration_s) and self.min_duration_s >= 0):
            raise ConfigError(f"'min_duration_s' = {self.min_duration_s!r}: must be >= 0")
        if self.profile not in PROFILES:
            raise ConfigError(f"'profile' = {self.profile!r}: must be one of {list(PROFILES)}")

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> TrajectoryLimits:
        """From flattened parameters: ``trajectory.*`` and ``rate_hz`` (system.yaml)."""

        def positive(key):
            return require_float(params, key, min_value=0.0, min_inclusive=False)

        return cls(
            max_velocity_m_s=positive('trajectory.max_velocity_m_s'),
            max_angular_velocity_rad_s=positive('trajectory.max_angular_velocity_rad_s'),
            max_acceleration_m_s2=positive('trajectory.max_acceleration_m_s2'),
            max_angular_acceleration_rad_s2=positive('trajectory.max_angular_acceleration_rad_s2'),
            min_duration_s=require_float(params, 'trajectory.min_duration_s', min_value=0.0),
            rate_hz=positive('rate_hz'),
            profile=require_str(params, 'trajectory.profile', choices=PROFILES),
            sigmoid_steepness=positive('trajectory.sigmoid_steepness'),
        )

    def make_profile(self, name: str | None = None) -> _Profile:
        """The profile object named ``name`` (default: the configured one)."""
        name = self.profile if name is None else name
        if name == 'sigmoid':
            return SigmoidProfile(self.sigmoid_steepness)
        if name == 'quintic':
            return QuinticProfile()
        raise ValueError(f'unknown profile {name!r}: must be one of {list(PROFILES)}')

    @property
    def period_s(self) -> float:
        """Loop period ``1 / rate_hz`` (s)."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True, eq=False)
class TrajectorySample:
    """Reference state at time(s) ``time_s`` (shape ``(...)``), all in frame ``base``."""

    time_s: np.ndarray
    position_m: np.ndarray  # (..., 3)
    rotation: np.ndarray  # (..., 3, 3)
    linear_velocity_m_s: np.ndarray  # (..., 3)
    angular_velocity_rad_s: np.ndarray  # (..., 3)
    linear_acceleration_m_s2: np.ndarray  # (..., 3)
    angular_acceleration_rad_s2: np.ndarray  # (..., 3)

    @property
    def quaternion_xyzw(self) -> np.ndarray:
        """Orientation as quaternions ``(..., 4)`` ``(x, y, z, w)``."""
        return rotations.matrix_to_quaternion(self.rotation)

    @property
    def pose(self) -> Pose:
        """Position and orientation as a :class:`Pose`."""
        return Pose(self.position_m, self.rotation)

    @property
    def twist(self) -> np.ndarray:
        """``[v; omega]`` ``(..., 6)`` (m/s, rad/s), the input of the Jacobian."""
        return np.concatenate([self.linear_velocity_m_s, self.angular_velocity_rad_s], axis=-1)


def _six(name: str, value) -> np.ndarray:
    arr = np.zeros(6) if value is None else np.asarray(value, dtype=float)
    if arr.shape != (6,) or not np.all(np.isfinite(arr)):
        raise ValueError(
            f'{name} must be 6 finite numbers [linear (3); angular (3)], got {value!r}'
        )
    return arr


class PoseTrajectory:
    """A synchronised point-to-point move in pose space; build it with :meth:`plan`.

    Attributes
    ----------
    start, goal : Pose
    duration_s : float
    profile : SigmoidProfile or QuinticProfile
    within_limits : bool
        False only when a moving start made the limits impossible to honour (start speed
        or acceleration already beyond them); the duration then minimises the excess.
    """

    def __init__(self, start, goal, duration_s, profile, start_velocity, start_acceleration):
        self.start = start
        self.goal = goal
        self.duration_s = float(duration_s)
        self.profile = profile
        R0 = start.rotation
        # Displacement and boundary terms in the coordinates q = [p - p0; log(R0^T R)].
        self._delta = np.concatenate(
            [goal.position_m - start.position_m, rotations.matrix_to_rotvec(R0.T @ goal.rotation)]
        )
        v0, a0 = start_velocity, start_acceleration
        self._v0 = np.concatenate([v0[:3], R0.T @ v0[3:]])
        self._a0 = np.concatenate([a0[:3], R0.T @ a0[3:]])
        self._rotates = bool(np.any(self._delta[3:]) or np.any(v0[3:]) or np.any(a0[3:]))
        self.within_limits = True

    @classmethod
    def plan(
        cls,
        start: Pose,
        goal: Pose,
        limits: TrajectoryLimits,
        *,
        profile: str | None = None,
        start_velocity=None,
        start_acceleration=None,
    ) -> PoseTrajectory:
        """The shortest move from ``start`` to ``goal`` within ``limits``.

        Parameters
        ----------
        start, goal : Pose
            Single poses in frame ``base``.
        limits : TrajectoryLimits
        profile : str, optional
            ``'sigmoid'`` or ``'quintic'``; default ``limits.profile``.
        start_velocity, start_acceleration : array_like (6,), optional
            ``[v; omega]`` (m/s, rad/s) and ``[a; alpha]`` (m/s^2, rad/s^2) at the start, in
            frame ``base``; default zero (a move from rest).
        """
        for name, pose in (('start', start), ('goal', goal)):
            if pose.position_m.shape != (3,) or pose.rotation.shape != (3, 3):
                raise ValueError(f'{name} must be a single pose')
            reason = rotations.rotation_matrix_error(pose.rotation)
            if reason or not np.all(np.isfinite(pose.position_m)):
                raise ValueError(f'{name} pose is invalid: {reason or "position is not finite"}')
        v0 = _six('start_velocity', start_velocity)
        a0 = _six('start_acceleration', start_acceleration)
        shape = limits.make_profile(profile)
        traj = cls(start, goal, 1.0, shape, v0, a0)
        if not (np.any(v0) or np.any(a0)):
            duration = traj._rest_duration(limits)
        else:
            duration = traj._moving_duration(limits)
        periods = math.ceil(duration * limits.rate_hz - 1e-9)
        traj.duration_s = max(periods, 1) / limits.rate_hz
        if np.any(v0) or np.any(a0):
            traj.within_limits = traj._excess(traj.duration_s, limits) <= 1 + 1e-6
        return traj

    def _rest_duration(self, limits: TrajectoryLimits) -> float:
        """Closed form from rest: peaks are ``|delta| s'_max / T`` and ``|delta| s''_max / T^2``.

        For the rotation the axis is fixed, so ``|omega| = |dq_r/dt|`` exactly.
        """
        dp = float(np.linalg.norm(self._delta[:3]))
        dr = float(np.linalg.norm(self._delta[3:]))
        v, a = self.profile.peak_velocity, self.profile.peak_acceleration
        return max(
            limits.min_duration_s,
            dp * v / limits.max_velocity_m_s,
            dr * v / limits.max_angular_velocity_rad_s,
            math.sqrt(dp * a / limits.max_acceleration_m_s2),
            math.sqrt(dr * a / limits.max_angular_acceleration_rad_s2),
        )

    def _excess(self, duration_s: float, limits: TrajectoryLimits) -> float:
        """Largest ratio of |v|, |omega|, |a|, |alpha| to its limit over the move."""
        tau = np.linspace(0.0, 1.0, _LIMIT_CHECK_POINTS)
        s = self._evaluate(tau * duration_s, duration_s)
        norms = (
            np.linalg.norm(s.linear_velocity_m_s, axis=-1) / limits.max_velocity_m_s,
            np.linalg.norm(s.angular_velocity_rad_s, axis=-1) / limits.max_angular_velocity_rad_s,
            np.linalg.norm(s.linear_acceleration_m_s2, axis=-1) / limits.max_acceleration_m_s2,
            np.linalg.norm(s.angular_acceleration_rad_s2, axis=-1)
            / limits.max_angular_acceleration_rad_s2,
        )
        return float(max(np.max(n) for n in norms))

    def _moving_duration(self, limits: TrajectoryLimits) -> float:
        """Shortest duration honouring the limits from a moving start.

        The peaks are not monotonic in ``T`` (a start acceleration held longer builds up
        speed), so: bracket from the rest-to-rest duration by factors of
        :data:`_GRID_RATIO` (down while feasible, else up until feasible), then bisect the
        bracket. Without any feasible duration (a start already beyond the limits), the
        tried duration with the smallest excess is used.
        """
        low = max(limits.min_duration_s, limits.period_s)

        def feasible(duration):
            return self._excess(duration, limits) <= 1 + _LIMIT_SLACK

        duration = max(low, self._rest_duration(limits))
        tried = {}
        if feasible(duration):
            while duration > low:
                smaller = max(low, duration / _GRID_RATIO)
                if not feasible(smaller):
                    bracket = (smaller, duration)
                    break
                duration = smaller
            else:
                return low
        else:
            for _ in range(_GRID_STEPS):
                tried[duration] = self._excess(duration, limits)
                bigger = duration * _GRID_RATIO
                if feasible(bigger):
                    bracket = (duration, bigger)
                    break
                duration = bigger
            else:
                return min(tried, key=tried.get)
        lo, hi = bracket
        for _ in range(_BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            if feasible(mid):
                hi = mid
            else:
                lo = mid
        return hi

    def sample(self, t_s) -> TrajectorySample:
        """Reference at time(s) ``t_s`` (s from the start; scalar or array, clamped to [0, T]).

        Before 0 the start state is returned, after ``duration_s`` the goal at rest.
        """
        return self._evaluate(np.asarray(t_s, dtype=float), self.duration_s)

    def _evaluate(self, t: np.ndarray, T: float) -> TrajectorySample:
        tau = t / T
        s, s1, s2 = self.profile.evaluate(tau)
        (h1, h1d, h1dd), (h2, h2d, h2dd) = _hermite(tau)
        d, v0, a0 = self._delta, self._v0, self._a0
        c = (..., None)
        q = d * s[c] + T * v0 * h1[c] + T * T * a0 * h2[c]
        qd = d * (s1 / T)[c] + v0 * h1d[c] + T * a0 * h2d[c]
        qdd = d * (s2 / T**2)[c] + v0 * (h1dd / T)[c] + a0 * h2dd[c]
        R0 = self.start.rotation
        if self._rotates:
            R_rel, omega_body, alpha_body = rotations.exp_with_rates(
                q[..., 3:], qd[..., 3:], qdd[..., 3:]
            )
            R = R0 @ R_rel
        else:  # a pure translation: the orientation stays R0
            R = np.broadcast_to(R0, t.shape + (3, 3)).copy()
            omega_body = alpha_body = np.zeros(t.shape + (3,))
        return TrajectorySample(
            time_s=t,
            position_m=self.start.position_m + q[..., :3],
            rotation=R,
            linear_velocity_m_s=qd[..., :3],
            angular_velocity_rad_s=(R @ omega_body[..., None])[..., 0],
            linear_acceleration_m_s2=qdd[..., :3],
            angular_acceleration_rad_s2=(R @ alpha_body[..., None])[..., 0],
        )

    def sample_times(self, rate_hz: float) -> np.ndarray:
        """Tick times ``0, 1/rate, ..., duration_s`` (s) at the loop rate."""
        n = int(round(self.duration_s * rate_hz))
        return np.arange(n + 1) / rate_hz

    def replan(self, t_s: float, goal: Pose, limits: TrajectoryLimits, **kwargs) -> PoseTrajectory:
        """A new move to ``goal`` starting from this one's state at ``t_s`` (pose, velocity,
        acceleration), so the reference stays continuous to the second derivative."""
        now = self.sample(float(t_s))
        return PoseTrajectory.plan(
            now.pose,
            goal,
            limits,
            profile=kwargs.pop('profile', self.profile.name),
            start_velocity=now.twist,
            start_acceleration=np.concatenate(
                [now.linear_acceleration_m_s2, now.angular_acceleration_rad_s2]
            ),
            **kwargs,
        )


def limb_references(
    geometry: PlatformGeometry, sample: TrajectorySample, *, check: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Limb elongations (m) and elongation rates (m/s), ``(..., 6)``, of trajectory samples.

    Elongations come from the inverse kinematics (6.33), rates from the Jacobian applied to
    the twist ``[v; omega]``.

    Raises
    ------
    UnreachablePose
        When ``check`` and a sample is unreachable; names its time and the reason.
    """
    if not check:
        # Per tick (the path was checked when it was planned): lengths and Jacobian only,
        # without the verdict's condition number and limit checks.
        lengths, J = lengths_and_jacobian(geometry, sample.position_m, sample.rotation)
        rates = (J @ sample.twist[..., None])[..., 0]
        return lengths - geometry.home_lengths_m, rates
    ik = inverse_kinematics(geometry, sample.position_m, sample.rotation)
    if check:
        reachable = np.asarray(ik.reachable)
        if not np.all(reachable):
            k = tuple(int(i) for i in np.argwhere(~reachable)[0])
            reason = ik.reason if reachable.ndim == 0 else ik.reason[k]
            t = float(np.asarray(sample.time_s)[k])
            raise UnreachablePose(f'trajectory sample at t = {t:.6g} s: {reason}')
    rates = (ik.jacobian @ sample.twist[..., None])[..., 0]
    return ik.elongations_m, rates
