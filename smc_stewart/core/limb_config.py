"""What a limb controller is configured with: gains, limits and nominal models.

:class:`LimbControlConfig` reads and validates ``control.*`` and the nominal ``plant.*`` of
``config/limb.yaml`` once; every limb controller of :mod:`~smc_stewart.core.dual_stage` (and
the compiled one, :mod:`~smc_stewart.core.compiled.limb_law`), the loop design
(:mod:`~smc_stewart.core.design`) and the gain synthesis take it. The nominal models are the
macro stage (5.3) and the micro stage (5.5) without ``plant.perturbation.*``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from smc_stewart.core.ball_screw import BallScrewParams
from smc_stewart.core.disturbance_observer import NominalModel
from smc_stewart.core.lugre import LuGreParams
from smc_stewart.core.params import (
    ConfigError,
    require_bool,
    require_float,
    require_int,
    require_str,
)
from smc_stewart.core.pid import PidGains
from smc_stewart.core.piezo import PiezoParams
from smc_stewart.core.smc import SmcGains

__all__ = [
    'ENCODER_ESTIMATES',
    'FEEDFORWARD_SOURCES',
    'LimbControlConfig',
    'ObserverGains',
    'hysteresis_branch_gain',
]

# Where the dual-stage piezo feed-forward takes the nut position from (micro_stage.py).
FEEDFORWARD_SOURCES = ('measured', 'model')
# The nut position between encoder counts (encoder_estimate.py); ``raw``: the count itself.
ENCODER_ESTIMATES = ('tip_aided', 'interval', 'raw')


@dataclass(frozen=True)
class ObserverGains:
    """SMC gains of an observer plus its compensation gain ``alpha`` (4.9)."""

    smc: SmcGains
    alpha: float

    @classmethod
    def from_params(cls, params: Mapping[str, Any], prefix: str) -> ObserverGains:
        """Read ``<prefix>c_per_s``, ``d_per_s``, ``gain_k``, ... and ``<prefix>alpha`` (0-1)."""
        return cls(
            SmcGains.from_params(params, prefix),
            require_float(params, prefix + 'alpha', min_value=0.0, max_value=1.0),
        )


@dataclass(frozen=True)
class LimbControlConfig:
    """Everything a limb controller needs, read from ``control.*`` and the nominal ``plant.*``.

    The nominal models use the configured plant values without ``plant.perturbation.*``.
    Units are SI (A, V, m, s); each field is the parameter of the same name in
    ``config/limb.yaml``.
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
                10.0,
                min_value=0.0,
                min_inclusive=False,
            ),
            encoder_resolution_m=screw.encoder_resolution_m,
            encoder_estimate=require_str(
                params, 'control.macro.encoder_estimate', 'tip_aided', choices=ENCODER_ESTIMATES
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
    ``du_p / du_in = a_h / (C_tot + a_h)`` (dimensionless; 1 without hysteresis). The
    hysteresis voltage takes the rest. With ``control.micro.nominal_branch_gain`` the micro
    nominal model uses ``T_em`` times this gain, so the observer only has to estimate what
    the branch slope does not explain (loop offset, external force, parameter errors).
    """
    c_tot = piezo.capacitance_f + piezo.transducer_n_per_v**2 / piezo.stiffness_n_per_m
    a = piezo.hysteresis.a_f
    return a / (c_tot + a) if a > 0.0 else 1.0
