"""LuGre dynamic friction with the Stribeck effect (Canudas de Wit et al., IEEE TAC 1995).

.. math::

    \\dot z = v - \\frac{\\sigma_0 |v|}{g(v)} z, \\qquad
    g(v) = F_c + (F_s - F_c) e^{-(v / v_s)^2},

    F_f = \\sigma_0 z + \\sigma_1 \\dot z + \\sigma_2 v

``z`` is the mean bristle deflection (m). At rest the bristles act as a stiff spring
``sigma_0`` (pre-sliding, micrometre displacements below ``F_s / sigma_0``); in steady sliding
``F_f = g(v) sgn(v) + sigma_2 v`` (Stribeck curve plus viscous friction). The thesis (5.3)
lumps this force into the macro-stage disturbance ``f_1``.

Integration (stiff: the bristle relaxation rate ``sigma_0 |v| / g`` reaches 1e4 /s): the
mass velocity is updated semi-implicitly (damping terms implicit) and the bristle state by
backward Euler (unconditionally stable), never explicit Euler.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from smc_stewart.core.params import ConfigError, require_float

__all__ = [
    'LuGreParams',
    'LuGreSubstep',
    'lugre_force',
    'lugre_substep',
    'steady_state_friction',
]


@dataclass(frozen=True)
class LuGreParams:
    """LuGre parameters at the ball-screw nut (forces along the limb axis).

    Attributes
    ----------
    sigma0_n_per_m : float
        Bristle stiffness (N/m).
    sigma1_n_s_per_m : float
        Bristle damping (N s/m).
    sigma2_n_s_per_m : float or ndarray (n,)
        Viscous friction (N s/m).
    coulomb_n, static_n : float or ndarray (n,)
        Coulomb level ``F_c`` and break-away (static) level ``F_s >= F_c`` (N); arrays
        (one value per limb) only after :meth:`scaled` per limb.
    stribeck_velocity_m_s : float
        ``v_s`` (m/s).
    """

    sigma0_n_per_m: float = 3.0e7
    sigma1_n_s_per_m: float = 2.0e5
    sigma2_n_s_per_m: float = 3.0e4
    coulomb_n: float = 30.0
    static_n: float = 45.0
    stribeck_velocity_m_s: float = 5.0e-5

    @classmethod
    def from_params(cls, params: Mapping[str, Any], prefix: str = 'plant.friction.') -> LuGreParams:
        """Read ``plant.friction.*``."""
        pos = {'min_value': 0.0, 'min_inclusive': False}
        lp = cls(
            sigma0_n_per_m=require_float(params, prefix + 'sigma0_n_per_m', **pos),
            sigma1_n_s_per_m=require_float(params, prefix + 'sigma1_n_s_per_m', min_value=0.0),
            sigma2_n_s_per_m=require_float(params, prefix + 'sigma2_n_s_per_m', min_value=0.0),
            coulomb_n=require_float(params, prefix + 'coulomb_n', **pos),
            static_n=require_float(params, prefix + 'static_n', **pos),
            stribeck_velocity_m_s=require_float(params, prefix + 'stribeck_velocity_m_s', **pos),
        )
        if lp.static_n < lp.coulomb_n:
            raise ConfigError(
                f"parameter '{prefix}static_n' = {lp.static_n!r}: must be >= "
                f"'{prefix}coulomb_n' = {lp.coulomb_n!r}"
            )
        return lp

    def scaled(self, friction_scale: float | np.ndarray) -> LuGreParams:
        """A copy with every force level and the viscous term scaled (robustness studies).

        ``friction_scale`` may be one value per limb (ndarray (n,)): ``sigma_2``, ``F_c`` and
        ``F_s`` are then arrays that the step functions broadcast over the limbs.
        """
        return LuGreParams(
            self.sigma0_n_per_m,
            self.sigma1_n_s_per_m,
            self.sigma2_n_s_per_m * friction_scale,
            self.coulomb_n * friction_scale,
            self.static_n * friction_scale,
            self.stribeck_velocity_m_s,
        )

    def stribeck_n(self, velocity_m_s: np.ndarray) -> np.ndarray:
        """``g(v)`` (N)."""
        ratio = velocity_m_s * (1.0 / self.stribeck_velocity_m_s)
        return self.coulomb_n + (self.static_n - self.coulomb_n) * np.exp(-(ratio * ratio))


def steady_state_friction(lp: LuGreParams, velocity_m_s: np.ndarray) -> np.ndarray:
    """Friction force in steady sliding, ``g(v) sgn(v) + sigma_2 v`` (N)."""
    v = np.asarray(velocity_m_s, dtype=float)
    return lp.stribeck_n(v) * np.sign(v) + lp.sigma2_n_s_per_m * v


def lugre_substep(
    lp: LuGreParams,
    mass_kg: np.ndarray | float,
    velocity_m_s: np.ndarray,
    bristle_m: np.ndarray,
    relax_rate_per_s: np.ndarray,
    applied_force_n: np.ndarray,
    h_s: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One sub-step of ``m vdot = F - F_f`` with LuGre friction (:class:`LuGreSubstep`).

    Parameters
    ----------
    lp : LuGreParams
    mass_kg : float or ndarray (n,)
    velocity_m_s, bristle_m : ndarray, shape (n,)
        Velocity and bristle deflection at the start of the sub-step.
    relax_rate_per_s : ndarray, shape (n,)
        Bristle relaxation rate ``sigma_0 |v| / g(v)`` at the start (from the previous
        sub-step; zero at rest).
    applied_force_n : ndarray, shape (n,)
        Every non-friction force on the mass (N).
    h_s : float
        Sub-step (s).

    Returns
    -------
    velocity_m_s, bristle_m, relax_rate_per_s : ndarray, shape (n,)
        At the end of the sub-step.
    """
    return LuGreSubstep(lp, mass_kg, h_s)(
        velocity_m_s, bristle_m, relax_rate_per_s, applied_force_n
    )


