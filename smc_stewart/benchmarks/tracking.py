"""The thesis experiments as a benchmark table (ARCHITECTURE.md section 4), in simulation.

Every row is a closed loop at ``rate_hz`` with the graph's one period of transport delay
(:func:`smc_stewart.core.simulation.simulate_limb`, the same plants and controllers the bridge
and the limb controller nodes run), errors on the TRUE positions (not the sensors):

- piezo alone, SMC + disturbance observer: 1 Hz sine 11 +/- 11 um, 5 nm and 1 nm steps
  (thesis Sec. 4.3);
- one dual-stage limb: 0.5, 1 and 1.5 mm sigmoids (Sec. 5.3-5.5);
- the platform: p_x sigmoids of 0.2 mm, 0.1 mm and 50 um, other coordinates held (Sec. 7.3);
  limb references by inverse kinematics (6.33), the six limbs simulated together, and the
  platform pose by forward kinematics of the true limb lengths.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from smc_stewart.benchmarks.tracking_plot import Trace
from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.kinematics import Pose, forward_kinematics
from smc_stewart.core.params import require_float
from smc_stewart.core.simulation import sigmoid_profile, simulate_limb
from smc_stewart.core.trajectory import PoseTrajectory, TrajectoryLimits, limb_references

LIMB_CONTROLLERS = ('smc_dob_dual', 'smc_dob_single', 'pid_dual', 'pid_single')
PIEZO_CONTROLLER = 'smc_dob'
HOLD_BEFORE_S = 0.5  # rest before each move (s): the start-up transient is not scored
SETTLE_AFTER_S = 0.5  # rest after each move, scored (s)
MOVE_DURATION_S = 1.0  # duration of the sigmoid moves (s)
PIEZO_BIAS_M = 10e-6  # the piezo steps start from mid-stroke (m)


@dataclass(frozen=True)
class Row:
    scenario: str
    controller: str
    rms_error_m: float
    max_error_m: float
    error_of: str

    def to_json(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _period(params: Mapping[str, Any]) -> float:
    return 1.0 / require_float(params, 'rate_hz', min_value=1.0)


def _piezo_metrics(res, reference: np.ndarray) -> tuple[float, float]:
    """Errors of the piezo extension itself (the nut, unpowered, is not part of the loop)."""
    error = (reference - res.piezo_extension_m)[:, res.window]
    return float(np.sqrt(np.mean(error**2))), float(np.abs(error).max())


def _keep(traces, scenario, controller, time_s, error_m, window, move_s=None) -> None:
    """Store a row's scored error signal in ``traces[scenario][controller]`` (if given)."""
    if traces is not None:
        traces.setdefault(scenario, {})[controller] = Trace(time_s[window], error_m, move_s)


def piezo_rows(params: Mapping[str, Any], traces: dict | None = None) -> list[Row]:
    """The piezo-alone rows; ``traces`` (optional) receives each row's error signal."""
    ts = _period(params)
    t = np.arange(int(round(3.0 / ts))) * ts
    w = 2.0 * np.pi
    rows = []
    ref = (11e-6 + 11e-6 * np.sin(w * t))[None]
    sine = simulate_limb(
        params, 'piezo', ref, (11e-6 * w * np.cos(w * t))[None], evaluate_from_s=1.0
    )  # fmt: skip
    rows.append(
        Row('piezo_sine_1hz', PIEZO_CONTROLLER, *_piezo_metrics(sine, ref), 'piezo extension')
    )
    _keep(traces, 'piezo_sine_1hz', PIEZO_CONTROLLER, sine.time_s,
          (ref - sine.piezo_extension_m)[0, sine.window], sine.window)  # fmt: skip
    for name, step_m in (('piezo_step_5nm', 5e-9), ('piezo_step_1nm', 1e-9)):
        n = int(round(2.0 / ts))
        ref = np.full((1, n), PIEZO_BIAS_M)
        ref[0, int(round(1.0 / ts)) :] += step_m
        res = simulate_limb(params, 'piezo', ref, np.zeros_like(ref), evaluate_from_s=1.1)
        # A step is judged relative to the level before it: the extension is measured as tip
        # minus encoder, whose absolute offset (within one 16.5 nm count) is not the loop's.
        z = res.piezo_extension_m[0]
        before = z[int(round(0.8 / ts)) : int(round(1.0 / ts))].mean()
        error = ((z - before) - (ref[0] - PIEZO_BIAS_M))[res.window]
        _keep(traces, name, PIEZO_CONTROLLER, res.time_s, error, res.window, (1.0, 1.0 + ts))
        rows.append(
            Row(name, PIEZO_CONTROLLER, float(np.sqrt(np.mean(error**2))),
                float(np.abs(error).max()), 'piezo step, relative to the level before it')
        )  # fmt: skip
    return rows


LIMB_SCENARIOS = (
    ('limb_sigmoid_0.5mm', 0.5e-3),
    ('limb_sigmoid_1mm', 1.0e-3),
    ('limb_sigmoid_1.5mm', 1.5e-3),
)


def limb_sigmoid(params: Mapping[str, Any], amplitude_m: float, mode: str):
    """One limb row's simulation: a sigmoid of ``amplitude_m`` in ``mode`` (SimulationResult)."""
    ref, rate = sigmoid_profile(
        amplitude_m, MOVE_DURATION_S, _period(params), start_s=HOLD_BEFORE_S,
        total_s=HOLD_BEFORE_S + MOVE_DURATION_S + SETTLE_AFTER_S,
    )  # fmt: skip
    return simulate_limb(params, mode, ref, rate, evaluate_from_s=HOLD_BEFORE_S)


