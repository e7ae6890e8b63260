"""DC-motor ball-screw drive (macro stage), thesis (5.1) and (5.3).

.. math::

    J \\ddot\\theta = K_T i - T_D \\quad (5.1) \\qquad\\Rightarrow\\qquad
    \\frac{J}{n^2} \\ddot q_1 = \\frac{K_T}{n} i - \\frac{T_D}{n}, \\quad
    m_m \\ddot q_1 = K_m i - f_1 \\quad (5.3)

with ``n = lead / (2 pi gear_ratio)`` metres of nut travel per motor radian (the thesis's
rotation-to-linear constant, here written as travel per radian so that ``m_m = J / n^2``,
``K_m = eta K_T / n``). ``f_1`` holds the LuGre friction (:mod:`smc_stewart.core.lugre`) and
the piezo reaction.

Default parameters (documented, physically plausible; the thesis does not list them): a
PI M-235-class DC-mike actuator (25 mm stroke) with a Faulhaber-2232-class motor,
``K_T = 13.4 mNm/A``, rotor plus gearhead inertia ``J = 4e-8 kg m^2``, a 29.64:1 gearhead, a
1 mm lead ball screw and 80 % efficiency. Then one motor revolution is 33.7 um of travel and
the 2048-count encoder resolves 16.5 nm; the reflected mass is ~1.39 t (high-ratio drives
are inertia dominated) and ``K_m`` ~ 2.0 kN/A. The current amplifier limits the current to
``current_limit_a`` (0.3 A, about 600 N); the drive is current controlled, back-EMF and
motor voltage limits are not modelled (the viscous term bounds the speed, ~20 mm/s at the
current limit).

Limits: commands beyond the current limit are clipped; at an end stop (``|q1| = stroke/2``)
the nut stops dead (inelastic stop: position clamped, velocity zeroed) and the event is
counted.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from smc_stewart.core.params import require_float, require_int

__all__ = ['BallScrewParams']


@dataclass(frozen=True)
class BallScrewParams:
    """Ball-screw drive parameters; derived quantities are properties.

    Attributes
    ----------
    rotor_inertia_kg_m2 : float
        Motor rotor plus gearhead input inertia ``J`` (kg m^2).
    torque_constant_nm_per_a : float
        ``K_T`` (N m/A).
    gear_ratio : float
        Gearhead reduction (motor turns per screw turn).
    lead_m : float
        Screw lead (m of travel per screw turn).
    efficiency : float
        Gearhead and screw efficiency (0..1], multiplies the force constant.
    carriage_mass_kg : float
        Translating mass (nut, rod, piezo housing) (kg).
    current_limit_a : float
        Amplifier current limit (A).
    stroke_m : float
        Total stroke (m), centred on 0: the nut moves in ``[-stroke/2, +stroke/2]``.
    encoder_counts_per_rev : int
        Motor encoder counts per motor revolution.
    """

    rotor_inertia_kg_m2: float = 4.0e-8
    torque_constant_nm_per_a: float = 13.4e-3
    gear_ratio: float = 29.64
    lead_m: float = 1.0e-3
    efficiency: float = 0.8
    carriage_mass_kg: float = 0.2
    current_limit_a: float = 0.3
    stroke_m: float = 0.025
    encoder_counts_per_rev: int = 2048

    @classmethod
    def from_params(
        cls, params: Mapping[str, Any], prefix: str = 'plant.ball_screw.'
    ) -> BallScrewParams:
        """Read ``plant.ball_screw.*`` and ``sensors.encoder_counts_per_rev``."""
        pos = {'min_value': 0.0, 'min_inclusive': False}
        return cls(
            rotor_inertia_kg_m2=require_float(params, prefix + 'rotor_inertia_kg_m2', **pos),
            torque_constant_nm_per_a=require_float(
                params, prefix + 'torque_constant_nm_per_a', **pos
            ),
            gear_ratio=require_float(params, prefix + 'gear_ratio', **pos),
            lead_m=require_float(params, prefix + 'lead_m', **pos),
            efficiency=require_float(params, prefix + 'efficiency', max_value=1.0, **pos),
            carriage_mass_kg=require_float(params, prefix + 'carriage_mass_kg', min_value=0.0),
            current_limit_a=require_float(params, prefix + 'current_limit_a', **pos),
            stroke_m=require_float(params, prefix + 'stroke_m', **pos),
            encoder_counts_per_rev=require_int(
                params, 'sensors.encoder_counts_per_rev', min_value=1
            ),
        )

    @property
    def travel_per_rad_m(self) -> float:
        """``n``: nut travel per motor radian (m/rad)."""
        return self.lead_m / (2.0 * math.pi * self.gear_ratio)

    @property
    def reflected_mass_kg(self) -> float:
        """``m_m = J / n^2 + carriage`` (5.3) (kg)."""
        return self.rotor_inertia_kg_m2 / self.travel_per_rad_m**2 + self.carriage_mass_kg

    @property
    def force_constant_n_per_a(self) -> float:
        """``K_m = eta K_T / n`` (5.3) (N/A)."""
        return self.efficiency * self.torque_constant_nm_per_a / self.travel_per_rad_m

    @property
    def encoder_resolution_m(self) -> float:
        """Nut travel per encoder count (m)."""
        return self.lead_m / (self.gear_ratio * self.encoder_counts_per_rev)
