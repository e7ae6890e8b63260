"""The macro-stage (ball-screw) loop of a limb: motor current from the limb's target.

The macro stage is the nut driven by the motor, nominally ``m_N q1dd + c_N q1d = K_N i - f_1``
(5.3), measured by the motor encoder. Both loops have the same three calls a tick, so the
limb controllers of :mod:`~smc_stewart.core.dual_stage` use either:

1. :meth:`~MacroSmcLoop.nut_position`: the nut position this tick, from the encoder count
   (and, between counts, :mod:`~smc_stewart.core.encoder_estimate`);
2. the limb controller builds the target (dual stage: ``r - c``, Sec. 5.4; single stage:
   ``r``, Fig. 5.4);
3. :meth:`~MacroSmcLoop.command`: the current for that target from the feedback (the nut, or
   in the single stage optionally the tip sensor).

:class:`MacroSmcLoop` is the SMC (2.15) with the SMC disturbance observer (4.2)-(4.9)
compensating (5.3)'s ``f_1``; :class:`MacroPidLoop` the PID baseline.
"""

from __future__ import annotations

import numpy as np

from smc_stewart.core.disturbance_observer import SmcDisturbanceObserver
from smc_stewart.core.encoder_estimate import EncoderIntervalEstimate, TipAidedNutEstimate
from smc_stewart.core.limb_config import ENCODER_ESTIMATES, LimbControlConfig
from smc_stewart.core.loop_signals import BackwardDifference
from smc_stewart.core.pid import DiscretePid
from smc_stewart.core.smc import DiscreteSmc

__all__ = ['MacroPidLoop', 'MacroSmcLoop']


class MacroSmcLoop:
    """Ball-screw loop of ``n`` limbs: SMC (2.15) plus disturbance observer (4.2)-(4.9) on (5.3).

    ``i = clip(u_SMC + alpha F_d_hat / K_N)`` within the current limit (A), with the
    observer on the feedback signal and fed the current that acted.

    Parameters
    ----------
    cfg : LimbControlConfig
        ``macro`` (SMC gains), ``macro_observer``, ``macro_model``, ``current_limit_a`` and,
        for the nut estimate, ``encoder_resolution_m``, ``micro_model``, ``tip_aided_*``.
    n : int
    period_s : float
    nut_estimate : str
        One of :data:`~smc_stewart.core.limb_config.ENCODER_ESTIMATES`: ``tip_aided`` (tip
        sensor minus the piezo model, needs the piezo loop), ``interval`` (the observer's
        one-step prediction) or ``raw`` (the count).
    tip_feedback : bool
        Feed back the tip sensor instead of the nut (single stage only).
    """

    def __init__(
        self,
        cfg: LimbControlConfig,
        n: int,
        period_s: float,
        nut_estimate: str,
        tip_feedback: bool = False,
    ):
        if nut_estimate not in ENCODER_ESTIMATES:
            raise ValueError(f'nut estimate {nut_estimate!r}: expected one of {ENCODER_ESTIMATES}')
        ilim = cfg.current_limit_a
        self._smc = DiscreteSmc(cfg.macro, period_s, n, -ilim, ilim)
        obs = cfg.macro_observer
        self._observer = SmcDisturbanceObserver(cfg.macro_model, obs.smc, obs.alpha, period_s, n)
        self._tip_aided = None
        self._interval = None
        if nut_estimate == 'tip_aided':
            self._tip_aided = TipAidedNutEstimate(
                cfg.encoder_resolution_m,
                n,
                cfg.micro_model,
                period_s,
                cfg.tip_aided_drift_m_per_s,
                cfg.tip_aided_margin_m,
            )
        elif nut_estimate == 'interval':
            self._interval = EncoderIntervalEstimate(cfg.encoder_resolution_m, n)
        self._tip_feedback = tip_feedback
        self._feedback_rate = BackwardDifference(period_s, n)

    def reset(
        self,
        current_a: np.ndarray,
        encoder_m: np.ndarray,
        tip_m: np.ndarray,
        voltage_v: np.ndarray,
    ) -> np.ndarray:
        """Restart bumpless from the current acting now (A) at the measured positions (m).

        The observer starts at rest at the feedback position with the disturbance estimate
        that explains ``current_a`` in steady state, the SMC's ``u(k-1)`` so that its output
        plus the compensation is ``current_a``. ``voltage_v`` (V) starts the tip-aided
        estimate's piezo model. Returns the nut estimate (m), shape (n,).
        """
        if self._tip_aided is not None:
            nut = self._tip_aided.reset(encoder_m, voltage_v, tip_m)
        elif self._interval is not None:
            nut = self._interval.reset(encoder_m)
        else:
            nut = encoder_m
        self._observer.reset(tip_m if self._tip_feedback else nut, current_a)
        self._smc.reset(current_a - self._observer.compensation())
        self._feedback_rate.reset()
        return nut

    def nut_position(
        self,
        encoder_m: np.ndarray,
        tip_m: np.ndarray,
        applied_current_a: np.ndarray,
        applied_voltage_v: np.ndarray,
    ) -> np.ndarray:
        """The nut position at this tick (m), shape (n,), within the encoder's count.

        Advances the observer's nominal model (4.2) with the current that acted over the
        last period (corrected in :meth:`command`); its one-step prediction is the
        ``interval`` estimate's model, the voltage that acted the ``tip_aided`` one's.
        """
        predicted = self._observer.advance(applied_current_a)
        if self._tip_aided is not None:
            return self._tip_aided.update(encoder_m, tip_m, applied_voltage_v)
        if self._interval is not None:
            return self._interval.update(encoder_m, predicted)
        return encoder_m

    def command(
        self,
        target_m: np.ndarray,
        target_rate_m_s: np.ndarray,
        nut_m: np.ndarray,
        tip_m: np.ndarray,
    ) -> np.ndarray:
        """Motor current (A), shape (n,), for the target and its rate (m, m/s).

        The observer SMC (4.6) corrects on the feedback, then the SMC (2.15) acts on
        ``e = target - y`` with ``de = target_rate - dy`` (2.16) plus the compensation (4.9).
        """
        feedback = tip_m if self._tip_feedback else nut_m
        feedback_rate = self._feedback_rate(feedback)
        self._observer.correct(feedback)
        return self._smc.step(
            target_m - feedback,
            target_rate_m_s - feedback_rate,
            offset=self._observer.compensation(),
        )

    def predict_nut(self, currents_a: list[np.ndarray]) -> np.ndarray:
        """The observer's nominal-model nut position (m) after ``currents_a`` act in turn,
        one per period, the disturbance held at its estimate (4.2); shape (n,)."""
        return self._observer.predict_position(currents_a)

    @property
    def disturbance_n(self) -> np.ndarray:
        """The observer's ``F_d_hat`` (N), shape (n,)."""
        return self._observer.estimate_n

    @property
    def saturation_count(self) -> np.ndarray:
        """Ticks the current was clipped at its limit, per limb (int)."""
        return self._smc.saturation_count


