"""Discrete PID baseline (positional form) for comparison with SMC + observer.

.. math::

    u(k) = K_p e(k) + K_i T_s \\sum_{j \\le k} e(j) + K_d \\dot e_f(k)

``de_f`` is the backward difference of ``e`` (or a rate passed in), optionally low-pass
filtered. Anti-windup: conditional integration (the integral is frozen while the output is
saturated and the error drives it further into saturation), output clipped to the limits.

The default gains in ``config/limb.yaml`` are the PID equivalent of the SMC law of the same
loop (``K_p = K (C + D) / T_s``, ``K_i = K C D / T_s``, ``K_d = K / T_s``), so both have the
same bandwidth and margins and the comparison isolates the disturbance observer.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from smc_stewart.core.params import require_float

__all__ = ['PidGains', 'DiscretePid']


@dataclass(frozen=True)
class PidGains:
    """``K_p`` (unit/m), ``K_i`` (unit/(m s)), ``K_d`` (unit s/m), derivative filter (Hz, 0 =
    none)."""

    kp: float
    ki: float
    kd: float
    derivative_filter_hz: float = 0.0

    @classmethod
    def from_params(cls, params: Mapping[str, Any], prefix: str) -> PidGains:
        """Read ``<prefix>kp``, ``ki``, ``kd`` (>= 0) and ``derivative_filter_hz``."""
        return cls(
            kp=require_float(params, prefix + 'kp', min_value=0.0),
            ki=require_float(params, prefix + 'ki', min_value=0.0),
            kd=require_float(params, prefix + 'kd', min_value=0.0),
            derivative_filter_hz=require_float(
                params, prefix + 'derivative_filter_hz', 0.0, min_value=0.0
            ),
        )


class DiscretePid:
    """Vectorised positional PID with conditional-integration anti-windup."""

    def __init__(self, gains: PidGains, period_s: float, n: int, u_min: float, u_max: float):
        if u_max <= u_min:
            raise ValueError(f'u_max = {u_max!r} must be > u_min = {u_min!r}')
        self.gains = gains
        self.period_s = period_s
        self.n = n
        self.u_min = u_min
        self.u_max = u_max
        fhz = gains.derivative_filter_hz
        self._beta = math.exp(-2.0 * math.pi * fhz * period_s) if fhz > 0.0 else 0.0
        self.reset()

    def reset(self, integral: np.ndarray | float = 0.0) -> None:
        """Zero the history; the integral term starts at ``integral`` (output units)."""
        self.integral = np.broadcast_to(np.asarray(integral, float), (self.n,)).copy()
        self._e_prev = None
        self._de_f = np.zeros(self.n)
        self.saturation_count = np.zeros(self.n, dtype=int)

    def step(
        self,
        error: np.ndarray,
        error_rate: np.ndarray | None = None,
        offset: np.ndarray | float = 0.0,
    ) -> np.ndarray:
        """One step; returns the clipped output (shape (n,)); ``offset`` is added before
        clipping (feed-forward, e.g. a bias voltage)."""
        g = self.gains
        ts = self.period_s
        if error_rate is None:
            de = np.zeros(self.n) if self._e_prev is None else (error - self._e_prev) / ts
        else:
            de = error_rate
        self._e_prev = error
        if self._beta:
            self._de_f = self._beta * self._de_f + (1.0 - self._beta) * de
            de = self._de_f
        trial = self.integral + g.ki * ts * error
        total = g.kp * error + trial + g.kd * de + offset
        clipped = np.clip(total, self.u_min, self.u_max)
        saturated = clipped != total
        self.saturation_count += saturated
        winding = saturated & (np.sign(total - clipped) == np.sign(error))
        self.integral = np.where(winding, self.integral, trial)
        return clipped