def limb_rows(params: Mapping[str, Any], traces: dict | None = None) -> list[Row]:
    """The single-limb sigmoid rows; ``traces`` (optional) receives each row's error."""
    rows = []
    for name, amplitude in LIMB_SCENARIOS:
        for mode in LIMB_CONTROLLERS:
            res = limb_sigmoid(params, amplitude, mode)
            rows.append(Row(name, mode, *_metrics(res), 'limb tip'))
            _keep(traces, name, mode, res.time_s, res.error_m[0, res.window], res.window,
                  (HOLD_BEFORE_S, HOLD_BEFORE_S + MOVE_DURATION_S))  # fmt: skip
    return rows


class PlatformMove(NamedTuple):
    """A platform row's p_x sigmoid from home: the pose samples and the limb references."""

    geometry: PlatformGeometry
    home: Pose
    duration_s: float  # of the move itself, after HOLD_BEFORE_S
    sample: Any  # PoseTrajectory.sample at the loop period
    elongation_m: np.ndarray  # (6, N)
    rate_m_s: np.ndarray  # (6, N)

    def position_error_m(self, tip_position_m: np.ndarray) -> np.ndarray:
        """Platform position error (m) from forward kinematics of the true limb lengths;
        ``tip_position_m`` (..., N, 6) -> (..., N)."""
        lengths = self.geometry.home_lengths_m + tip_position_m
        fk = forward_kinematics(self.geometry, lengths, seed=self.home)
        return np.linalg.norm(fk.position_m - self.sample.position_m, axis=-1)


def platform_move(params: Mapping[str, Any], px_m: float) -> PlatformMove:
    """The p_x move of ``px_m`` (m), ``HOLD_BEFORE_S`` at rest before it and
    ``SETTLE_AFTER_S`` after, limb references by inverse kinematics (6.33)."""
    ts = _period(params)
    geometry = PlatformGeometry.from_params(params)
    limits = TrajectoryLimits.from_params({**params, 'trajectory.min_duration_s': MOVE_DURATION_S})
    home = Pose.home(geometry)
    goal = Pose(home.position_m + [px_m, 0.0, 0.0], np.eye(3))
    move = PoseTrajectory.plan(home, goal, limits)
    total = HOLD_BEFORE_S + move.duration_s + SETTLE_AFTER_S
    t = np.arange(int(round(total / ts)) + 1) * ts
    sample = move.sample(t - HOLD_BEFORE_S)
    elongation, rate = limb_references(geometry, sample)
    return PlatformMove(geometry, home, move.duration_s, sample, elongation.T, rate.T)


PLATFORM_SCENARIOS = (
    ('platform_px_0.2mm', 0.2e-3),
    ('platform_px_0.1mm', 0.1e-3),
    ('platform_px_50um', 50e-6),
)


def platform_row(
    params: Mapping[str, Any], scenario: str, move: PlatformMove, mode: str,
    traces: dict | None = None,
) -> Row:  # fmt: skip
    """One platform row: ``move`` (:func:`platform_move`) with every limb in ``mode``."""
    res = simulate_limb(
        params, mode, move.elongation_m, move.rate_m_s, evaluate_from_s=HOLD_BEFORE_S
    )  # fmt: skip
    error = move.position_error_m(res.tip_position_m.T)[res.window]
    _keep(traces, scenario, mode, res.time_s, error, res.window,
          (HOLD_BEFORE_S, HOLD_BEFORE_S + move.duration_s))  # fmt: skip
    return Row(scenario, mode, float(np.sqrt(np.mean(error**2))), float(error.max()),
               'platform position (FK of true limb lengths)')  # fmt: skip


def platform_rows(params: Mapping[str, Any], traces: dict | None = None) -> list[Row]:
    """The platform p_x rows; ``traces`` (optional) receives each row's error signal."""
    rows = []
    for name, px in PLATFORM_SCENARIOS:
        move = platform_move(params, px)
        rows += [platform_row(params, name, move, mode, traces) for mode in LIMB_CONTROLLERS]
    return rows


def _metrics(res) -> tuple[float, float]:
    return float(np.max(res.rms_error_m)), float(np.max(res.max_error_m))


GROUPS: dict[str, Callable[..., list[Row]]] = {
    'piezo': piezo_rows,
    'limb': limb_rows,
    'platform': platform_rows,
}


def run(
    params: Mapping[str, Any], groups=tuple(GROUPS), progress=None, traces: dict | None = None
) -> list[Row]:
    """All rows of the chosen groups; ``progress(done, total, name)`` after each group;
    ``traces`` (optional) receives ``traces[group][scenario][controller]`` error signals.

    ``plant.perturbation.*`` (e.g. ``config/presets/plant_errors_plus30.yaml``) changes only
    the true plants, never the controllers' nominal design: the no-retuning case.
    """
    rows: list[Row] = []
    for k, group in enumerate(groups):
        rows += GROUPS[group](params, None if traces is None else traces.setdefault(group, {}))
        if progress is not None:
            progress(k + 1, len(groups), group)
    return rows
