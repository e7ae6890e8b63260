"""Electromechanical model of a piezo stack actuator, thesis (3.6)-(3.11) with hysteresis.

.. math::

    u_p = u_{in} - u_h \\quad (3.6), \\qquad u_h = H(q) \\quad (3.7), \\qquad
    q = C_e u_p + T_{em} x \\quad (3.8, 3.9),

    F_p = T_{em} u_p \\quad (3.10), \\qquad
    m_p \\ddot x + c_p \\dot x + k_p x = F_p - F_{ext} \\quad (3.11)

``H`` is the Coleman-Hodgdon equation of :mod:`smc_stewart.core.hysteresis`. Parameters
default to Table 3.1. The extension ``x`` is 0 at 0 V with no load and grows with voltage;
the amplifier range (``voltage_min_v`` .. ``voltage_max_v``) bounds it (0-100 V gives about
26 um with Table 3.1 literally, 19 um with the thesis-hysteresis preset).

Integration: the mechanical part is linear with poles near 1.9 kHz and 116 kHz, so it is
advanced with its exact zero-order-hold transition matrix over each sub-step; the
hysteresis coupling (``F_p`` depends on ``u_h``, which moves with ``x``) is updated once per
sub-step. The loop gain of that coupling, ``T_em^2 / ((C_e + b_h) k_p)`` ~ 0.3, is below one,
so the split converges for any sub-step length.

An environment contact (4.17), ``F_ext = K_ext x + B_ext xdot``, can be added to the external
force (a load cell / stiff environment against the tip).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import expm

from smc_stewart.core.hysteresis import HysteresisIncrement, HysteresisParams
from smc_stewart.core.params import ConfigError, require_float

__all__ = ['PiezoParams', 'PiezoStack', 'environment_force', 'zoh_second_order']


def zoh_second_order(
    mass_kg: float, damping_n_s_per_m: float, stiffness_n_per_m: float, period_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of ``m xdd + c xd + k x = F`` over ``period_s``.

    Returns ``(Ad, Bd)`` with ``[x, xd](k+1) = Ad [x, xd](k) + Bd F(k)``; Ad (2, 2), Bd (2,).
    """
    a = np.array(
        [[0.0, 1.0], [-stiffness_n_per_m / mass_kg, -damping_n_s_per_m / mass_kg]], dtype=float
    )
    b = np.array([0.0, 1.0 / mass_kg])
    big = np.zeros((3, 3))
    big[:2, :2] = a
    big[:2, 2] = b
    e = expm(big * period_s)
    return e[:2, :2].copy(), e[:2, 2].copy()


def environment_force(
    position_m: np.ndarray,
    velocity_m_s: np.ndarray,
    stiffness_n_per_m: np.ndarray | float,
    damping_n_s_per_m: np.ndarray | float,
) -> np.ndarray:
    """Environment reaction ``F_ext = K_ext x + B_ext xdot``, thesis (4.17) (N, shape (n,))."""
    return stiffness_n_per_m * position_m + damping_n_s_per_m * velocity_m_s


@dataclass(frozen=True)
class PiezoParams:
    """Piezo stack parameters (Table 3.1 defaults) and the amplifier range.

    Attributes
    ----------
    mass_kg, damping_n_s_per_m, stiffness_n_per_m : float
        ``m_p``, ``c_p``, ``k_p`` of (3.11).
    transducer_n_per_v : float or ndarray (n,)
        ``T_em`` (N/V), (3.9)-(3.10); an array only after :meth:`scaled` per stack.
    capacitance_f : float
        ``C_e`` (F), (3.8).
    hysteresis : HysteresisParams
        (3.12)-(3.14).
    voltage_min_v, voltage_max_v : float
        Amplifier output range; commands outside it are clipped.
    """

    mass_kg: float = 9.24e-4
    damping_n_s_per_m: float = 685.0
    stiffness_n_per_m: float = 8.0e6
    transducer_n_per_v: float = 3.9
    capacitance_f: float = 2.4e-6
    hysteresis: HysteresisParams = field(default_factory=HysteresisParams)
    voltage_min_v: float = 0.0
    voltage_max_v: float = 100.0

    @classmethod
    def from_params(cls, params: Mapping[str, Any], prefix: str = 'plant.piezo.') -> PiezoParams:
        """Read the ``plant.piezo.*`` keys (see ``config/limb.yaml``)."""
        cap = require_float(params, prefix + 'capacitance_f', min_value=0.0, min_inclusive=False)
        vmin = require_float(params, prefix + 'voltage_min_v')
        vmax = require_float(params, prefix + 'voltage_max_v')
        if vmax <= vmin:
            raise ConfigError(
                f"parameter '{prefix}voltage_max_v' = {vmax!r}: must be > "
                f"'{prefix}voltage_min_v' = {vmin!r}"
            )
        return cls(
            mass_kg=require_float(params, prefix + 'mass_kg', min_value=0.0, min_inclusive=False),
            damping_n_s_per_m=require_float(params, prefix + 'damping_n_s_per_m', min_value=0.0),
            stiffness_n_per_m=require_float(
                params, prefix + 'stiffness_n_per_m', min_value=0.0, min_inclusive=False
            ),
            transducer_n_per_v=require_float(
                params, prefix + 'transducer_n_per_v', min_value=0.0, min_inclusive=False
            ),
            capacitance_f=cap,
            hysteresis=HysteresisParams.from_params(params, prefix, capacitance_f=cap),
            voltage_min_v=vmin,
            voltage_max_v=vmax,
        )

    def scaled(self, gain_scale: float | np.ndarray = 1.0) -> PiezoParams:
        """A copy with ``T_em`` multiplied by ``gain_scale`` (robustness studies).

        ``gain_scale`` may be one value per stack (ndarray (n,)): ``T_em`` is then an array
        that :class:`PiezoStack` broadcasts over its ``n`` stacks.
        """
        return PiezoParams(
            self.mass_kg,
            self.damping_n_s_per_m,
            self.stiffness_n_per_m,
            self.transducer_n_per_v * gain_scale,
            self.capacitance_f,
            self.hysteresis,
            self.voltage_min_v,
            self.voltage_max_v,
        )