class MacroPidLoop:
    """Ball-screw loop of ``n`` limbs: the PID baseline (:mod:`~smc_stewart.core.pid`).

    Same calls as :class:`MacroSmcLoop`; the nut is the raw count and there is no observer.

    Parameters
    ----------
    cfg : LimbControlConfig
        ``pid_macro`` and ``current_limit_a``.
    n : int
    period_s : float
    tip_feedback : bool
        Feed back the tip sensor instead of the nut (single stage only).
    """

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float, tip_feedback: bool = False):
        ilim = cfg.current_limit_a
        self.n = n
        self._pid = DiscretePid(cfg.pid_macro, period_s, n, -ilim, ilim)
        self._tip_feedback = tip_feedback
        self._feedback_rate = BackwardDifference(period_s, n)

    def reset(
        self,
        current_a: np.ndarray,
        encoder_m: np.ndarray,
        tip_m: np.ndarray,
        voltage_v: np.ndarray,
    ) -> np.ndarray:
        """Restart bumpless: the integral term carries ``current_a`` (A). Returns the nut
        position, the encoder reading (m)."""
        self._pid.reset(current_a)
        self._feedback_rate.reset()
        return encoder_m

    def nut_position(
        self,
        encoder_m: np.ndarray,
        tip_m: np.ndarray,
        applied_current_a: np.ndarray,
        applied_voltage_v: np.ndarray,
    ) -> np.ndarray:
        """The encoder reading (m): the PID baseline uses the count as it is."""
        return encoder_m

    def command(
        self,
        target_m: np.ndarray,
        target_rate_m_s: np.ndarray,
        nut_m: np.ndarray,
        tip_m: np.ndarray,
    ) -> np.ndarray:
        """Motor current (A), shape (n,): PID on ``e = target - y``, ``de = target_rate - dy``."""
        feedback = tip_m if self._tip_feedback else nut_m
        feedback_rate = self._feedback_rate(feedback)
        return self._pid.step(target_m - feedback, target_rate_m_s - feedback_rate)

    @property
    def disturbance_n(self) -> np.ndarray:
        """No observer: zeros (N), shape (n,)."""
        return np.zeros(self.n)

    @property
    def saturation_count(self) -> np.ndarray:
        """Ticks the current was clipped at its limit, per limb (int)."""
        return self._pid.saturation_count
