"""Coleman-Hodgdon (Banning) voltage-charge hysteresis of a piezo stack, thesis (3.12)-(3.14).

The hysteresis element ``H`` of the electromechanical model (Fig. 3.3) relates the
hysteresis voltage ``u_h`` to the charge ``q`` of the stack by the rate-independent
differential equation

.. math::

    \\dot q = \\alpha_h |\\dot u_h| (f(u_h) - q) + \\dot u_h g(u_h),
    \\qquad f(u_h) = a_h u_h, \\quad g(u_h) = b_h                       (3.12)-(3.14)

Unit interpretation (documented choice)
---------------------------------------
With ``q`` in coulomb and ``u_h`` in volt, ``a_h`` and ``b_h`` are capacitances (F) and
``alpha_h`` is in 1/V. Table 3.1 lists ``a_h = 5``, ``b_h = 4.5``, ``alpha_h = 1.8`` without
units. Read as farads they make ``u_h`` about a millionth of the stack voltage (no hysteresis
at all), so we read ``a_h`` and ``b_h`` in microfarad (uC/V, the order of ``C_e`` = 2.4 uF)
and ``alpha_h`` in 1/V. Taken literally that way the loop of a quasi-static 0-100 V sine is
only about 0.1 % of the displacement span: with ``alpha_h = 1.8 /V`` the branches saturate
within a volt and the width is set by ``(a_h - b_h) / alpha_h``. The preset
``config/presets/thesis_hysteresis.yaml`` (``b_h = 2.25 uF``, ``alpha_h = 0.03 /V``) gives the
15-20 % the thesis reports (Sec. 3.1); see :func:`quasi_static_loop_width`.

Stepping: since the model is rate independent it is advanced by increments. With
``q = C_e (u_in - u_h) + T_em x`` (3.6)-(3.9) the driving charge increment
``r = C_e du_in + T_em dx`` splits as ``r = du_h (C_e + b_h + alpha_h sgn(du_h) w)`` with
``w = a_h u_h - q`` (the factor is positive for valid parameters, checked by
:meth:`HysteresisParams.validate`); :func:`hysteresis_increment` integrates this exactly
along the increment.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from smc_stewart.core.params import ConfigError, require_float

__all__ = [
    'HysteresisIncrement',
    'HysteresisParams',
    'hysteresis_increment',
    'quasi_static_loop_width',
]


@dataclass(frozen=True)
class HysteresisParams:
    """Parameters of (3.12)-(3.14).

    Attributes
    ----------
    a_f : float
        ``a_h``, slope of the centre curve ``f(u_h) = a_h u_h`` (F). Table 3.1: 5 (read as uF).
    b_f : float
        ``b_h``, average branch slope ``g = b_h`` (F). Table 3.1: 4.5 (read as uF).
    alpha_per_v : float
        ``alpha_h``, rate at which a branch approaches the centre curve (1/V). Table 3.1: 1.8.
    """

    a_f: float = 5.0e-6
    b_f: float = 4.5e-6
    alpha_per_v: float = 1.8

    @classmethod
    def from_params(
        cls, params: Mapping[str, Any], prefix: str = 'plant.piezo.', capacitance_f: float = 0.0
    ) -> HysteresisParams:
        """Read ``<prefix>hysteresis_a_f``, ``hysteresis_b_f``, ``hysteresis_alpha_per_v``."""
        hp = cls(
            a_f=require_float(params, prefix + 'hysteresis_a_f', min_value=0.0),
            b_f=require_float(params, prefix + 'hysteresis_b_f', min_value=0.0),
            alpha_per_v=require_float(params, prefix + 'hysteresis_alpha_per_v', min_value=0.0),
        )
        hp.validate(capacitance_f, prefix)
        return hp

    def validate(self, capacitance_f: float, prefix: str = 'plant.piezo.') -> None:
        """Refuse parameters whose reversal branch would have a non-positive slope.

        Just after a reversal ``|w|`` can reach ``(a_h - b_h)``, so the increment divisor
        ``C_e + b_h - alpha_h |w|`` stays positive iff ``C_e + 2 b_h - a_h > 0``.
        """
        if self.b_f > self.a_f:
            raise ConfigError(
                f"parameter '{prefix}hysteresis_b_f' = {self.b_f!r}: must be <= "
                f"'{prefix}hysteresis_a_f' = {self.a_f!r} (branch slope below centre slope)"
            )
        if capacitance_f + 2.0 * self.b_f - self.a_f <= 0.0:
            raise ConfigError(
                f"parameter '{prefix}hysteresis_a_f' = {self.a_f!r}: must be < C_e + 2 b_h = "
                f'{capacitance_f + 2.0 * self.b_f!r} F (else the charge-voltage branch folds)'
            )


NEWTON_ITERATIONS = 2  # from the explicit first-order guess; exact to ~1e-9 V per increment
EXPLICIT_LIMIT = 1e-4  # |alpha_h du_h| below which the first-order increment is used as is


def hysteresis_increment(
    drive_charge_c: np.ndarray,
    u_h_v: np.ndarray,
    q_c: np.ndarray,
    capacitance_f: float,
    hp: HysteresisParams,
) -> np.ndarray:
    """Increment of the hysteresis voltage for a driving charge increment, (3.12)-(3.14).

    One call of :class:`HysteresisIncrement` (which see); loops that step every period hold
    one of those instead.

    Parameters
    ----------
    drive_charge_c : ndarray, shape (n,)
        ``r = C_e du_in + T_em dx`` over the increment (C).
    u_h_v, q_c : ndarray, shape (n,)
        Present hysteresis voltage (V) and stack charge (C).
    capacitance_f : float
        ``C_e`` (F).
    hp : HysteresisParams

    Returns
    -------
    ndarray, shape (n,)
        ``du_h`` (V).
    """
    return HysteresisIncrement(capacitance_f, hp)(drive_charge_c, u_h_v, q_c)


class HysteresisIncrement:
    """``du_h`` for a driving charge increment, (3.12)-(3.14), with the constants prepared.

    Along a monotone increment ``delta`` of ``u_h`` (sign ``s``), (3.12)-(3.14) give
    ``dw / du_h = a_h - b_h - alpha_h s w`` for ``w = a_h u_h - q``, so ``w`` relaxes
    exponentially to ``w_ss = s (a_h - b_h) / alpha_h`` and the driving charge consumed is

    .. math::

        r(\\delta) = (C_e + a_h) \\delta + (1 - e^{-\\alpha_h |\\delta|}) (w_0 - w_{ss})

    which is solved for ``delta`` by Newton's method (``r`` is strictly increasing in
    ``delta`` for valid parameters). The update is exact for any increment size (the model is
    rate independent), so coarse sub-steps cannot overshoot a branch.

    Parameters
    ----------
    capacitance_f : float
        ``C_e`` (F).
    hp : HysteresisParams
    """

    def __init__(self, capacitance_f: float, hp: HysteresisParams):
        alpha = hp.alpha_per_v
        self.capacitance_f = capacitance_f
        self.hp = hp
        self._alpha = alpha
        # 0-d arrays: numpy combines them with an (n,) array faster than Python floats
        # (no scalar conversion per operation); the values and roundings are the same.
        self._alpha_0d = np.array(alpha)
        self._minus_alpha = np.array(-alpha)
        self._a_f = np.array(hp.a_f)
        self._branch_cap = np.array(capacitance_f + hp.b_f)  # C_e + b_h
        self._slope = np.array(capacitance_f + hp.a_f)  # C_e + a_h
        self._w_ss = np.array((hp.a_f - hp.b_f) / alpha) if alpha else None

    def __call__(self, drive_charge_c: np.ndarray, u_h_v: np.ndarray, q_c: np.ndarray):
        """``du_h`` (V) for ``r`` = ``drive_charge_c`` (C) at ``u_h_v`` (V), ``q_c`` (C)."""
        r = drive_charge_c
        if self._alpha == 0.0:
            return r / self._branch_cap
        sign = np.sign(r)
        alpha_s = self._alpha_0d * sign
        w0 = self._a_f * u_h_v - q_c
        delta = r / (self._branch_cap + alpha_s * w0)
        abs_delta = np.abs(delta)
        if np.maximum.reduce(abs_delta) * self._alpha < EXPLICIT_LIMIT:
            return delta  # first-order guess already exact to O((alpha delta)^2) ~ 1e-8
        # w0 - w_ss with w_ss = s (a - b) / alpha
        offset = w0 - sign * self._w_ss
        slope = self._slope
        for iteration in range(NEWTON_ITERATIONS):
            if iteration:
                abs_delta = np.abs(delta)
            # exp(-|alpha delta|) with alpha > 0: the same rounding as exp(-abs(alpha * delta))
            decay = np.exp(abs_delta * self._minus_alpha)
            delta = delta - (slope * delta + offset - decay * offset - r) / (
                slope + alpha_s * decay * offset
            )
        return delta


def quasi_static_loop_width(
    capacitance_f: float,
    transducer_n_per_v: float,
    stiffness_n_per_m: float,
    hp: HysteresisParams,
    voltage_min_v: float = 0.0,
    voltage_max_v: float = 100.0,
    samples_per_cycle: int = 4000,
    cycles: int = 3,
) -> tuple[float, float]:
    """Hysteresis loop width of a quasi-static sine between two voltages.

    The stack is driven by ``u_in = mid - amp cos(theta)`` slowly enough that the mechanics is
    static (``x = T_em u_p / k_p``, (3.11) without inertia and damping), and the steady loop
    of the last cycle is measured.

    Returns
    -------
    width_percent : float
        Largest vertical distance between the descending and ascending displacement branches
        at equal voltage, as a percentage of the displacement span.
    span_m : float
        Displacement span of the loop (m).
    """
    theta = np.linspace(0.0, 2.0 * np.pi * cycles, samples_per_cycle * cycles + 1)
    mid = 0.5 * (voltage_max_v + voltage_min_v)
    amp = 0.5 * (voltage_max_v - voltage_min_v)
    u_in = mid - amp * np.cos(theta)
    quasi_static_cap = capacitance_f + transducer_n_per_v**2 / stiffness_n_per_m
    u_h = np.zeros(1)
    q = np.array([quasi_static_cap * u_in[0]])
    x = np.empty_like(u_in)
    x[0] = transducer_n_per_v * u_in[0] / stiffness_n_per_m
    # Quasi-static: dq = C_tot (du_in - du_h) so the driving charge is C_tot du_in and the
    # same divisor applies with C_tot in place of C_e.
    for i in range(1, u_in.size):
        r = quasi_static_cap * (u_in[i] - u_in[i - 1])
        u_h = u_h + hysteresis_increment(np.array([r]), u_h, q, quasi_static_cap, hp)
        q = quasi_static_cap * (u_in[i] - u_h)
        x[i] = transducer_n_per_v * (u_in[i] - u_h[0]) / stiffness_n_per_m
    last = slice(u_in.size - samples_per_cycle - 1, u_in.size)
    u_last, x_last = u_in[last], x[last]
    half = samples_per_cycle // 2
    grid = np.linspace(voltage_min_v, voltage_max_v, 201)[1:-1]
    up = np.interp(grid, u_last[: half + 1], x_last[: half + 1])
    down = np.interp(grid, u_last[half:][::-1], x_last[half:][::-1])
    span = float(x_last.max() - x_last.min())
    return float(np.max(np.abs(down - up)) / span * 100.0), span
