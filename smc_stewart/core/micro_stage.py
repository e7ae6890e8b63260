"""The micro-stage (piezo) loop of a limb: piezo voltage from the tip error, and its feed-forward.

The micro stage is the piezo stack on the nut, nominally ``m_p zdd + c_p zd + k_p z = T_N v -
f_2`` (5.5) in its extension ``z = q_2 - q_1`` (m, 0 at 0 V). In the dual-stage scheme
(Sec. 5.4, Fig. 5.8) its reference is the macro stage's tracking error, so its error is the
tip error ``r - q_2``, measured by the tip sensor alone.

- :class:`MicroSmcLoop`: SMC (4.6) plus the SMC disturbance observer (4.2)-(4.9) on (5.5),
  with a feed-forward voltage added (:class:`MeasuredFeedforward`, :class:`ModelFeedforward`;
  :class:`ReferenceFeedforward` for the piezo alone);
- :class:`MicroPidLoop`: the PID baseline;
- :class:`HeldPiezo`: the single-stage modes' piezo, held at a fixed voltage.

Every voltage is clipped to the amplifier range, the SMC's and PID's with anti-windup.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from smc_stewart.core.alpha_beta import AlphaBetaPredictor
from smc_stewart.core.disturbance_observer import SmcDisturbanceObserver
from smc_stewart.core.limb_config import LimbControlConfig
from smc_stewart.core.loop_signals import BackwardDifference, CommandDelay
from smc_stewart.core.pid import DiscretePid
from smc_stewart.core.smc import DiscreteSmc

__all__ = [
    'HeldPiezo',
    'MeasuredFeedforward',
    'MicroPidLoop',
    'MicroSmcLoop',
    'ModelFeedforward',
    'ReferenceFeedforward',
    'make_piezo_feedforward',
]


class MicroSmcLoop:
    """Piezo loop of ``n`` channels: SMC (4.6) plus disturbance observer (4.2)-(4.9) on (5.5).

    ``v = clip(u_SMC + alpha F_d_hat / T_N + v_ff)`` within the amplifier range (V), the
    observer on the extension ``z`` and fed the voltage that acted.

    Parameters
    ----------
    cfg : LimbControlConfig
        ``micro`` (SMC gains), ``micro_observer``, ``micro_model``, ``voltage_min_v``,
        ``voltage_max_v``.
    n : int
    period_s : float
    compensate : bool
        Run the observer and add its compensation (4.9); without it the SMC acts alone.
    """

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float, compensate: bool = True):
        self.n = n
        self._smc = DiscreteSmc(cfg.micro, period_s, n, cfg.voltage_min_v, cfg.voltage_max_v)
        self._observer = None
        if compensate:
            obs = cfg.micro_observer
            self._observer = SmcDisturbanceObserver(
                cfg.micro_model, obs.smc, obs.alpha, period_s, n
            )
        self._output_rate = BackwardDifference(period_s, n)

    def reset(
        self,
        extension_m: np.ndarray | float = 0.0,
        voltage_v: np.ndarray | float = 0.0,
        feedforward_v: np.ndarray | None = None,
    ) -> None:
        """Restart bumpless from the voltage acting now (V) at the extension ``z`` (m).

        The observer starts at rest at ``extension_m`` with the disturbance estimate that
        explains ``voltage_v`` in steady state; the SMC's ``u(k-1)`` so that its output plus
        the compensation and the feed-forward at this extension (``feedforward_v``) is
        ``voltage_v``.
        """
        u0 = voltage_v
        if self._observer is not None:
            self._observer.reset(extension_m, voltage_v)
            u0 = voltage_v - self._observer.compensation()
        if feedforward_v is not None:
            u0 = u0 - feedforward_v
        self._smc.reset(u0)
        self._output_rate.reset()

    def command(
        self,
        reference_m: np.ndarray,
        reference_rate_m_s: np.ndarray,
        output_m: np.ndarray,
        extension_m: np.ndarray,
        applied_voltage_v: np.ndarray,
        feedforward_v: np.ndarray | None = None,
    ) -> np.ndarray:
        """Piezo voltage (V), shape (n,).

        Parameters
        ----------
        reference_m, reference_rate_m_s : ndarray, shape (n,)
            What ``output_m`` must follow (m) and its rate (m/s).
        output_m : ndarray, shape (n,)
            The controlled output (m): the tip in the dual stage, ``z`` for the piezo alone.
        extension_m : ndarray, shape (n,)
            The extension ``z`` (m) the observer compares with its model.
        applied_voltage_v : ndarray, shape (n,)
            The voltage that acted over the last period (V).
        feedforward_v : ndarray, shape (n,), optional
            Added to the output before clipping (V).
        """
        output_rate = self._output_rate(output_m)
        offset = 0.0
        if self._observer is not None:
            self._observer.update(extension_m, applied_voltage_v)
            offset = self._observer.compensation()
        if feedforward_v is not None:
            offset = offset + feedforward_v
        return self._smc.step(reference_m - output_m, reference_rate_m_s - output_rate, offset)

    @property
    def disturbance_n(self) -> np.ndarray:
        """The observer's ``F_d_hat`` (N), shape (n,); zeros without compensation."""
        return np.zeros(self.n) if self._observer is None else self._observer.estimate_n

    @property
    def saturation_count(self) -> np.ndarray:
        """Ticks the voltage was clipped to the amplifier range, per channel (int)."""
        return self._smc.saturation_count


