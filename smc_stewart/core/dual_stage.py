"""Limb controllers: the dual-stage scheme (thesis Sec. 5.4), single-stage and PID baselines.

Dual-stage (Fig. 5.8): each stage has its own loop. The macro (ball-screw) loop tracks the
limb reference; its tracking error is the piezo's reference, so the piezo compensates what
the macro leaves. With ``e_1 = r - c - q_1`` (``c`` = piezo centre) and
``z_ref = r - q_1`` the piezo error is ``z_ref - z = r - q_2``: it is measured by the tip
sensor alone, the encoder's quantisation cancels. Each stage runs SMC (2.15) plus an SMC
disturbance observer (4.2)-(4.9) on its nominal model:

- macro: ``m_N q1dd + c_N q1d = K_N i - f_1`` (5.3), feedback from the encoder;
- micro: ``m_p zdd + c_p zd + k_p z = T_em v - f_2`` (5.5), observer on
  ``z = tip - macro``, with the nut position between encoder counts estimated in the SMC
  modes (:mod:`~smc_stewart.core.encoder_estimate`, ``control.macro.encoder_estimate``:
  ``tip_aided`` in the dual-stage mode, the macro observer's prediction within the count in
  the single-stage one, whose baseline has only the encoder).

Piezo stroke: the piezo voltage saturates at the amplifier limits with anti-windup; the
macro loop aims at ``r - c`` with integral action, so in steady state it absorbs the whole
move and the piezo returns to its centre: a long move never leaves the piezo pinned. After a
(re)start ``c`` moves from the piezo's extension to ``centre_m`` along a quintic over
``control.micro.recentre_s`` (:meth:`DualStageController._recentring_centre`), not as a step.

Piezo feed-forward (``control.micro.feedforward*``): the nominal inverse of (5.5) for the
macro error ``r - q_1`` when the voltage acts, from the measured nut through an alpha-beta
tracker (default) or from the macro observer's model
(:meth:`DualStageController._micro_feedforward`); the SMC and the micro observer correct the
rest.

Modes (:func:`make_limb_controller`): ``smc_dob_dual`` (alias ``dual_stage``),
``smc_dob_single`` (``single_stage``: ball-screw only, piezo held at a fixed voltage),
``pid_dual`` (``pid``) and ``pid_single`` (PID in place of SMC + observer).
:class:`PiezoController` is the piezo-only SMC + observer of the thesis's Chapter 4
experiments.

Timing: commands are assumed to reach the plant ``control.transport_delay_samples`` ticks
after they are computed (1 in the ROS graph: published at tick k, applied at tick k+1); the
observers are fed the input that actually acted over the last period.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from smc_stewart.core.alpha_beta import AlphaBetaPredictor
from smc_stewart.core.ball_screw import BallScrewParams
from smc_stewart.core.disturbance_observer import NominalModel, SmcDisturbanceObserver
from smc_stewart.core.encoder_estimate import EncoderIntervalEstimate, TipAidedNutEstimate
from smc_stewart.core.force_observer import ForceObserver
from smc_stewart.core.lugre import LuGreParams
from smc_stewart.core.params import (
    ConfigError,
    require_bool,
    require_float,
    require_int,
    require_str,
)
from smc_stewart.core.pid import DiscretePid, PidGains
from smc_stewart.core.piezo import PiezoParams
from smc_stewart.core.smc import DiscreteSmc, SmcGains
from smc_stewart.core.trajectory import QuinticProfile

if TYPE_CHECKING:
    from smc_stewart.core.compiled.limb_law import CompiledLimbController

__all__ = [
    'FEEDFORWARD_SOURCES',
    'MODES',
    'MODE_ALIASES',
    'MODE_NAMES',
    'LimbControlConfig',
    'DualStageController',
    'PiezoController',
    'hysteresis_branch_gain',
    'make_limb_controller',
]

MODES = ('smc_dob_dual', 'smc_dob_single', 'pid_dual', 'pid_single')
# Where the dual-stage piezo feed-forward takes the nut position from (_micro_feedforward).
FEEDFORWARD_SOURCES = ('measured', 'model')
MODE_ALIASES = {'dual_stage': 'smc_dob_dual', 'single_stage': 'smc_dob_single', 'pid': 'pid_dual'}
# Every name make_limb_controller accepts: the aliases and the modes.
MODE_NAMES = (*MODE_ALIASES, *MODES)


@dataclass(frozen=True)
class ObserverGains:
    """SMC gains of an observer plus its compensation gain ``alpha`` (4.9)."""

    smc: SmcGains
    alpha: float

    @classmethod
    def from_params(cls, params: Mapping[str, Any], prefix: str) -> ObserverGains:
        return cls(
            SmcGains.from_params(params, prefix),
            require_float(params, prefix + 'alpha', min_value=0.0, max_value=1.0),
        )


@dataclass(frozen=True)
class LimbControlConfig:
    """Everything a limb controller needs, read from ``control.*`` and the nominal ``plant.*``.

    The nominal models use the configured plant values without ``plant.perturbation.*``.
    """

    macro_model: NominalModel
    micro_model: NominalModel
    piezo: PiezoParams
    macro: SmcGains
    macro_observer: ObserverGains
    micro: SmcGains
    micro_observer: ObserverGains
    force_observer: SmcGains
    pid_macro: PidGains
    pid_micro: PidGains
    current_limit_a: float
    voltage_min_v: float
    voltage_max_v: float
    centre_m: float
    recentre_s: float
    transport_delay_samples: int
    single_stage_feedback: str
    single_stage_voltage_v: float
    micro_feedforward: bool
    micro_feedforward_source: str
    micro_feedforward_filter_hz: float
    encoder_resolution_m: float
    encoder_estimate: str
    tip_aided_drift_m_per_s: float
    tip_aided_margin_m: float

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> LimbControlConfig:
        """Validate and collect (every bad key is named in the :class:`ConfigError`)."""
        screw = BallScrewParams.from_params(params)
        friction = LuGreParams.from_params(params)
        piezo = PiezoParams.from_params(params)
        macro_model = NominalModel(
            screw.reflected_mass_kg, friction.sigma2_n_s_per_m, 0.0, screw.force_constant_n_per_a
        )
        branch_gain = require_bool(params, 'control.micro.nominal_branch_gain', True)
        micro_model = NominalModel(
            piezo.mass_kg,
            piezo.damping_n_s_per_m,
            piezo.stiffness_n_per_m,
            piezo.transducer_n_per_v * (hysteresis_branch_gain(piezo) if branch_gain else 1.0),
        )
        vmin, vmax = piezo.voltage_min_v, piezo.voltage_max_v
        centre = require_float(params, 'control.micro.centre_m', min_value=0.0)
        stroke_hi = micro_model.static_gain_m_per_input() * vmax
        if centre >= stroke_hi:
            raise ConfigError(
                f"parameter 'control.micro.centre_m' = {centre!r}: must be below the unloaded "
                f'extension at voltage_max_v ({stroke_hi:.3g} m)'
            )
        v_single = require_float(params, 'control.single_stage.voltage_v', 0.0)
        if not vmin <= v_single <= vmax:
            raise ConfigError(
                f"parameter 'control.single_stage.voltage_v' = {v_single!r}: must be within "
                f'the amplifier range [{vmin}, {vmax}] V'
            )
        return cls(
            macro_model=macro_model,
            micro_model=micro_model,
            piezo=piezo,
            macro=SmcGains.from_params(params, 'control.macro.'),
            macro_observer=ObserverGains.from_params(params, 'control.macro_observer.'),
            micro=SmcGains.from_params(params, 'control.micro.'),
            micro_observer=ObserverGains.from_params(params, 'control.micro_observer.'),
            force_observer=SmcGains.from_params(params, 'control.force_observer.'),
            pid_macro=PidGains.from_params(params, 'control.pid.macro.'),
            pid_micro=PidGains.from_params(params, 'control.pid.micro.'),
            current_limit_a=screw.current_limit_a,
            voltage_min_v=vmin,
            voltage_max_v=vmax,
            centre_m=centre,
            recentre_s=require_float(params, 'control.micro.recentre_s', 0.3, min_value=0.0),
            transport_delay_samples=require_int(
                params, 'control.transport_delay_samples', min_value=0, max_value=10
            ),
            single_stage_feedback=require_str(
                params, 'control.single_stage.feedback', 'encoder', choices=('tip', 'encoder')
            ),
            single_stage_voltage_v=v_single,
            micro_feedforward=require_bool(params, 'control.micro.feedforward', True),
            micro_feedforward_source=require_str(
                params,
                'control.micro.feedforward_source',
                'measured',
                choices=FEEDFORWARD_SOURCES,
            ),
            micro_feedforward_filter_hz=require_float(
                params,
                'control.micro.feedforward_filter_hz',
                15.0,
                min_value=0.0,
                min_inclusive=False,
            ),
            encoder_resolution_m=screw.encoder_resolution_m,
            encoder_estimate=require_str(
                params,
                'control.macro.encoder_estimate',
                'tip_aided',
                choices=('tip_aided', 'interval', 'raw'),
            ),
            tip_aided_drift_m_per_s=require_float(
                params, 'control.macro.tip_aided.drift_m_per_s', 1e-8, min_value=0.0
            ),
            tip_aided_margin_m=require_float(
                params, 'control.macro.tip_aided.margin_m', 1e-9, min_value=0.0
            ),
        )


def hysteresis_branch_gain(piezo: PiezoParams) -> float:
    """Small-signal ``du_p / du_in`` of the nominal piezo on a saturated hysteresis branch.

    Quasi-statically ``q = C_tot u_p`` with ``C_tot = C_e + T_em^2 / k_p`` (3.8)-(3.11), and
    on a saturated branch of (3.12)-(3.14) ``dq = a_h du_h``, so
    ``du_p / du_in = a_h / (C_tot + a_h)``: 0.54 for Table 3.1. The hysteresis voltage takes
    the rest. With ``control.micro.nominal_branch_gain`` (default true) the micro nominal
    model uses ``T_em`` times this gain, so the observer only has to estimate what the
    branch slope does not explain (loop offset, external force, parameter errors).
    """
    c_tot = piezo.capacitance_f + piezo.transducer_n_per_v**2 / piezo.stiffness_n_per_m
    a = piezo.hysteresis.a_f
    return a / (c_tot + a) if a > 0.0 else 1.0


class _DelayLine:
    """Remembers issued commands; ``applied_last()`` is what acted over the last period."""

    def __init__(self, delay: int, n: int, initial: np.ndarray | float):
        # newest first: [issued k-1, issued k-2, ..., issued k-1-delay]
        start = np.broadcast_to(np.asarray(initial, dtype=float), (n,))
        self._buf = [start.copy() for _ in range(delay + 1)]

    def push(self, command: np.ndarray) -> None:
        self._buf.insert(0, command)
        self._buf.pop()

    def applied_last(self) -> np.ndarray:
        return self._buf[-1]

    def in_flight(self) -> list[np.ndarray]:
        """Commands still to act, oldest first (``delay`` of them, excluding the last one
        applied)."""
        return self._buf[-2::-1]


class DualStageController:
    """Limb controller for ``n`` limbs in one of :data:`MODES` (see the module docstring).

    Parameters
    ----------
    cfg : LimbControlConfig
    n : int
    period_s : float
    mode : str
        One of :data:`MODES`.
    """

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float, mode: str):
        if mode not in MODES:
            raise ValueError(f'unknown limb controller mode {mode!r}: expected one of {MODES}')
        self.cfg = cfg
        self.n = n
        self.period_s = period_s
        self.mode = mode
        self.dual = mode.endswith('_dual')
        self.uses_smc = mode.startswith('smc_')
        ilim = cfg.current_limit_a
        if self.uses_smc:
            self._macro = DiscreteSmc(cfg.macro, period_s, n, -ilim, ilim)
            self._micro = DiscreteSmc(cfg.micro, period_s, n, cfg.voltage_min_v, cfg.voltage_max_v)
            self._macro_obs = SmcDisturbanceObserver(
                cfg.macro_model, cfg.macro_observer.smc, cfg.macro_observer.alpha, period_s, n
            )
            self._micro_obs = SmcDisturbanceObserver(
                cfg.micro_model, cfg.micro_observer.smc, cfg.micro_observer.alpha, period_s, n
            )
        else:
            self._macro = DiscretePid(cfg.pid_macro, period_s, n, -ilim, ilim)
            self._micro = DiscretePid(
                cfg.pid_micro, period_s, n, cfg.voltage_min_v, cfg.voltage_max_v
            )
            self._macro_obs = None
            self._micro_obs = None
        self._force_obs = ForceObserver(cfg.piezo, cfg.force_observer, period_s, n)
        # Dual-stage SMC feed-forward from the measured nut: the macro error r - q_1, tracked.
        self._macro_error_tracker = None
        measured_feedforward = cfg.micro_feedforward and cfg.micro_feedforward_source == 'measured'
        if self.uses_smc and self.dual and measured_feedforward:
            self._macro_error_tracker = AlphaBetaPredictor(
                cfg.micro_feedforward_filter_hz, period_s, n
            )
        # Per-tick constants as 0-d arrays: numpy combines them with (n,) arrays faster than
        # Python floats (same values and roundings).
        self._period_0d = np.array(period_s)
        self._centre_0d = np.array(cfg.centre_m)
        # Re-centring after a (re)start: the piezo's centre moves from where it stands to
        # centre_m along a quintic over recentre_s (ticks), the macro target with it.
        self._recentre_ticks = int(round(cfg.recentre_s / period_s)) if self.dual else 0
        self._recentre_duration_s = self._recentre_ticks * period_s
        self._recentre_profile = QuinticProfile()
        self._feedforward_lead_s = np.array((cfg.transport_delay_samples + 1) * period_s)
        self._micro_stiffness = np.array(cfg.micro_model.stiffness_n_per_m)
        self._micro_input_gain = np.array(cfg.micro_model.input_gain)
        # Between encoder counts (SMC modes; encoder_estimate.py). The tip-aided estimate
        # needs the piezo loop, so the single-stage mode falls back to the interval one.
        self._encoder_estimate = None
        self._tip_estimate = None
        if self.uses_smc and cfg.encoder_estimate == 'tip_aided' and self.dual:
            self._tip_estimate = TipAidedNutEstimate(
                cfg.encoder_resolution_m,
                n,
                cfg.micro_model,
                period_s,
                cfg.tip_aided_drift_m_per_s,
                cfg.tip_aided_margin_m,
            )
        elif self.uses_smc and cfg.encoder_estimate != 'raw':
            self._encoder_estimate = EncoderIntervalEstimate(cfg.encoder_resolution_m, n)
        self.reset()

    def reset(
        self,
        current_a: np.ndarray | float = 0.0,
        voltage_v: np.ndarray | float | None = None,
        macro_position_m: np.ndarray | float = 0.0,
        tip_position_m: np.ndarray | float | None = None,
    ) -> None:
        """Forget all history (controller, observers, delay lines), restarting bumpless.

        The incremental laws restart from the outputs that act on the limb now
        (``current_a``, ``voltage_v``: ``u(k-1)`` of (2.15)/(4.6)), and the observers at the
        measured positions with a disturbance estimate matching those outputs in steady state,
        so a restart after a safe hold continues from where the limb stands without a jump.
        Defaults: at rest at zero, piezo at 0 V (single stage: its fixed voltage).
        """
        n, cfg = self.n, self.cfg
        if voltage_v is None:
            voltage_v = 0.0 if self.dual else cfg.single_stage_voltage_v
        i0 = np.broadcast_to(np.asarray(current_a, float), (n,)).copy()
        v0 = np.broadcast_to(np.asarray(voltage_v, float), (n,)).copy()
        qm = np.broadcast_to(np.asarray(macro_position_m, float), (n,))
        # Without a tip measurement the piezo extension is taken as zero.
        tip = (
            qm
            if tip_position_m is None
            else np.broadcast_to(np.asarray(tip_position_m, float), (n,))
        )
        if self._encoder_estimate is not None:
            qm = self._encoder_estimate.reset(qm)
        elif self._tip_estimate is not None:
            qm = self._tip_estimate.reset(qm, v0, tip)
        z0 = tip - qm  # the piezo extension now: where re-centring starts
        self._centre_start = z0
        self._centre_span = self._centre_0d - z0
        y1 = qm if self.dual or cfg.single_stage_feedback != 'tip' else tip
        if self.uses_smc:
            # Output = u + compensation (+ feed-forward): start u so that the sum is the
            # applied output, at rest where the limb stands.
            self._macro_obs.reset(y1, i0)
            self._macro.reset(i0 - self._macro_obs.compensation())
            if self.dual:
                self._micro_obs.reset(z0, v0)
                u0 = v0 - self._micro_obs.compensation()
                if cfg.micro_feedforward:
                    # The feed-forward restarts at the extension the piezo has now.
                    um = cfg.micro_model
                    u0 = u0 - um.stiffness_n_per_m * z0 / um.input_gain
                    if self._macro_error_tracker is not None:
                        self._macro_error_tracker.reset(z0)
                self._micro.reset(u0)
            else:
                self._micro_obs.reset(0.0, 0.0)
                self._micro.reset(v0)
        else:
            self._macro.reset(i0)  # PID: the integral term carries the output
            self._micro.reset(v0)
        self._force_obs.reset()
        d = cfg.transport_delay_samples
        self._current_line = _DelayLine(d, n, i0)
        self._voltage_line = _DelayLine(d, n, v0)
        self._prev_macro = None
        self._prev_tip = None
        self._last_z = np.zeros(n)
        self.ticks = 0

    def _rate(self, prev: np.ndarray | None, now: np.ndarray) -> np.ndarray:
        return np.zeros(self.n) if prev is None else (now - prev) / self._period_0d

    def step(
        self,
        reference_m: np.ndarray,
        reference_velocity_m_s: np.ndarray,
        macro_position_m: np.ndarray,
        tip_position_m: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One control tick.

        Parameters
        ----------
        reference_m, reference_velocity_m_s : ndarray, shape (n,)
            Limb (tip) reference and its rate.
        macro_position_m, tip_position_m : ndarray, shape (n,)
            Encoder and tip-sensor measurements at this tick.

        Returns
        -------
        current_a, voltage_v : ndarray, shape (n,)
            Commands (within the current limit and the amplifier range).
        """
        cfg = self.cfg
        r = np.asarray(reference_m, dtype=float)
        rd = np.asarray(reference_velocity_m_s, dtype=float)
        qm = np.asarray(macro_position_m, dtype=float)
        tip = np.asarray(tip_position_m, dtype=float)
        applied_i = self._current_line.applied_last()
        applied_v = self._voltage_line.applied_last()
        if self.uses_smc:
            predicted = self._macro_obs.advance(applied_i)  # corrected below, with y1
            # The nut between counts (encoder_estimate.py), in place of the raw 16.5 nm
            # steps: tip sensor minus the piezo model, or the observer's prediction (4.2),
            # either kept within the count.
            if self._tip_estimate is not None:
                qm = self._tip_estimate.update(qm, tip, applied_v)
            elif self._encoder_estimate is not None:
                qm = self._encoder_estimate.update(qm, predicted)
        macro_rate = self._rate(self._prev_macro, qm)
        tip_rate = self._rate(self._prev_tip, tip)
        self._prev_macro, self._prev_tip = qm, tip
        z_meas = tip - qm
        self._last_z = z_meas
        self._force_obs.update(z_meas, applied_v)

        target_rate = rd
        if self.dual:
            y1, y1_rate = qm, macro_rate
            if self.ticks < self._recentre_ticks:
                centre, centre_rate = self._recentring_centre()
                target, target_rate = r - centre, rd - centre_rate
            else:
                target = r - self._centre_0d
        elif cfg.single_stage_feedback == 'tip':
            y1, y1_rate, target = tip, tip_rate, r
        else:
            y1, y1_rate, target = qm, macro_rate, r
        if self.uses_smc:
            self._macro_obs.correct(y1)
            current = self._macro.step(
                target - y1, target_rate - y1_rate, offset=self._macro_obs.compensation()
            )
        else:
            current = self._macro.step(target - y1, target_rate - y1_rate)

        if self.dual:
            e2, e2_rate = r - tip, rd - tip_rate
            if self.uses_smc:
                self._micro_obs.update(z_meas, applied_v)
                offset = self._micro_obs.compensation()
                if cfg.micro_feedforward:
                    offset = offset + self._micro_feedforward(r, rd, qm, current)
                voltage = self._micro.step(e2, e2_rate, offset=offset)
            else:
                voltage = self._micro.step(e2, e2_rate)
        else:
            voltage = np.full(self.n, cfg.single_stage_voltage_v)
        self._current_line.push(current)
        self._voltage_line.push(voltage)
        self.ticks += 1
        return current, voltage

    def _recentring_centre(self) -> tuple[np.ndarray, np.ndarray]:
        """The piezo centre of this tick while re-centring, and its rate (m, m/s), shape (n,).

        A step of the macro target by ``centre_m - z`` (10 um at a start from 0 V) would drive
        the nut at its current limit; the piezo, which takes the macro error, would then have
        to follow a fast nut through the loop's delay (a 1 um tip error at start-up with the
        measured feed-forward, 130 nm with the model one). Along the quintic the nut moves
        smoothly and the tip stays on its reference.
        """
        s, ds, _ = self._recentre_profile.evaluate(self.ticks / self._recentre_ticks)
        span = self._centre_span
        return self._centre_start + s * span, (ds / self._recentre_duration_s) * span

    def _micro_feedforward(
        self, r: np.ndarray, rd: np.ndarray, qm: np.ndarray, current: np.ndarray
    ) -> np.ndarray:
        """Nominal inverse of the piezo for the extension it must have when this command acts.

        The voltage computed now acts over ``[k + d, k + d + 1]`` and sets ``z(k + d + 1)``
        (the piezo is static at the loop rate), which must be the macro stage's tracking
        error then, ``z_ff = r(k + d + 1) - q_1(k + d + 1)``; ``v_ff = k_N z_ff / T_N`` (5.5).

        ``control.micro.feedforward_source``:

        - ``measured`` (default): ``r - q_1`` from the nut estimate the loop uses (tip-aided:
          tip sensor minus the piezo model), through an alpha-beta tracker
          (:mod:`~smc_stewart.core.alpha_beta`, ``feedforward_filter_hz``) that smooths the tip
          sensor's noise and extrapolates the error's rate over the ``d + 1`` periods;
        - ``model``: ``r`` advanced by its rate minus the macro observer's nominal-model
          prediction of the nut (4.2), driven by the currents in flight. The nominal model
          is a free mass: it misses the friction's pre-sliding and break-away (the nut lags
          the prediction by 10-20 nm as a slow move starts) and turns current jitter at rest
          into motion the bristle-held nut does not make.
        """
        tracker = self._macro_error_tracker
        if tracker is not None:
            tracker.update(r - qm)
            z_ff = tracker.predict(self._feedforward_lead_s)
        else:
            q1_hat = self._macro_obs.predict_position(self._current_line.in_flight() + [current])
            z_ff = r + self._feedforward_lead_s * rd - q1_hat  # lead (d + 1) T_s
        return self._micro_stiffness * z_ff / self._micro_input_gain

    def diagnostics(self) -> dict[str, Any]:
        """Plain-python snapshot: observer estimates, force estimate, saturations, piezo use."""
        cfg = self.cfg
        stroke = cfg.piezo.transducer_n_per_v * cfg.voltage_max_v / cfg.piezo.stiffness_n_per_m
        out: dict[str, Any] = {
            'mode': self.mode,
            'ticks': int(self.ticks),
            'force_estimate_n': self._force_obs.estimate_n.tolist(),
            'macro_saturation_count': self._macro.saturation_count.tolist(),
            'micro_saturation_count': self._micro.saturation_count.tolist(),
            'piezo_usage': (self._last_z / stroke).tolist(),
        }
        if self.uses_smc:
            out['macro_disturbance_n'] = self._macro_obs.estimate_n.tolist()
            out['micro_disturbance_n'] = self._micro_obs.estimate_n.tolist()
        else:
            out['macro_disturbance_n'] = [0.0] * self.n
            out['micro_disturbance_n'] = [0.0] * self.n
        return out


