"""Ball-screw (nut) position between encoder counts, kept inside the count.

Two estimates, both set-membership on the count (``control.macro.encoder_estimate``):

- :class:`EncoderIntervalEstimate` (``interval``): the macro observer's prediction, clipped;
- :class:`TipAidedNutEstimate` (``tip_aided``, dual-stage SMC): the tip sensor minus the
  nominal piezo model, with the model's offset pinned by the count crossings.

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

from smc_stewart.core.disturbance_observer import NominalModel

__all__ = ['EncoderIntervalEstimate', 'TipAidedNutEstimate']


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
        self._resolution_0d = np.array(self.resolution_m)  # faster with (n,) than a float
        self.position_m = np.zeros(n)

    def reset(self, encoder_m: np.ndarray | float) -> np.ndarray:
        """Start at the centre of the interval of the reading ``encoder_m`` (m)."""
        reading = np.broadcast_to(np.asarray(encoder_m, float), (self.n,))
        self.position_m = reading + 0.5 * self.resolution_m
        return self.position_m

    def update(self, encoder_m: np.ndarray, predicted_m: np.ndarray) -> np.ndarray:
        """The prediction ``predicted_m`` clipped to ``[encoder_m, encoder_m + q]`` (m)."""
        low = np.asarray(encoder_m, float)
        # = np.clip(predicted_m, low, low + q), without its wrapper
        self.position_m = np.minimum(np.maximum(predicted_m, low), low + self._resolution_0d)
        return self.position_m


class TipAidedNutEstimate:
    """Nut positions of ``n`` dual-stage limbs from the tip sensor, the piezo model and the count.

    The tip sensor sees nut plus piezo, ``tip = q_1 + z``, at 1 nm; the piezo extension
    follows its voltage through the nominal model (5.5) (``m_p zdd + c_p zd + k_p z = T_N v``,
    exact ZOH, fed the voltage that acted), up to an offset ``b`` that changes slowly
    (hysteresis, creep, gain error, a steady tip force). So ``s = tip - z_model`` is the nut
    position up to ``b``, with the tip sensor's resolution. ``b`` is kept as the interval of
    values consistent with every count so far: each tick intersects it with
    ``[n q - s, (n + 1) q - s]`` (widened by ``margin_m`` for the tip sensor's quantisation and
    noise) after widening it by ``drift_m_per_s * T`` for the slow changes. Every count the nut
    crosses pins ``b`` to within the margin, and at rest the tip sensor shows nut creep of a
    fraction of a count that the encoder cannot. The estimate is ``s`` plus the middle of
    that interval, clipped to the count; if the count contradicts the interval (``b`` moved
    faster than allowed, e.g. a sudden tip force), the interval restarts between the two,
    and the count alone bounds the estimate as in :class:`EncoderIntervalEstimate`.

    Parameters
    ----------
    resolution_m : float
        Travel per count ``q`` (m).
    n : int
    piezo_model : NominalModel
        The controller's nominal piezo model (input gain in N/V).
    period_s : float
    drift_m_per_s : float
        How fast the model offset ``b`` may change (m/s).
    margin_m : float
        Tip sensor quantisation and noise allowed in each constraint (m).
    """

    def __init__(
        self,
        resolution_m: float,
        n: int,
        piezo_model: NominalModel,
        period_s: float,
        drift_m_per_s: float,
        margin_m: float,
    ):
        if not resolution_m > 0.0:
            raise ValueError(f'encoder resolution must be positive, got {resolution_m!r} m')
        if not (drift_m_per_s >= 0.0 and margin_m >= 0.0):
            raise ValueError(
                f'drift ({drift_m_per_s!r} m/s) and margin ({margin_m!r} m) must be >= 0'
            )
        self.resolution_m = float(resolution_m)
        self.n = n
        self._ad, bd = piezo_model.discretise(period_s)
        self._bd_col = bd.reshape(2, 1) * piezo_model.input_gain  # per volt
        self._static_m_per_v = piezo_model.static_gain_m_per_input()
        # 0-d arrays for the per-tick update: faster with (n,) arrays than Python floats
        self._widen_0d = np.array(float(drift_m_per_s) * period_s)
        self._margin_0d = np.array(float(margin_m))
        self._resolution_0d = np.array(self.resolution_m)
        self._high_margin_0d = np.array(self.resolution_m + float(margin_m))
        self._half = np.array(0.5)
        self.reset(0.0, 0.0, 0.0)

    def reset(
        self,
        encoder_m: np.ndarray | float,
        voltage_v: np.ndarray | float,
        tip_m: np.ndarray | float,
    ) -> np.ndarray:
        """Start with the piezo model at rest at ``voltage_v`` and ``b`` known only from this
        reading; the estimate at the centre of the count (m, shape (n,))."""
        n = self.n
        reading = np.broadcast_to(np.asarray(encoder_m, float), (n,))
        volts = np.broadcast_to(np.asarray(voltage_v, float), (n,))
        self.model_state = np.vstack([self._static_m_per_v * volts, np.zeros(n)])
        s = np.broadcast_to(np.asarray(tip_m, float), (n,)) - self.model_state[0]
        self.offset_low_m = reading - s - self._margin_0d
        self.offset_high_m = reading + self.resolution_m - s + self._margin_0d
        self.position_m = reading + 0.5 * self.resolution_m
        return self.position_m

    def update(
        self, encoder_m: np.ndarray, tip_m: np.ndarray, applied_voltage_v: np.ndarray
    ) -> np.ndarray:
        """Advance the piezo model with the voltage that acted over ``[k-1, k]`` and return
        the nut estimate at ``k`` (m, shape (n,)) from the count and the tip reading."""
        state = np.dot(self._ad, self.model_state)  # = self._ad @ self.model_state, cheaper
        state += self._bd_col * applied_voltage_v
        self.model_state = state
        s = tip_m - state[0]
        low_count = encoder_m - s
        low = np.maximum(self.offset_low_m - self._widen_0d, low_count - self._margin_0d)
        high = np.minimum(self.offset_high_m + self._widen_0d, low_count + self._high_margin_0d)
        contradicted = low > high
        if contradicted.any():
            middle = self._half * (low + high)
            low = np.where(contradicted, middle, low)
            high = np.where(contradicted, middle, high)
        self.offset_low_m, self.offset_high_m = low, high
        # = np.clip(estimate, encoder_m, encoder_m + q), without its wrapper
        self.position_m = np.minimum(
            np.maximum(s + self._half * (low + high), encoder_m), encoder_m + self._resolution_0d
        )
        return self.position_m