class LuGreSubstep:
    """Sub-steps of ``m vdot = F - F_f`` with LuGre friction, for a fixed mass and step.

    Notes
    -----
    Velocity: ``m (v+ - v) / h = F - sigma_0 z - sigma_1 (v+ - r z) - sigma_2 v+`` (damping
    implicit). Bristles: backward Euler of ``zdot = v+ - r+ z``, i.e.
    ``z+ = (z + h v+) / (1 + h r+)``: unconditionally stable, monotone, and exact in steady
    sliding (``z -> g(v) sgn(v) / sigma_0``).

    Parameters
    ----------
    lp : LuGreParams
    mass_kg : float or ndarray (n,)
    h_s : float
        Sub-step (s).
    """

    def __init__(self, lp: LuGreParams, mass_kg: np.ndarray | float, h_s: float):
        self.lp = lp
        self.h_s = h_s
        # 0-d arrays (or per-limb arrays): numpy combines them with an (n,) array faster than
        # Python floats; the values and roundings are those of the formulas above.
        const = np.asarray
        self._mass = const(mass_kg, dtype=float)
        self._h = const(h_s, dtype=float)
        self._s0 = const(lp.sigma0_n_per_m, dtype=float)
        self._s1 = const(lp.sigma1_n_s_per_m, dtype=float)
        self._denominator = const(mass_kg + h_s * (lp.sigma1_n_s_per_m + lp.sigma2_n_s_per_m))
        self._inv_vs = const(1.0 / lp.stribeck_velocity_m_s, dtype=float)
        self._fc = const(lp.coulomb_n, dtype=float)
        self._fs_minus_fc = const(lp.static_n - lp.coulomb_n, dtype=float)
        self._one = const(1.0)

    def __call__(
        self,
        velocity_m_s: np.ndarray,
        bristle_m: np.ndarray,
        relax_rate_per_s: np.ndarray,
        applied_force_n: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(velocity_m_s, bristle_m, relax_rate_per_s)`` at the end of the sub-step."""
        h = self._h
        v_new = (
            self._mass * velocity_m_s
            + h * (applied_force_n - (self._s0 - self._s1 * relax_rate_per_s) * bristle_m)
        ) / self._denominator
        ratio = v_new * self._inv_vs
        stribeck_n = self._fc + self._fs_minus_fc * np.exp(-(ratio * ratio))  # g(v)
        rate = (self._s0 / stribeck_n) * np.abs(v_new)
        z_new = (bristle_m + h * v_new) / (self._one + h * rate)
        return v_new, z_new, rate


def lugre_force(
    lp: LuGreParams,
    velocity_m_s: np.ndarray,
    bristle_m: np.ndarray,
    relax_rate_per_s: np.ndarray,
) -> np.ndarray:
    """``F_f = sigma_0 z + sigma_1 zdot + sigma_2 v`` with ``zdot = v - r z`` (N)."""
    z_dot = velocity_m_s - relax_rate_per_s * bristle_m
    return (
        lp.sigma0_n_per_m * bristle_m
        + lp.sigma1_n_s_per_m * z_dot
        + lp.sigma2_n_s_per_m * velocity_m_s
    )