class MicroPidLoop:
    """Piezo loop of ``n`` limbs: the PID baseline on the tip error ``r - q_2`` (V).

    Parameters
    ----------
    cfg : LimbControlConfig
        ``pid_micro``, ``voltage_min_v``, ``voltage_max_v``.
    n : int
    period_s : float
    """

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float):
        self.n = n
        self._pid = DiscretePid(cfg.pid_micro, period_s, n, cfg.voltage_min_v, cfg.voltage_max_v)
        self._tip_rate = BackwardDifference(period_s, n)

    def reset(self, voltage_v: np.ndarray) -> None:
        """Restart bumpless: the integral term carries ``voltage_v`` (V)."""
        self._pid.reset(voltage_v)
        self._tip_rate.reset()

    def command(
        self, reference_m: np.ndarray, reference_rate_m_s: np.ndarray, tip_m: np.ndarray
    ) -> np.ndarray:
        """Piezo voltage (V), shape (n,): PID on ``r - q_2`` and ``r_dot - dq_2`` (2.16)."""
        tip_rate = self._tip_rate(tip_m)
        return self._pid.step(reference_m - tip_m, reference_rate_m_s - tip_rate)

    @property
    def disturbance_n(self) -> np.ndarray:
        """No observer: zeros (N), shape (n,)."""
        return np.zeros(self.n)

    @property
    def saturation_count(self) -> np.ndarray:
        """Ticks the voltage was clipped to the amplifier range, per limb (int)."""
        return self._pid.saturation_count


class HeldPiezo:
    """The single-stage modes' piezo: no loop, a fixed voltage ``voltage_v`` (V) on ``n`` limbs."""

    def __init__(self, voltage_v: float, n: int):
        self.voltage_v = voltage_v
        self.n = n
        self.saturation_count = np.zeros(n, dtype=int)

    def command(self) -> np.ndarray:
        """The held voltage (V), shape (n,)."""
        return np.full(self.n, self.voltage_v)

    @property
    def disturbance_n(self) -> np.ndarray:
        """No observer: zeros (N), shape (n,)."""
        return np.zeros(self.n)


class _PiezoInverse:
    """Nominal static inverse of (5.5), ``v = k_N z / T_N`` (V for an extension in m)."""

    def __init__(self, cfg: LimbControlConfig, period_s: float):
        model = cfg.micro_model
        # 0-d arrays: numpy combines them with (n,) arrays faster than Python floats.
        self._stiffness = np.array(model.stiffness_n_per_m)
        self._input_gain = np.array(model.input_gain)
        # The voltage computed at tick k acts over [k + d, k + d + 1] and sets z(k + d + 1)
        # (the piezo is static at the loop rate): (d + 1) T_s ahead.
        self._lead_s = np.array((cfg.transport_delay_samples + 1) * period_s)

    def voltage(self, extension_m: np.ndarray) -> np.ndarray:
        """The voltage (V) that holds ``extension_m`` (m) against the stiffness."""
        return self._stiffness * extension_m / self._input_gain


class ReferenceFeedforward(_PiezoInverse):
    """Piezo-only feed-forward (Sec. 4.3): ``v_ff = k_N (r + (d + 1) T_s r_dot) / T_N`` (5.5),
    the reference extension when this command acts."""

    def __call__(self, reference_m: np.ndarray, reference_rate_m_s: np.ndarray) -> np.ndarray:
        """The feed-forward voltage (V), shape (n,), from ``r`` (m) and its rate (m/s)."""
        return self.voltage(reference_m + self._lead_s * reference_rate_m_s)


