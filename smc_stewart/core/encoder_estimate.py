"""Ball-screw position between encoder counts: the model prediction kept inside the count.

An incremental encoder reading ``n`` counts says only that the nut is somewhere in
``[n q, (n + 1) q)`` (``q`` = travel per count, 16.5 nm here; the quantisation of
:class:`~smc_stewart.core.sensors.LimbSensors`). Fed raw to the macro loop, each count flip
is a 16.5 nm step: the backward differences (2.16) and the macro observer (4.2)-(4.9) turn
it into a current kick, the nut hunts by a few nanometres at rest, and in the dual-stage
scheme the piezo cannot follow that hunting within the loop's one period of delay.

The estimate here is set-membership: the macro observer's nominal-model prediction of the
nut position for this tick (the one-step prediction of (4.2), driven by the current that
acted and the disturbance estimate), projected onto the interval the count allows. While
the prediction is consistent with the count the estimate moves smoothly with the model;
when the count says otherwise, the estimate is pulled to the nearest edge of the interval,
which is exactly where the nut just crossed a count boundary.
"""

from __future__ import annotations

import numpy as np

__all__ = ['EncoderIntervalEstimate']


class EncoderIntervalEstimate:
    """Nut position estimates for ``n`` limbs from floor-quantised encoder readings.

    Parameters
    ----------
    resolution_m : float
        Travel per count ``q`` (m).
    n : int
    """

    def __init__(self, resolution_m: float, n: int):
        if not resolution_m > 0.0:
            raise ValueError(f'encoder resolution must be positive, got {resolution_m!r} m')
        self.resolution_m = float(resolution_m)
        self.n = n
        self.position_m = np.zeros(n)

    def reset(self, encoder_m: np.ndarray | float) -> np.ndarray:
        """Start at the centre of the interval of the reading ``encoder_m`` (m)."""
        reading = np.broadcast_to(np.asarray(encoder_m, float), (self.n,))
        self.position_m = reading + 0.5 * self.resolution_m
        return self.position_m

    def update(self, encoder_m: np.ndarray, predicted_m: np.ndarray) -> np.ndarray:
        """The prediction ``predicted_m`` clipped to ``[encoder_m, encoder_m + q]`` (m)."""
        low = np.asarray(encoder_m, float)
        self.position_m = np.clip(predicted_m, low, low + self.resolution_m)
        return self.position_m
