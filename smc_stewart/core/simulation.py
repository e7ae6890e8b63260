"""Core-only closed-loop simulation of limb controllers and plants, with the transport delay.

The plant side ticks as the bridge node does, through the same object
(:class:`~smc_stewart.core.plant_loop.PlantLoop`: advance, sample, apply), and the controller
steps in between, as the limb controllers do. Timing per tick ``k``
(``control.transport_delay_samples = d``; the ROS graph has ``d = 1``):

1. the period since ``k - 1`` passes and the sensors are read: ``y(k)``;
2. the controller computes ``u(k)`` from ``r(k)`` and ``y(k)``;
3. the plant holds ``u(k - d)`` over the coming period (the command computed ``d`` ticks
   ago; before the first one arrives, the safe hold: no current, the piezo at 0 V).

Metrics use the true tip position (not the measurement): ``error = r - q2``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smc_stewart.core.dual_stage import PiezoController, make_limb_controller
from smc_stewart.core.dual_stage_limb import DualStageLimbPlant, make_limb_plant
from smc_stewart.core.limb_config import LimbControlConfig
from smc_stewart.core.params import require_float, require_int
from smc_stewart.core.plant_loop import PlantLoop
from smc_stewart.core.trajectory import SigmoidProfile

__all__ = ['SimulationResult', 'sigmoid_profile', 'simulate', 'simulate_limb']


@dataclass
class SimulationResult:
    """Signals have shape ``(n, N)`` (limb index first, time last); metrics shape ``(n,)``.

    Attributes
    ----------
    time_s : ndarray (N,)
    reference_m, tip_position_m, macro_position_m, piezo_extension_m, error_m : ndarray (n, N)
        ``error_m = reference_m - tip_position_m`` (true positions).
    current_a, voltage_v : ndarray (n, N)
        Commands as applied to the plant.
    rms_error_m, max_error_m : ndarray (n,)
        RMS and largest absolute error over the evaluation window.
    window : slice
        Samples the metrics cover.
    diagnostics : dict
        The controller's :meth:`diagnostics` at the end.
    """

    time_s: np.ndarray
    reference_m: np.ndarray
    tip_position_m: np.ndarray
    macro_position_m: np.ndarray
    piezo_extension_m: np.ndarray
    current_a: np.ndarray
    voltage_v: np.ndarray
    error_m: np.ndarray
    rms_error_m: np.ndarray
    max_error_m: np.ndarray
    window: slice
    diagnostics: dict[str, Any] = field(default_factory=dict)


def sigmoid_profile(
    amplitude_m: float | np.ndarray,
    duration_s: float,
    period_s: float,
    start_s: float = 0.0,
    total_s: float | None = None,
    steepness: float = 1.0,
    n: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Thesis-style sigmoid from 0 to ``amplitude_m``: position and velocity, shape (n, N).

    The trajectory node's profile (:class:`~smc_stewart.core.trajectory.SigmoidProfile`,
    flat ends) sampled at the loop period: 0 before ``start_s``, the amplitude after
    ``start_s + duration_s``.
    """
    total = start_s + duration_s if total_s is None else total_s
    t = np.arange(int(round(total / period_s)) + 1) * period_s
    s, ds, _ = SigmoidProfile(steepness).evaluate((t - start_s) / duration_s)
    amp = np.broadcast_to(np.asarray(amplitude_m, float), (n,))[:, None]
    return amp * s[None, :], amp * ds[None, :] / duration_s


class _PlantSide:
    """A bare plant behind the back-end interface :class:`PlantLoop` ticks (what
    ``hardware.sim.SimBackend`` is for the bridge, without its payload statics)."""

    def __init__(self, plant, force_rows: np.ndarray | None) -> None:
        self.plant = plant
        self.n_limbs = plant.n
        self._force_rows = force_rows
        self._tick = 0
        self.applied_current_a = np.zeros(plant.n)
        self.applied_voltage_v = plant.applied_voltage_v

    def advance(self) -> None:
        force = None if self._force_rows is None else self._force_rows[self._tick]
        self.plant.step(self.applied_current_a, self.applied_voltage_v, force)
        self._tick += 1

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        return self.plant.measure()

    def apply(self, current_a: np.ndarray, voltage_v: np.ndarray) -> None:
        self.applied_current_a = np.array(current_a, dtype=float)
        self.applied_voltage_v = np.array(voltage_v, dtype=float)

    def hold(self) -> None:
        self.apply(np.zeros(self.n_limbs), self.applied_voltage_v)

    def check_faults(self) -> str:
        return ''

    def true_tip_position_m(self) -> np.ndarray:
        return self.plant.tip_position_m


# The simulation's commands are never late: a watchdog limit no run reaches.
_NEVER_STALE_PERIODS = 2**62