class MeasuredFeedforward(_PiezoInverse):
    """Dual-stage piezo feed-forward from the measured macro error (``feedforward_source:
    measured``).

    ``v_ff = k_N z_ff / T_N`` (5.5) for the extension the piezo must have when this command
    acts, ``z_ff = r(k + d + 1) - q_1(k + d + 1)``: ``r - q_1`` from the nut estimate the
    macro loop uses, through an alpha-beta tracker (:mod:`~smc_stewart.core.alpha_beta`,
    bandwidth ``micro_feedforward_filter_hz``) that smooths the tip sensor's noise and
    extrapolates the error's rate over the ``d + 1`` periods.
    """

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float):
        super().__init__(cfg, period_s)
        self._tracker = AlphaBetaPredictor(cfg.micro_feedforward_filter_hz, period_s, n)

    def reset(self, extension_m: np.ndarray) -> np.ndarray:
        """Restart at the extension the piezo has now (m); returns its voltage (V)."""
        self._tracker.reset(extension_m)
        return self.voltage(extension_m)

    def __call__(
        self,
        reference_m: np.ndarray,
        reference_rate_m_s: np.ndarray,
        nut_m: np.ndarray,
        current_a: np.ndarray,
    ) -> np.ndarray:
        """The feed-forward voltage (V), shape (n,), from ``r`` and the nut estimate (m)."""
        self._tracker.update(reference_m - nut_m)
        return self.voltage(self._tracker.predict(self._lead_s))


class ModelFeedforward(_PiezoInverse):
    """Dual-stage piezo feed-forward from the macro observer's model (``feedforward_source:
    model``).

    ``z_ff = r + (d + 1) T_s r_dot - q1_hat`` with ``q1_hat`` the macro observer's
    nominal-model prediction of the nut (4.2) after the currents in flight and this tick's
    act; ``v_ff = k_N z_ff / T_N`` (5.5). The nominal model is a free mass: it misses the
    friction's pre-sliding and break-away, and turns current jitter at rest into motion the
    bristle-held nut does not make.

    Parameters
    ----------
    cfg : LimbControlConfig
    period_s : float
    predict_nut : callable
        ``predict_nut(currents_a)``: the nut (m) after the currents act in turn
        (:meth:`~smc_stewart.core.macro_stage.MacroSmcLoop.predict_nut`).
    currents : CommandDelay
        The motor currents issued (A), for the ones in flight.
    """

    def __init__(
        self,
        cfg: LimbControlConfig,
        period_s: float,
        predict_nut: Callable[[list[np.ndarray]], np.ndarray],
        currents: CommandDelay,
    ):
        super().__init__(cfg, period_s)
        self._predict_nut = predict_nut
        self._currents = currents

    def reset(self, extension_m: np.ndarray) -> np.ndarray:
        """The voltage (V) of the extension the piezo has now (m)."""
        return self.voltage(extension_m)

    def __call__(
        self,
        reference_m: np.ndarray,
        reference_rate_m_s: np.ndarray,
        nut_m: np.ndarray,
        current_a: np.ndarray,
    ) -> np.ndarray:
        """The feed-forward voltage (V), shape (n,), from ``r`` (m), its rate (m/s) and this
        tick's current (A)."""
        q1_hat = self._predict_nut(self._currents.in_flight() + [current_a])
        return self.voltage(reference_m + self._lead_s * reference_rate_m_s - q1_hat)


def make_piezo_feedforward(
    cfg: LimbControlConfig,
    n: int,
    period_s: float,
    predict_nut: Callable[[list[np.ndarray]], np.ndarray],
    currents: CommandDelay,
) -> MeasuredFeedforward | ModelFeedforward | None:
    """The feed-forward ``control.micro.feedforward`` and ``feedforward_source`` configure,
    or None when it is off. ``predict_nut`` and ``currents``: see :class:`ModelFeedforward`."""
    if not cfg.micro_feedforward:
        return None
    if cfg.micro_feedforward_source == 'measured':
        return MeasuredFeedforward(cfg, n, period_s)
    return ModelFeedforward(cfg, period_s, predict_nut, currents)
