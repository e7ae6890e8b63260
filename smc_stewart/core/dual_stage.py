"""Limb controllers: the dual-stage scheme (thesis Sec. 5.4), single-stage and PID baselines.

Each limb is a dual-stage actuator: the ball-screw nut (macro stage, (5.3),
:mod:`~smc_stewart.core.macro_stage`) carries the piezo stack (micro stage, (5.5),
:mod:`~smc_stewart.core.micro_stage`). One class per mode of :data:`MODES` composes the
two stages' loops; :func:`make_limb_controller` builds one from parameters:

- ``smc_dob_dual`` (alias ``dual_stage``), :class:`DualStageSmc`: both stages SMC (2.15)/(4.6)
  plus SMC disturbance observer (4.2)-(4.9), the nut between encoder counts
  (``control.macro.encoder_estimate``) and the piezo feed-forward;
- ``smc_dob_single`` (``single_stage``), :class:`SingleStageSmc`: the ball-screw alone
  (Fig. 5.4), SMC plus observer, the piezo held at a fixed voltage;
- ``pid_dual`` (``pid``), :class:`DualStagePid` and ``pid_single``, :class:`SingleStagePid`:
  PID in place of SMC plus observer.

Dual stage (Fig. 5.8): each stage has its own loop. The macro loop tracks ``r - c``
(``c`` the piezo centre, :class:`PiezoCentre`); its tracking error is the piezo's
reference, so the piezo compensates what the macro leaves. With ``e_1 = r - c - q_1`` and
``z_ref = r - q_1`` the piezo error is ``z_ref - z = r - q_2``: it is measured by the tip
sensor alone, the encoder's quantisation cancels.

Piezo stroke: the piezo voltage saturates at the amplifier limits with anti-windup; the
macro loop aims at ``r - c`` with integral action, so in steady state it absorbs the whole
move and the piezo returns to its centre: a long move never leaves the piezo pinned.

Every mode, every tick (:meth:`LimbController.step`): the nut position, the piezo extension
``z = tip - nut``, the force observer (4.14)-(4.16) on ``z`` (diagnostics only), the motor
current for the mode's macro target, the piezo voltage. Commands are assumed to reach the
plant ``control.transport_delay_samples`` ticks after they are computed (1 in the ROS graph:
published at tick k, applied at tick k+1); the observers are fed the input that actually
acted over the last period (:class:`~smc_stewart.core.loop_signals.CommandDelay`).

:class:`PiezoController` is the piezo-only SMC + observer of the thesis's Chapter 4
experiments.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from smc_stewart.core.force_observer import ForceObserver
from smc_stewart.core.limb_config import (
    FEEDFORWARD_SOURCES,
    LimbControlConfig,
    ObserverGains,
    hysteresis_branch_gain,
)
from smc_stewart.core.loop_signals import CommandDelay
from smc_stewart.core.macro_stage import MacroPidLoop, MacroSmcLoop
from smc_stewart.core.micro_stage import (
    HeldPiezo,
    MicroPidLoop,
    MicroSmcLoop,
    ReferenceFeedforward,
    make_piezo_feedforward,
)
from smc_stewart.core.params import ConfigError, require_float
from smc_stewart.core.trajectory import QuinticProfile

if TYPE_CHECKING:
    from smc_stewart.core.compiled.limb_law import CompiledLimbController

__all__ = [
    'FEEDFORWARD_SOURCES',
    'MODES',
    'MODE_ALIASES',
    'MODE_NAMES',
    'DualStagePid',
    'DualStageSmc',
    'LimbControlConfig',
    'LimbController',
    'ObserverGains',
    'PiezoCentre',
    'PiezoController',
    'SingleStagePid',
    'SingleStageSmc',
    'hysteresis_branch_gain',
    'make_limb_controller',
    'mode_help',
]

MODES = ('smc_dob_dual', 'smc_dob_single', 'pid_dual', 'pid_single')
MODE_ALIASES = {'dual_stage': 'smc_dob_dual', 'single_stage': 'smc_dob_single', 'pid': 'pid_dual'}
# Every name make_limb_controller accepts: the aliases and the modes.
MODE_NAMES = (*MODE_ALIASES, *MODES)


def mode_help() -> str:
    """Help text of a ``--mode`` option: every mode, each alias shown with what it stands for.

    ``'limb controller mode: dual_stage (= smc_dob_dual), ..., pid_single'``, so the help
    says that two names are one mode.
    """
    aliases = {mode: [a for a, m in MODE_ALIASES.items() if m == mode] for mode in MODES}
    names = [
        ', '.join(f'{alias} (= {mode})' for alias in aliases[mode]) if aliases[mode] else mode
        for mode in MODES
    ]
    return 'limb controller mode: ' + ', '.join(names)


class LimbController:
    """The frame every mode shares, for ``n`` limbs (see the module docstring).

    A mode class sets ``_macro`` (:mod:`~smc_stewart.core.macro_stage`) and ``_micro``
    (:mod:`~smc_stewart.core.micro_stage`) and defines :meth:`_macro_target`,
    :meth:`_micro_command` and :meth:`_reset_micro`.

    Parameters
    ----------
    cfg : LimbControlConfig
    n : int
    period_s : float
    rest_voltage_v : float
        The piezo voltage (V) :meth:`reset` assumes when none is given.

    Attributes
    ----------
    mode : str
        The mode, one of :data:`MODES`.
    dual, uses_smc : bool
        Whether the piezo has a loop, and whether the loops are SMC plus observer.
    ticks : int
        Ticks since the last :meth:`reset`.
    """

    mode: str
    dual: bool
    uses_smc: bool

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float, rest_voltage_v: float):
        self.cfg = cfg
        self.n = n
        self.period_s = period_s
        self._rest_voltage_v = rest_voltage_v
        delay = cfg.transport_delay_samples
        self._currents = CommandDelay(delay, n)
        self._voltages = CommandDelay(delay, n)
        self._force_obs = ForceObserver(cfg.piezo, cfg.force_observer, period_s, n)
        piezo = cfg.piezo
        # Unloaded extension at voltage_max_v (m), the scale of the diagnostics' piezo_usage.
        self._stroke_m = piezo.transducer_n_per_v * cfg.voltage_max_v / piezo.stiffness_n_per_m
        self._macro: MacroSmcLoop | MacroPidLoop
        self._micro: MicroSmcLoop | MicroPidLoop | HeldPiezo

    def reset(
        self,
        current_a: np.ndarray | float = 0.0,
        voltage_v: np.ndarray | float | None = None,
        macro_position_m: np.ndarray | float = 0.0,
        tip_position_m: np.ndarray | float | None = None,
    ) -> None:
        """Forget all history (loops, observers, delay lines), restarting bumpless.

        The incremental laws restart from the outputs that act on the limb now
        (``current_a`` A, ``voltage_v`` V: ``u(k-1)`` of (2.15)/(4.6)), and the observers at
        the measured positions (m) with a disturbance estimate matching those outputs in
        steady state, so a restart after a safe hold continues from where the limb stands
        without a jump. Defaults: at rest at zero, the piezo at 0 V (single stage: its fixed
        voltage); without a tip measurement the piezo extension is taken as zero.
        """
        n = self.n
        if voltage_v is None:
            voltage_v = self._rest_voltage_v
        i0 = np.broadcast_to(np.asarray(current_a, float), (n,)).copy()
        v0 = np.broadcast_to(np.asarray(voltage_v, float), (n,)).copy()
        encoder = np.broadcast_to(np.asarray(macro_position_m, float), (n,))
        tip = (
            encoder
            if tip_position_m is None
            else np.broadcast_to(np.asarray(tip_position_m, float), (n,))
        )
        nut = self._macro.reset(i0, encoder, tip, v0)
        self._reset_micro(v0, tip - nut)
        self._force_obs.reset()
        self._currents.reset(i0)
        self._voltages.reset(v0)
        self._last_z = np.zeros(n)
        self.ticks = 0

    def step(
        self,
        reference_m: np.ndarray,
        reference_velocity_m_s: np.ndarray,
        macro_position_m: np.ndarray,
        tip_position_m: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One control tick.

        Parameters
        ----------
        reference_m, reference_velocity_m_s : ndarray, shape (n,)
            Limb (tip) reference (m) and its rate (m/s).
        macro_position_m, tip_position_m : ndarray, shape (n,)
            Encoder and tip-sensor measurements at this tick (m).

        Returns
        -------
        current_a, voltage_v : ndarray, shape (n,)
            Commands (within the current limit and the amplifier range).
        """
        r = np.asarray(reference_m, dtype=float)
        rd = np.asarray(reference_velocity_m_s, dtype=float)
        encoder = np.asarray(macro_position_m, dtype=float)
        tip = np.asarray(tip_position_m, dtype=float)
        applied_i = self._currents.applied_last()
        applied_v = self._voltages.applied_last()
        nut = self._macro.nut_position(encoder, tip, applied_i, applied_v)
        extension = tip - nut
        self._last_z = extension
        self._force_obs.update(extension, applied_v)
        target, target_rate = self._macro_target(r, rd)
        current = self._macro.command(target, target_rate, nut, tip)
        voltage = self._micro_command(r, rd, nut, tip, extension, applied_v, current)
        self._currents.push(current)
        self._voltages.push(voltage)
        self.ticks += 1
        return current, voltage

    def diagnostics(self) -> dict[str, Any]:
        """Plain-python snapshot: observer estimates, force estimate, saturations, piezo use."""
        return {
            'mode': self.mode,
            'ticks': int(self.ticks),
            'force_estimate_n': self._force_obs.estimate_n.tolist(),
            'macro_saturation_count': self._macro.saturation_count.tolist(),
            'micro_saturation_count': self._micro.saturation_count.tolist(),
            'piezo_usage': (self._last_z / self._stroke_m).tolist(),
            'macro_disturbance_n': self._macro.disturbance_n.tolist(),
            'micro_disturbance_n': self._micro.disturbance_n.tolist(),
        }

    def _macro_target(
        self, reference_m: np.ndarray, reference_rate_m_s: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """What the macro stage tracks this tick (m) and its rate (m/s), shape (n,)."""
        raise NotImplementedError

    def _micro_command(
        self,
        reference_m: np.ndarray,
        reference_rate_m_s: np.ndarray,
        nut_m: np.ndarray,
        tip_m: np.ndarray,
        extension_m: np.ndarray,
        applied_voltage_v: np.ndarray,
        current_a: np.ndarray,
    ) -> np.ndarray:
        """The piezo voltage of this tick (V), shape (n,), after the motor current (A)."""
        raise NotImplementedError

    def _reset_micro(self, voltage_v: np.ndarray, extension_m: np.ndarray) -> None:
        """Restart the piezo side from the voltage acting now (V) at the extension (m)."""
        raise NotImplementedError


class _SingleStage(LimbController):
    """The ball-screw alone tracks the limb reference (Fig. 5.4); the piezo is held at
    ``control.single_stage.voltage_v``. The macro loop feeds back the nut, or the tip sensor
    with ``control.single_stage.feedback: tip``."""

    dual = False

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float):
        super().__init__(cfg, n, period_s, rest_voltage_v=cfg.single_stage_voltage_v)
        self._micro = HeldPiezo(cfg.single_stage_voltage_v, n)
        self._tip_feedback = cfg.single_stage_feedback == 'tip'

    def _macro_target(self, reference_m, reference_rate_m_s):
        return reference_m, reference_rate_m_s

    def _micro_command(self, reference_m, reference_rate_m_s, nut_m, tip_m, *_):
        return self._micro.command()

    def _reset_micro(self, voltage_v, extension_m):
        pass


