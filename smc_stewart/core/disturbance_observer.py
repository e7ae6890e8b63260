"""Sliding-mode disturbance observer on the nominal model, thesis (2.24)-(2.31), (4.1)-(4.9).

Plant with all uncertainty lumped into one force (4.1):
``m_N xdd + c_N xd + k_N x = b_N u_in - F_d``. Observer (4.2):

.. math::

    m_N \\ddot{\\hat x} + c_N \\dot{\\hat x} + k_N \\hat x = b_N u_{in} - \\hat F_d

driven by an SMC (4.6) on ``sigma = (x - x_hat)' + C (x - x_hat)`` so that ``x_hat -> x`` and
``F_d_hat -> F_d``. Compensation (4.9): ``u_in = u_0 + alpha F_d_hat / b_N``.

Sign: with ``e = x - x_hat``, the observer input ``v = -F_d_hat`` is the SMC output
``v(k) = v(k-1) + K (D sigma + (sigma(k) - sigma(k-1)) / T_s)`` (``x`` ahead of ``x_hat``
means less disturbance; (4.6) is written for the opposite sign convention of ``u``).

Discrete implementation: the nominal model is advanced with its exact ZOH transition over
one period, fed with the input that was *actually applied* over that period. With a
transport delay of ``d`` samples that is the command issued ``d + 1`` ticks ago, so the
observer is consistent with the delayed plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smc_stewart.core.piezo import zoh_second_order
from smc_stewart.core.smc import DiscreteSmc, SmcGains

__all__ = ['NominalModel', 'SmcDisturbanceObserver']


@dataclass(frozen=True)
class NominalModel:
    """``m xdd + c xd + k x = b u - F_d`` (SI; ``b`` in N per input unit)."""

    mass_kg: float
    damping_n_s_per_m: float
    stiffness_n_per_m: float
    input_gain: float

    def discretise(self, period_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact ZOH ``(Ad (2, 2), Bd (2,))`` for a force input."""
        return zoh_second_order(
            self.mass_kg, self.damping_n_s_per_m, self.stiffness_n_per_m, period_s
        )

    def static_gain_m_per_input(self) -> float:
        """``b / k`` (m per input unit); infinite for a free mass."""
        return self.input_gain / self.stiffness_n_per_m if self.stiffness_n_per_m else np.inf


class SmcDisturbanceObserver:
    """Vectorised SMC disturbance observer (4.2)-(4.9) for ``n`` channels.

    Parameters
    ----------
    model : NominalModel
    gains : SmcGains
        ``C``, ``D``, ``K`` of the observer SMC (``K`` in N s^2/m).
    alpha : float
        Compensation gain of (4.9) (1 = full compensation).
    period_s : float
    n : int
    """

    def __init__(
        self,
        model: NominalModel,
        gains: SmcGains,
        alpha: float,
        period_s: float,
        n: int,
    ):
        self.model = model
        self.alpha = alpha
        self.n = n
        self.period_s = period_s
        self._ad, self._bd = model.discretise(period_s)
        self._bd_col = self._bd.reshape(2, 1)
        self._smc = DiscreteSmc(gains, period_s, n, None, None)
        # 0-d arrays: numpy combines them with (n,) arrays faster than Python floats.
        self._input_gain = np.array(model.input_gain)
        self._alpha = np.array(alpha)
        self.reset()

    def reset(self, position_m: np.ndarray | float = 0.0, input_u: np.ndarray | float = 0.0):
        """Start at rest at ``position_m`` with the estimate matching a steady input."""
        n = self.n
        x = np.broadcast_to(np.asarray(position_m, float), (n,))
        self.state = np.vstack([x, np.zeros(n)])
        m = self.model
        # steady state: k x = b u - F_d  ->  F_d = b u - k x
        d0 = m.input_gain * np.broadcast_to(np.asarray(input_u, float), (n,)) - (
            m.stiffness_n_per_m * x
        )
        self._smc.reset(-d0)
        self.estimate_n = d0.copy()

    def update(self, measured_position_m: np.ndarray, applied_input: np.ndarray) -> np.ndarray:
        """Advance one period and return the disturbance estimate ``F_d_hat`` (N), shape (n,).

        Parameters
        ----------
        measured_position_m : ndarray, shape (n,)
            ``x(k)``.
        applied_input : ndarray, shape (n,)
            The input that acted on the plant over ``[k-1, k]`` (A or V).
        """
        self.advance(applied_input)
        return self.correct(measured_position_m)

    def advance(self, applied_input: np.ndarray) -> np.ndarray:
        """First half of :meth:`update`: the nominal model (4.2) over ``[k-1, k]``.

        Returns its position, the one-step prediction of ``x(k)`` (m, shape (n,)); call
        :meth:`correct` with the measurement next.
        """
        force = self._input_gain * applied_input - self.estimate_n
        state = np.dot(self._ad, self.state)  # = self._ad @ self.state, a cheaper call
        state += self._bd_col * force
        self.state = state
        return state[0]

    def correct(self, measured_position_m: np.ndarray) -> np.ndarray:
        """Second half of :meth:`update`: the observer SMC (4.6) on ``x(k) - x_hat(k)``."""
        v = self._smc.step(measured_position_m - self.state[0])
        self.estimate_n = -v
        return self.estimate_n

    def predict_position(self, inputs: list[np.ndarray]) -> np.ndarray:
        """Nominal-model position after applying ``inputs`` in turn (one per period), with the
        disturbance held at its estimate; a predictor for the delayed loop (m, shape (n,))."""
        state = self.state
        for u in inputs:
            state = np.dot(self._ad, state) + self._bd_col * (
                self._input_gain * u - self.estimate_n
            )
        return state[0]

    def compensation(self) -> np.ndarray:
        """``alpha F_d_hat / b_N`` (input units), the term added to the control (4.9)."""
        return self._alpha * self.estimate_n / self._input_gain