def simulate(
    plant: DualStageLimbPlant,
    controller,
    reference_m: np.ndarray,
    reference_velocity_m_s: np.ndarray,
    period_s: float,
    delay_samples: int = 1,
    external_force_n: np.ndarray | None = None,
    evaluate_from_s: float = 0.0,
) -> SimulationResult:
    """Run ``controller`` against ``plant`` over the reference (see the module docstring).

    Parameters
    ----------
    plant : DualStageLimbPlant
    controller
        Object with ``step(r, rdot, macro, tip) -> (current, voltage)`` and ``diagnostics()``.
    reference_m, reference_velocity_m_s : ndarray, shape (n, N)
    period_s : float
    delay_samples : int
        Transport delay between computing and applying a command.
    external_force_n : ndarray, shape (n,) or (n, N), optional
        Tip force (N, positive compressing).
    evaluate_from_s : float
        Start of the metric window.
    """
    n, steps = reference_m.shape
    if external_force_n is not None:
        f = np.asarray(external_force_n, float)
        force = np.broadcast_to(f[:, None] if f.ndim == 1 else f, (n, steps))
        force_rows = np.ascontiguousarray(force.T)
    else:
        force_rows = None
    # Time-major buffers and references: each tick reads and writes one contiguous row (a
    # column of an (n, N) array is n scattered cache lines once n is large).
    ref_rows = np.ascontiguousarray(np.asarray(reference_m, float).T)
    rate_rows = np.ascontiguousarray(np.asarray(reference_velocity_m_s, float).T)
    rows = {k: np.empty((steps, n)) for k in ('tip', 'macro', 'piezo', 'current', 'voltage')}
    tip_rows, macro_rows, piezo_rows = rows['tip'], rows['macro'], rows['piezo']
    current_rows, voltage_rows = rows['current'], rows['voltage']
    side = _PlantSide(plant, force_rows)
    loop = PlantLoop(side, _NEVER_STALE_PERIODS, period_ns=1, delay_samples=min(delay_samples, 1))
    # Beyond the loop's own period of delay: the commands wait here d - 1 more ticks.
    in_flight: list[tuple[np.ndarray, np.ndarray]] = []
    for k in range(steps):
        loop.advance()
        macro_rows[k] = plant.macro_position_m
        piezo_rows[k] = plant.piezo_extension_m
        np.add(macro_rows[k], piezo_rows[k], out=tip_rows[k])  # = plant.tip_position_m
        qm, tip = loop.sample(k)
        if delay_samples:
            loop.apply()  # the command of tick k - d, or the hold before the first
        i_cmd, v_cmd = controller.step(ref_rows[k], rate_rows[k], qm, tip)
        if delay_samples > 1:
            in_flight.append((i_cmd, v_cmd))
            if len(in_flight) < delay_samples:
                i_cmd = None
            else:
                i_cmd, v_cmd = in_flight.pop(0)
        if i_cmd is not None:
            loop.command_all(k, i_cmd, v_cmd)
        if not delay_samples:
            loop.apply()
        current_rows[k] = side.applied_current_a
        voltage_rows[k] = side.applied_voltage_v
    out = {k: np.ascontiguousarray(v.T) for k, v in rows.items()}
    time_s = np.arange(steps) * period_s
    error = reference_m - out['tip']
    window = slice(int(round(evaluate_from_s / period_s)), steps)
    ew = error[:, window]
    return SimulationResult(
        time_s=time_s,
        reference_m=reference_m,
        tip_position_m=out['tip'],
        macro_position_m=out['macro'],
        piezo_extension_m=out['piezo'],
        current_a=out['current'],
        voltage_v=out['voltage'],
        error_m=error,
        rms_error_m=np.sqrt(np.mean(ew * ew, axis=1)),
        max_error_m=np.max(np.abs(ew), axis=1),
        window=window,
        diagnostics=controller.diagnostics(),
    )


def simulate_limb(
    params: Mapping[str, Any],
    mode: str,
    reference_m: np.ndarray,
    reference_velocity_m_s: np.ndarray,
    evaluate_from_s: float = 0.0,
    external_force_n: np.ndarray | None = None,
    plant_params: Mapping[str, Any] | None = None,
    seed: int = 0,
) -> SimulationResult:
    """Build plant and controller from parameters and :func:`simulate`.

    ``mode`` is a :func:`~smc_stewart.core.dual_stage.make_limb_controller` mode or
    ``piezo`` (:class:`~smc_stewart.core.dual_stage.PiezoController`, reference = piezo
    extension). ``plant_params`` (default ``params``) builds the true plant, so a perturbed
    plant can be run under nominal gains.
    """
    n = reference_m.shape[0]
    period_s = 1.0 / require_float(params, 'rate_hz', min_value=0.0, min_inclusive=False)
    plant = make_limb_plant(params if plant_params is None else plant_params, n, period_s, seed)
    if mode == 'piezo':
        controller = PiezoController(LimbControlConfig.from_params(params), n, period_s)
    else:
        controller = make_limb_controller(params, n, period_s, mode)
    delay = require_int(params, 'control.transport_delay_samples', min_value=0)
    return simulate(
        plant,
        controller,
        reference_m,
        reference_velocity_m_s,
        period_s,
        delay,
        external_force_n,
        evaluate_from_s,
    )