class SingleStagePid(_SingleStage):
    """``pid_single``: the single-stage scheme with the PID baseline on the ball-screw."""

    mode = 'pid_single'
    uses_smc = False

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float):
        super().__init__(cfg, n, period_s)
        self._macro = MacroPidLoop(cfg, n, period_s, tip_feedback=self._tip_feedback)
        self.reset()


class SingleStageSmc(_SingleStage):
    """``smc_dob_single``: the single-stage scheme with SMC plus observer on the ball-screw.

    Between encoder counts the nut is the observer's prediction kept within the count
    (``interval``; the tip-aided estimate needs the piezo loop), unless ``raw`` is set.
    """

    mode = 'smc_dob_single'
    uses_smc = True

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float):
        super().__init__(cfg, n, period_s)
        nut_estimate = 'raw' if cfg.encoder_estimate == 'raw' else 'interval'
        self._macro = MacroSmcLoop(cfg, n, period_s, nut_estimate, self._tip_feedback)
        self.reset()


class PiezoCentre:
    """The piezo extension ``c`` (m) the dual-stage scheme holds at rest, ``centre_m``.

    The macro target is ``r - c``. After a (re)start ``c`` moves from the extension the
    piezo has to ``centre_m`` along a quintic
    (:class:`~smc_stewart.core.trajectory.QuinticProfile`) over ``recentre_s`` (rounded to
    ticks; 0: a step), the macro target with it. As a step, the nut would run at its current
    limit and the piezo, which takes the macro error, would have to follow a fast nut through
    the loop's delay; along the quintic the nut moves smoothly and the tip stays on its
    reference.
    """

    def __init__(self, centre_m: float, recentre_s: float, period_s: float):
        self.ticks = int(round(recentre_s / period_s))  # length of the move
        self._duration_s = self.ticks * period_s
        self._profile = QuinticProfile()
        self._centre_0d = np.array(centre_m)  # faster with (n,) arrays than a Python float
        self.reset(self._centre_0d)

    def reset(self, extension_m: np.ndarray) -> None:
        """Start the move at the extension the piezo has now (m)."""
        self._start = extension_m
        self._span = self._centre_0d - extension_m

    def macro_target(
        self, reference_m: np.ndarray, reference_rate_m_s: np.ndarray, tick: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """``r - c`` (m) and its rate (m/s) at ``tick`` after the (re)start, shape (n,)."""
        if tick >= self.ticks:
            return reference_m - self._centre_0d, reference_rate_m_s
        s, ds, _ = self._profile.evaluate(tick / self.ticks)
        centre = self._start + s * self._span
        centre_rate = (ds / self._duration_s) * self._span
        return reference_m - centre, reference_rate_m_s - centre_rate


class _DualStage(LimbController):
    """The dual-stage scheme (Sec. 5.4, Fig. 5.8): the macro loop on the nut tracks ``r - c``
    (:class:`PiezoCentre`), the piezo loop the tip error ``r - q_2``."""

    dual = True

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float):
        super().__init__(cfg, n, period_s, rest_voltage_v=0.0)
        self._centre = PiezoCentre(cfg.centre_m, cfg.recentre_s, period_s)

    def _macro_target(self, reference_m, reference_rate_m_s):
        return self._centre.macro_target(reference_m, reference_rate_m_s, self.ticks)

    def _reset_micro(self, voltage_v, extension_m):
        self._centre.reset(extension_m)


