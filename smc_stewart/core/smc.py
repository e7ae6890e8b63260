"""THE discrete-time sliding-mode control law, thesis (2.13)-(2.16) and (4.6).

.. math::

    s(k) = \\dot e(k) + C e(k)                                                   (sliding function)

    u(k) = u(k-1) + K \\left( D s(k) + \\frac{s(k) - s(k-1)}{T_s} \\right)      (2.15), (4.6)

``e`` is the tracking error (reference minus output), ``C`` (1/s) the slope of the sliding
line, ``D`` (1/s) the reaching rate of (2.7) and ``K`` the tuning gain of (2.14) with the
nominal ``(G B)^{-1}`` folded in, so ``K`` carries units (output unit * s^2 / m: A s^2/m for
the motor current, V s^2/m for the piezo voltage, N s^2/m in the observers). The law is a
PID in velocity form with zeros at ``-C`` and ``-D`` and gain ``K / T_s``
(ARCHITECTURE.md Sec. 5).

``de`` is either the backward difference (2.16) of ``e`` or, when the caller has it, a rate
it passes in (e.g. reference velocity minus the backward-differenced measurement); either
can be low-pass filtered (first order, ``derivative_filter_hz``).

Saturation with anti-windup for the incremental form: the output is clipped to
``[u_min, u_max]`` and the *clipped* value becomes ``u(k-1)`` for the next step, so the
integrator never winds up. When a compensation ``offset`` (disturbance observer, (4.9)) is
added, the stored SMC state is back-calculated as ``clip(u + offset) - offset``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from smc_stewart.core.params import ConfigError, require_float, require_str

__all__ = ['SmcGains', 'DiscreteSmc']

DERIVATIVES = ('backward', 'filtered')


@dataclass(frozen=True)
class SmcGains:
    """``C``, ``D``, ``K`` and the derivative option of one SMC loop."""

    c_per_s: float
    d_per_s: float
    gain_k: float
    derivative: str = 'backward'
    derivative_filter_hz: float = 0.0

    @classmethod
    def from_params(cls, params: Mapping[str, Any], prefix: str) -> SmcGains:
        """Read ``<prefix>c_per_s``, ``d_per_s``, ``gain_k`` (> 0), ``derivative``,
        ``derivative_filter_hz`` (required > 0 when ``derivative`` is ``filtered``)."""
        pos = {'min_value': 0.0, 'min_inclusive': False}
        derivative = require_str(params, prefix + 'derivative', 'backward', choices=DERIVATIVES)
        fhz = require_float(params, prefix + 'derivative_filter_hz', 0.0, min_value=0.0)
        if derivative == 'filtered' and fhz <= 0.0:
            raise ConfigError(
                f"parameter '{prefix}derivative_filter_hz' = {fhz!r}: must be > 0 when "
                f"'{prefix}derivative' is 'filtered'"
            )
        return cls(
            c_per_s=require_float(params, prefix + 'c_per_s', **pos),
            d_per_s=require_float(params, prefix + 'd_per_s', **pos),
            gain_k=require_float(params, prefix + 'gain_k', **pos),
            derivative=derivative,
            derivative_filter_hz=fhz,
        )


class DiscreteSmc:
    """Vectorised incremental SMC (2.15) for ``n`` channels.

    Parameters
    ----------
    gains : SmcGains
    period_s : float
        ``T_s``.
    n : int
        Number of channels (limbs).
    u_min, u_max : float
        Output limits (same unit as the output).
    """

    def __init__(
        self,
        gains: SmcGains,
        period_s: float,
        n: int,
        u_min: float | None,
        u_max: float | None,
    ):
        if u_min is not None and u_max is not None and u_max <= u_min:
            raise ValueError(f'u_max = {u_max!r} must be > u_min = {u_min!r}')
        self.gains = gains
        self.period_s = period_s
        self.n = n
        self.u_min = u_min
        self.u_max = u_max
        self._clip = u_min is not None and u_max is not None
        if gains.derivative == 'filtered':
            self._beta = math.exp(-2.0 * math.pi * gains.derivative_filter_hz * period_s)
        else:
            self._beta = 0.0
        # u(k) = u(k-1) + (K D + K / Ts) s(k) - (K / Ts) s(k-1)
        # Constants as 0-d arrays: numpy combines them with (n,) arrays faster than Python
        # floats (same values and roundings).
        self._inv_ts = np.array(1.0 / period_s)
        self._c = np.array(gains.c_per_s)
        self._k_now = np.array(gains.gain_k * (gains.d_per_s + 1.0 / period_s))
        self._k_prev = np.array(gains.gain_k / period_s)
        if self._clip:
            self._u_min = np.array(u_min)
            self._u_max = np.array(u_max)
        self.reset()

    def reset(self, u0: np.ndarray | float = 0.0) -> None:
        """Zero the error history; ``u(k-1)`` = ``u0``."""
        n = self.n
        self.u = np.broadcast_to(np.asarray(u0, float), (n,)).copy()
        self._e_prev = None
        self._s_prev = np.zeros(n)
        self._de_f = np.zeros(n)
        self.saturation_count = np.zeros(n, dtype=int)
        self.sliding_function = np.zeros(n)

    def step(
        self,
        error: np.ndarray,
        error_rate: np.ndarray | None = None,
        offset: np.ndarray | float = 0.0,
    ) -> np.ndarray:
        """One control step; returns the clipped total output ``u + offset``, shape (n,).

        Parameters
        ----------
        error : ndarray, shape (n,)
            ``e(k)`` (m).
        error_rate : ndarray, shape (n,), optional
            ``de(k)`` (m/s); the backward difference of ``error`` when omitted.
        offset : float or ndarray (n,)
            Added to the output before clipping (observer compensation); not integrated.
        """
        if error_rate is not None:
            de = error_rate
        elif self._e_prev is None:
            de = 0.0 * error
        else:
            de = (error - self._e_prev) * self._inv_ts
        self._e_prev = error
        if self._beta:
            self._de_f = self._beta * self._de_f + (1.0 - self._beta) * de
            de = self._de_f
        s = de + self._c * error
        u = self.u + (self._k_now * s - self._k_prev * self._s_prev)
        self._s_prev = s
        self.sliding_function = s
        if not self._clip:
            self.u = u
            return u + offset
        total = u + offset
        clipped = np.minimum(np.maximum(total, self._u_min), self._u_max)
        self.saturation_count += clipped != total
        self.u = clipped - offset
        return clipped
