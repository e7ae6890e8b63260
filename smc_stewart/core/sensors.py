"""Sensor models of a dual-stage limb: motor encoder and tip position sensor.

- Encoder: incremental, ``counts_per_rev`` counts per motor revolution; the position is the
  count times the travel per count (16.5 nm by default, see
  :class:`~smc_stewart.core.ball_screw.BallScrewParams`), i.e. ``floor`` quantisation.
- Tip sensor: white Gaussian noise (``tip_noise_std_m``) then rounding to the resolution
  (``tip_resolution_m``). Default: a modern capacitive sensor, 1 nm resolution, 0.3 nm rms
  noise. ``config/presets/thesis_sensors.yaml``: the thesis's SLVC transducer, 1 um (Sec. 7.2).

The noise generator is seeded, so a run is reproducible for a given seed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from smc_stewart.core.params import require_float

__all__ = ['NOISE_BLOCK', 'SensorParams', 'LimbSensors']

NOISE_BLOCK = 256  # tip-noise readings drawn from the generator at a time


@dataclass(frozen=True)
class SensorParams:
    """Tip-sensor parameters (the encoder resolution comes from the ball screw)."""

    tip_resolution_m: float = 1.0e-9
    tip_noise_std_m: float = 0.3e-9

    @classmethod
    def from_params(cls, params: Mapping[str, Any], prefix: str = 'sensors.') -> SensorParams:
        """Read ``sensors.tip_resolution_m`` (> 0) and ``sensors.tip_noise_std_m`` (>= 0)."""
        return cls(
            tip_resolution_m=require_float(
                params, prefix + 'tip_resolution_m', min_value=0.0, min_inclusive=False
            ),
            tip_noise_std_m=require_float(params, prefix + 'tip_noise_std_m', min_value=0.0),
        )


class LimbSensors:
    """Encoder and tip sensor of ``n`` limbs, with a seeded noise generator.

    The tip noise is drawn from the generator in blocks of :data:`NOISE_BLOCK` readings
    (the same numbers, in the same order, as one draw per reading).
    """

    def __init__(self, p: SensorParams, encoder_resolution_m: float, n: int, seed: int = 0):
        self.p = p
        self.encoder_resolution_m = encoder_resolution_m
        self.n = n
        self._rng = np.random.default_rng(seed)
        self._noise = np.empty((0, n))
        self._next_noise = 0

    def encoder(self, macro_position_m: np.ndarray) -> np.ndarray:
        """Quantised macro position (m): whole counts times the travel per count."""
        res = self.encoder_resolution_m
        return np.floor(macro_position_m / res) * res

    def _tip_noise(self) -> np.ndarray:
        if self._next_noise == self._noise.shape[0]:
            self._noise = self._rng.normal(0.0, self.p.tip_noise_std_m, (NOISE_BLOCK, self.n))
            self._next_noise = 0
        row = self._noise[self._next_noise]
        self._next_noise += 1
        return row

    def tip(self, tip_position_m: np.ndarray) -> np.ndarray:
        """Noisy, quantised tip position (m)."""
        noisy = tip_position_m
        if self.p.tip_noise_std_m > 0.0:
            noisy = tip_position_m + self._tip_noise()
        res = self.p.tip_resolution_m
        return np.rint(noisy / res) * res  # = np.round (half to even), without its wrapper