class DualStagePid(_DualStage):
    """``pid_dual``: the dual-stage scheme with the PID baseline in both loops."""

    mode = 'pid_dual'
    uses_smc = False

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float):
        super().__init__(cfg, n, period_s)
        self._macro = MacroPidLoop(cfg, n, period_s)
        self._micro = MicroPidLoop(cfg, n, period_s)
        self.reset()

    def _micro_command(self, reference_m, reference_rate_m_s, nut_m, tip_m, *_):
        return self._micro.command(reference_m, reference_rate_m_s, tip_m)

    def _reset_micro(self, voltage_v, extension_m):
        super()._reset_micro(voltage_v, extension_m)
        self._micro.reset(voltage_v)


class DualStageSmc(_DualStage):
    """``smc_dob_dual``: the dual-stage scheme with SMC plus observer in both loops.

    The nut between encoder counts is ``control.macro.encoder_estimate`` (``tip_aided``,
    ``interval`` or ``raw``). The piezo voltage adds the feed-forward of
    ``control.micro.feedforward_source``
    (:func:`~smc_stewart.core.micro_stage.make_piezo_feedforward`): the nominal inverse of
    (5.5) for the macro error ``r - q_1`` when the voltage acts; the SMC and the micro
    observer correct the rest.
    """

    mode = 'smc_dob_dual'
    uses_smc = True

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float):
        super().__init__(cfg, n, period_s)
        self._macro = MacroSmcLoop(cfg, n, period_s, cfg.encoder_estimate)
        self._micro = MicroSmcLoop(cfg, n, period_s)
        self._feedforward = make_piezo_feedforward(
            cfg, n, period_s, self._macro.predict_nut, self._currents
        )
        self.reset()

    def _micro_command(
        self, reference_m, reference_rate_m_s, nut_m, tip_m, extension_m, applied_v, current_a
    ):
        feedforward = None
        if self._feedforward is not None:
            feedforward = self._feedforward(reference_m, reference_rate_m_s, nut_m, current_a)
        return self._micro.command(
            reference_m, reference_rate_m_s, tip_m, extension_m, applied_v, feedforward
        )

    def _reset_micro(self, voltage_v, extension_m):
        super()._reset_micro(voltage_v, extension_m)
        feedforward = None
        if self._feedforward is not None:
            feedforward = self._feedforward.reset(extension_m)
        self._micro.reset(extension_m, voltage_v, feedforward)


