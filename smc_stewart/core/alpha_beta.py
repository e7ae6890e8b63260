"""Alpha-beta tracker: a noisy sampled signal's level and rate, and its value a few periods on.

Used by the dual-stage piezo feed-forward (:mod:`~smc_stewart.core.dual_stage`) to predict
the macro stage's tracking error ``r - q_1`` at the tick the piezo voltage acts, from the
measured nut position. Per channel, every period ``T``:

.. math::

    \\hat x^-(k) = \\hat x(k-1) + T \\hat v(k-1), \\qquad
    \\rho(k) = x(k) - \\hat x^-(k)

    \\hat x(k) = \\hat x^-(k) + \\alpha \\rho(k), \\qquad
    \\hat v(k) = \\hat v(k-1) + (\\beta / T) \\rho(k)

a constant-velocity model whose error dynamics have the characteristic polynomial
``z^2 - (2 - alpha - beta) z + (1 - alpha)``. With ``alpha = 1 - p^2`` and
``beta = (1 - p)^2`` both poles sit at ``p = exp(-2 pi f T)``: critically damped, bandwidth
``f`` (Hz). A ramp is followed without lag (and predicted exactly), white measurement noise
is attenuated the more the lower ``f``; a change of slope is followed within ~1 / f.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ['AlphaBetaPredictor', 'alpha_beta_gains']


def alpha_beta_gains(bandwidth_hz: float, period_s: float) -> tuple[float, float]:
    """``(alpha, beta)`` placing both error poles at ``exp(-2 pi f T)`` (see module docstring)."""
    if not bandwidth_hz > 0.0:
        raise ValueError(f'alpha-beta bandwidth must be positive, got {bandwidth_hz!r} Hz')
    if not period_s > 0.0:
        raise ValueError(f'period must be positive, got {period_s!r} s')
    pole = math.exp(-2.0 * math.pi * bandwidth_hz * period_s)
    return 1.0 - pole * pole, (1.0 - pole) ** 2


class AlphaBetaPredictor:
    """Vectorised alpha-beta tracker for ``n`` channels.

    Parameters
    ----------
    bandwidth_hz : float
        ``f`` of the module docstring (> 0).
    period_s : float
    n : int
    """

    def __init__(self, bandwidth_hz: float, period_s: float, n: int):
        alpha, beta = alpha_beta_gains(bandwidth_hz, period_s)
        self.bandwidth_hz = float(bandwidth_hz)
        self.period_s = float(period_s)
        self.n = n
        # 0-d arrays: numpy combines them with (n,) arrays faster than Python floats.
        self._alpha = np.array(alpha)
        self._beta_per_s = np.array(beta / period_s)
        self._period = np.array(period_s)
        self.reset(0.0)

    def reset(self, value: np.ndarray | float, rate: np.ndarray | float = 0.0) -> None:
        """Start at ``value`` moving at ``rate`` (per second)."""
        self.value = np.broadcast_to(np.asarray(value, float), (self.n,)).copy()
        self.rate = np.broadcast_to(np.asarray(rate, float), (self.n,)).copy()

    def update(self, measured: np.ndarray) -> np.ndarray:
        """Take this tick's sample; returns the filtered value ``x_hat(k)``, shape (n,)."""
        predicted = self.value + self._period * self.rate
        residual = measured - predicted
        self.value = predicted + self._alpha * residual
        self.rate = self.rate + self._beta_per_s * residual
        return self.value

    def predict(self, ahead_s: np.ndarray | float) -> np.ndarray:
        """The tracked signal ``ahead_s`` seconds after the last sample, shape (n,)."""
        return self.value + ahead_s * self.rate