class PiezoStack:
    """``n`` piezo stacks (3.6)-(3.14), advanced in sub-steps of length ``substep_s``.

    State per stack: extension ``x`` (m), its rate, hysteresis voltage ``u_h``, charge ``q``
    and the applied voltage. Start: everything zero (0 V, unloaded, virgin hysteresis).
    """

    def __init__(self, p: PiezoParams, n: int, substep_s: float):
        self.p = p
        self.n = n
        self.substep_s = substep_s
        self._ad, self._bd = zoh_second_order(
            p.mass_kg, p.damping_n_s_per_m, p.stiffness_n_per_m, substep_s
        )
        self._bd_col = self._bd.reshape(2, 1)
        # Per-step constants as 0-d arrays (T_em may be one per stack, ndarray (n,)): numpy
        # combines them with (n,) arrays faster than Python floats, same values and roundings.
        self._capacitance_f = np.asarray(p.capacitance_f, dtype=float)
        self._transducer = np.asarray(p.transducer_n_per_v, dtype=float)
        self._voltage_min_v = np.asarray(p.voltage_min_v, dtype=float)
        self._voltage_max_v = np.asarray(p.voltage_max_v, dtype=float)
        self._increment = HysteresisIncrement(p.capacitance_f, p.hysteresis)
        self.reset()

    def reset(self) -> None:
        """0 V, unloaded, at rest, virgin hysteresis."""
        n = self.n
        self.state = np.zeros((2, n))  # rows: x (m), xdot (m/s)
        self.u_h_v = np.zeros(n)
        self.q_c = np.zeros(n)
        self.voltage_v = np.zeros(n)
        self._u_p = np.zeros(n)  # u_in - u_h (3.6), kept with u_h_v and voltage_v

    @property
    def extension_m(self) -> np.ndarray:
        return self.state[0]

    @property
    def velocity_m_s(self) -> np.ndarray:
        return self.state[1]

    def set_voltage(self, voltage_v: np.ndarray) -> np.ndarray:
        """Apply a new (clipped) voltage: the instantaneous charge step moves ``u_h`` (3.8, 3.12).

        Returns the clipped voltage (V).
        """
        c_e = self._capacitance_f
        v = np.minimum(np.maximum(voltage_v, self._voltage_min_v), self._voltage_max_v)
        u_h = self.u_h_v
        u_h = u_h + self._increment(c_e * (v - self.voltage_v), u_h, self.q_c)
        self.u_h_v = u_h
        self.voltage_v = v
        self._update_charge(self.state[0])
        return v

    def force_n(self) -> np.ndarray:
        """Transduced force ``F_p = T_em (u_in - u_h)`` (3.6, 3.10), N."""
        return self._transducer * self._u_p

    def substep(self, external_force_n: np.ndarray, force_n: np.ndarray | None = None) -> None:
        """Advance one sub-step with ``F_p`` and ``F_ext`` held (exact ZOH for (3.11)).

        ``force_n`` is ``F_p`` if the caller already has it (:meth:`force_n`).
        """
        if force_n is None:
            force_n = self.force_n()
        x_old = self.state[0]
        state = np.dot(self._ad, self.state)  # = self._ad @ self.state, a cheaper call
        state += self._bd_col * (force_n - external_force_n)
        self.state = state
        x_new = state[0]
        u_h = self.u_h_v
        self.u_h_v = u_h + self._increment(self._transducer * (x_new - x_old), u_h, self.q_c)
        self._update_charge(x_new)

    def _update_charge(self, extension_m: np.ndarray) -> None:
        """``u_p = u_in - u_h`` and ``q = C_e u_p + T_em x`` (3.6)-(3.9) after ``u_h`` moved."""
        self._u_p = self.voltage_v - self.u_h_v
        self.q_c = self._capacitance_f * self._u_p + self._transducer * extension_m

    def step(
        self, voltage_v: np.ndarray, external_force_n: np.ndarray | float, substeps: int
    ) -> None:
        """Apply ``voltage_v`` (clipped to the amplifier range) and advance ``substeps``."""
        self.set_voltage(np.asarray(voltage_v, dtype=float))
        f = np.broadcast_to(np.asarray(external_force_n, dtype=float), (self.n,))
        for _ in range(substeps):
            self.substep(f)