# The class of each mode, for make_limb_controller.
_MODE_CLASSES: dict[str, type[LimbController]] = {
    cls.mode: cls for cls in (DualStageSmc, SingleStageSmc, DualStagePid, SingleStagePid)
}


class PiezoController:
    """Piezo-only SMC + disturbance observer (thesis Sec. 4.3, Fig. 4.10), ``n`` channels.

    The reference is the piezo extension ``z_ref`` (m, 0 at 0 V), the output
    ``z = tip - macro``; the motor current stays 0. With ``control.micro.feedforward`` the
    voltage adds the nominal inverse of the reference when the command acts
    (:class:`~smc_stewart.core.micro_stage.ReferenceFeedforward`). Same ``step`` signature as
    :class:`LimbController`.

    Parameters
    ----------
    cfg : LimbControlConfig
    n : int
    period_s : float
    use_observer : bool
        Compensate with the disturbance observer (4.9); without it the SMC acts alone.
    """

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float, use_observer: bool = True):
        self.cfg = cfg
        self.n = n
        self.period_s = period_s
        self.use_observer = use_observer
        self._loop = MicroSmcLoop(cfg, n, period_s, compensate=use_observer)
        self._feedforward = ReferenceFeedforward(cfg, period_s) if cfg.micro_feedforward else None
        self._force_obs = ForceObserver(cfg.piezo, cfg.force_observer, period_s, n)
        self._voltages = CommandDelay(cfg.transport_delay_samples, n)
        self.reset()

    def reset(self) -> None:
        """Forget all history: at rest, 0 V."""
        self._loop.reset()
        self._force_obs.reset()
        self._voltages.reset(0.0)

    def step(
        self,
        reference_m: np.ndarray,
        reference_velocity_m_s: np.ndarray,
        macro_position_m: np.ndarray,
        tip_position_m: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Returns ``(zeros, voltage_v)``; see :meth:`LimbController.step`."""
        z = np.asarray(tip_position_m, float) - np.asarray(macro_position_m, float)
        applied = self._voltages.applied_last()
        self._force_obs.update(z, applied)
        r = np.asarray(reference_m, float)
        rd = np.asarray(reference_velocity_m_s, float)
        feedforward = None if self._feedforward is None else self._feedforward(r, rd)
        voltage = self._loop.command(r, rd, z, z, applied, feedforward)
        self._voltages.push(voltage)
        return np.zeros(self.n), voltage

    def diagnostics(self) -> dict[str, Any]:
        """Plain-python snapshot: observer and force estimates (N), saturations."""
        return {
            'mode': 'smc_dob_piezo',
            'micro_disturbance_n': self._loop.disturbance_n.tolist(),
            'force_estimate_n': self._force_obs.estimate_n.tolist(),
            'micro_saturation_count': self._loop.saturation_count.tolist(),
        }


def make_limb_controller(
    params: Mapping[str, Any],
    n_limbs: int = 6,
    period_s: float | None = None,
    mode: str = 'smc_dob_dual',
) -> LimbController | CompiledLimbController:
    """Build a limb controller from flattened parameters.

    Parameters
    ----------
    params : mapping
        ``config/limb.yaml`` (+ ``system.yaml``) flattened. ``core.implementation``
        (:func:`~smc_stewart.core.compiled.implementation`) picks the implementation:
        ``compiled`` (``config/system.yaml``) gives a
        :class:`~smc_stewart.core.compiled.limb_law.CompiledLimbController` (numba, imported
        only then), ``reference`` or no such key this module's class of the mode; both have
        the same API and results.
    n_limbs : int
    period_s : float, optional
        Defaults to ``1 / rate_hz`` (s).
    mode : str
        One of :data:`MODES` or an alias in :data:`MODE_ALIASES`.
    """
    from smc_stewart.core.compiled import implementation

    resolved = MODE_ALIASES.get(mode, mode)
    if resolved not in MODES:
        raise ConfigError(
            f'limb controller mode {mode!r}: must be one of {list(MODES) + list(MODE_ALIASES)}'
        )
    if period_s is None:
        period_s = 1.0 / require_float(params, 'rate_hz', min_value=0.0, min_inclusive=False)
    cfg = LimbControlConfig.from_params(params)
    if implementation(params) == 'compiled':
        from smc_stewart.core.compiled.limb_law import CompiledLimbController

        return CompiledLimbController(cfg, n_limbs, period_s, resolved)
    return _MODE_CLASSES[resolved](cfg, n_limbs, period_s)
