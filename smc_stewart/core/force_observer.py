"""External-force observer of a piezo stack, thesis (4.14)-(4.16).

The mechanical side with the piezo voltage ``u_p`` (4.14):
``m_N xdd + c_N xd + k_N x = T_N u_p - F_ext``. ``u_p`` is not measured: it is computed from
the applied voltage and the measured extension with the nominal electrical model and
hysteresis (3.6)-(3.9), (3.12)-(3.14). Then an SMC observer (4.15)-(4.16),
``m_N xdd_hat + c_N xd_hat + k_N x_hat = T_N u_p - u_force``, forces ``x_hat`` to ``x`` so
that ``u_force -> F_ext``. Unlike the total-disturbance observer it excludes the hysteresis,
so its estimate is the external force alone (positive compressing the stack), up to model
errors (the thesis reports 1-10 %).
"""

from __future__ import annotations

import numpy as np

from smc_stewart.core.disturbance_observer import NominalModel, SmcDisturbanceObserver
from smc_stewart.core.hysteresis import HysteresisIncrement
from smc_stewart.core.piezo import PiezoParams
from smc_stewart.core.smc import SmcGains

__all__ = ['ForceObserver']


class ForceObserver:
    """Vectorised force observer (4.14)-(4.16) for ``n`` piezo stacks.

    Parameters
    ----------
    piezo : PiezoParams
        Nominal piezo parameters (Table 3.1 and hysteresis).
    gains : SmcGains
        ``C_est``, ``D_est``, ``K_est`` (N s^2/m).
    period_s : float
    n : int
    """

    def __init__(self, piezo: PiezoParams, gains: SmcGains, period_s: float, n: int):
        self.piezo = piezo
        self.n = n
        model = NominalModel(
            piezo.mass_kg,
            piezo.damping_n_s_per_m,
            piezo.stiffness_n_per_m,
            piezo.transducer_n_per_v,
        )
        self._obs = SmcDisturbanceObserver(model, gains, 1.0, period_s, n)
        self._increment = HysteresisIncrement(piezo.capacitance_f, piezo.hysteresis)
        # 0-d arrays: numpy combines them with (n,) arrays faster than Python floats.
        self._capacitance_f = np.array(piezo.capacitance_f)
        self._transducer = np.array(piezo.transducer_n_per_v)
        self.reset()

    def reset(self) -> None:
        """Unloaded, 0 V, virgin hysteresis."""
        n = self.n
        self._u_h = np.zeros(n)
        self._q = np.zeros(n)
        self._u_in = np.zeros(n)
        self._x = np.zeros(n)
        self._obs.reset()
        self.piezo_voltage_v = np.zeros(n)

    def update(self, extension_m: np.ndarray, applied_voltage_v: np.ndarray) -> np.ndarray:
        """Advance one period; returns ``F_ext_hat`` (N), shape (n,).

        Parameters
        ----------
        extension_m : ndarray, shape (n,)
            Measured piezo extension ``x(k)`` (m).
        applied_voltage_v : ndarray, shape (n,)
            Voltage that acted over ``[k-1, k]`` (V).
        """
        c_e, t_em = self._capacitance_f, self._transducer
        r = c_e * (applied_voltage_v - self._u_in) + t_em * (extension_m - self._x)
        self._u_h = self._u_h + self._increment(r, self._u_h, self._q)
        self._u_in = applied_voltage_v
        self._x = extension_m
        u_p = applied_voltage_v - self._u_h  # (3.6)
        self._q = c_e * u_p + t_em * extension_m
        self.piezo_voltage_v = u_p
        return self._obs.update(extension_m, u_p)

    @property
    def estimate_n(self) -> np.ndarray:
        """Latest ``F_ext_hat`` (N)."""
        return self._obs.estimate_n