class PiezoController:
    """Piezo-only SMC + disturbance observer (thesis Sec. 4.3, Fig. 4.10), ``n`` channels.

    The reference is the piezo extension ``z_ref`` (m, 0 at 0 V); the motor current stays 0.
    Same ``step`` signature as :class:`DualStageController`.
    """

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float, use_observer: bool = True):
        self.cfg = cfg
        self.n = n
        self.period_s = period_s
        self.use_observer = use_observer
        self._smc = DiscreteSmc(cfg.micro, period_s, n, cfg.voltage_min_v, cfg.voltage_max_v)
        self._obs = SmcDisturbanceObserver(
            cfg.micro_model, cfg.micro_observer.smc, cfg.micro_observer.alpha, period_s, n
        )
        self._force_obs = ForceObserver(cfg.piezo, cfg.force_observer, period_s, n)
        self.reset()

    def reset(self) -> None:
        self._smc.reset()
        self._obs.reset(0.0, 0.0)
        self._force_obs.reset()
        self._line = _DelayLine(self.cfg.transport_delay_samples, self.n, 0.0)
        self._prev = None

    def step(
        self,
        reference_m: np.ndarray,
        reference_velocity_m_s: np.ndarray,
        macro_position_m: np.ndarray,
        tip_position_m: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Returns ``(zeros, voltage_v)``; see :meth:`DualStageController.step`."""
        z = np.asarray(tip_position_m, float) - np.asarray(macro_position_m, float)
        rate = np.zeros(self.n) if self._prev is None else (z - self._prev) / self.period_s
        self._prev = z
        applied = self._line.applied_last()
        self._force_obs.update(z, applied)
        offset = 0.0
        if self.use_observer:
            self._obs.update(z, applied)
            offset = self._obs.compensation()
        r = np.asarray(reference_m, float)
        rd = np.asarray(reference_velocity_m_s, float)
        if self.cfg.micro_feedforward:
            ahead = self.cfg.transport_delay_samples + 1
            um = self.cfg.micro_model
            offset = offset + um.stiffness_n_per_m * (r + ahead * self.period_s * rd) / (
                um.input_gain
            )
        voltage = self._smc.step(r - z, rd - rate, offset)
        self._line.push(voltage)
        return np.zeros(self.n), voltage

    def diagnostics(self) -> dict[str, Any]:
        return {
            'mode': 'smc_dob_piezo',
            'micro_disturbance_n': self._obs.estimate_n.tolist(),
            'force_estimate_n': self._force_obs.estimate_n.tolist(),
            'micro_saturation_count': self._smc.saturation_count.tolist(),
        }


def make_limb_controller(
    params: Mapping[str, Any],
    n_limbs: int = 6,
    period_s: float | None = None,
    mode: str = 'smc_dob_dual',
) -> DualStageController | CompiledLimbController:
    """Build a limb controller from flattened parameters.

    Parameters
    ----------
    params : mapping
        ``config/limb.yaml`` (+ ``system.yaml``) flattened. ``core.implementation``
        (:func:`~smc_stewart.core.compiled.implementation`) picks the class: ``compiled``
        (``config/system.yaml``) gives a
        :class:`~smc_stewart.core.compiled.limb_law.CompiledLimbController` (numba, imported
        only then), ``reference`` or no such key this module's :class:`DualStageController`;
        both have the same API and results.
    n_limbs : int
    period_s : float, optional
        Defaults to ``1 / rate_hz``.
    mode : str
        One of :data:`MODES` or an alias in :data:`MODE_ALIASES`.
    """
    from smc_stewart.core.compiled import implementation

    resolved = MODE_ALIASES.get(mode, mode)
    if resolved not in MODES:
        raise ConfigError(
            f'limb controller mode {mode!r}: must be one of {list(MODES) + list(MODE_ALIASES)}'
        )
    if period_s is None:
        period_s = 1.0 / require_float(params, 'rate_hz', min_value=0.0, min_inclusive=False)
    cfg = LimbControlConfig.from_params(params)
    if implementation(params) == 'compiled':
        from smc_stewart.core.compiled.limb_law import CompiledLimbController

        return CompiledLimbController(cfg, n_limbs, period_s, resolved)
    return DualStageController(cfg, n_limbs, period_s, resolved)
