"""One limb controller's per-sample policy: which sample to answer, with which reference, and
when the law restarts. The ``limb_controller`` node only decodes, calls this, and encodes.

Per sample of the limb's state (stamp ``t_k``: encoder and tip sensor, and the outputs the
bridge reports in force for the coming period) :meth:`LimbLoop.on_sample` returns the command
for ``t_k`` (motor current A, piezo voltage V) or None:

- Reference matching. Lockstep: the command for ``t_k`` is computed only when both the state
  and the reference of ``t_k`` are here, whichever arrives second (a sample waiting for its
  reference is answered by :meth:`LimbLoop.on_reference`). Real time: the newest reference
  is used; one older than ``reference_timeout_s`` when a sample comes is counted as late.
- Stale samples (real time only). A sample older than ``stale_sample_periods`` on arrival
  is from a backlog: a command computed on it would act on the past. It is dropped and the
  newest sample answered instead; a second's worth of samples dropped in a row is reported
  (:attr:`LimbLoop.stale_warning`), since the limb then gets no command at all.
- A sample is never stepped twice (stamps must increase).
- Hold detection and bumpless restart. The state reports the outputs in force; when they
  differ from this loop's last command the limb was held (or the drive was waiting), so the
  law restarts from the applied outputs instead of winding up (thesis (2.15): ``u(k-1)`` is
  what acts). The restart and the step that follows cost about twice a plain step and a
  sustained hold does not need them every sample: in a hold the law restarts on the first
  sample and then once every ``hold_restart_samples``; in between each sample is answered
  with the outputs in force (an echo: the bridge's watchdog sees the limb alive, applying it
  is bumpless). An echo cannot be told from the hold, so the law is never stepped on top of
  one: the next restart starts from those outputs. After a re-enable the limb keeps the hold
  outputs for at most ``hold_restart_samples`` periods, then the restarted law takes over.
  The start (no command yet) is a one-sample hold: the law restarts at the first sample and
  runs from the second.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

from smc_stewart.core.params import require_float, require_int
from smc_stewart.interfaces import NS_PER_S

__all__ = ['Command', 'LimbLoop', 'LimbLoopSettings']

REFERENCE_BUFFER = 64  # references kept by stamp (lockstep look-up)
# In a sustained hold the law restarts once per this many samples (module docstring).
HOLD_RESTART_SAMPLES = 10


class Command(NamedTuple):
    """The answer to the sample of ``stamp_ns``: motor current (A) and piezo voltage (V)."""

    stamp_ns: int
    current_a: float
    voltage_v: float
    from_law: bool  # False: an echo of the outputs in force (hold)


@dataclass(frozen=True)
class LimbLoopSettings:
    """The loop's timing parameters (``config/controller.yaml``, ``rate_hz``)."""

    rate_hz: float
    stale_sample_periods: int
    reference_timeout_s: float
    hold_restart_samples: int = HOLD_RESTART_SAMPLES

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> LimbLoopSettings:
        return cls(
            rate_hz=require_float(params, 'rate_hz', min_value=1.0, max_value=20000.0),
            stale_sample_periods=require_int(params, 'stale_sample_periods', min_value=1),
            reference_timeout_s=require_float(params, 'reference_timeout_s', min_value=0.0),
        )

    @property
    def stale_sample_ns(self) -> int:
        return int(self.stale_sample_periods * NS_PER_S / self.rate_hz)


class LimbLoop:
    """The policy of the module docstring around one limb's control law.

    Parameters
    ----------
    law
        A limb controller for one limb (``make_limb_controller(..., n_limbs=1)``): ``reset``
        and either ``step_one(r, rdot, macro, tip) -> (current, voltage)`` or ``step`` on
        (1,) arrays.
    settings : LimbLoopSettings
    lockstep : bool
        Simulated time: never drop a sample, wait for the reference of its stamp.
    """

    def __init__(self, law, settings: LimbLoopSettings, lockstep: bool) -> None:
        self.law = law
        self.settings = settings
        self.lockstep = lockstep
        self._stale_ns = settings.stale_sample_ns
        self._reference_timeout_ns = int(settings.reference_timeout_s * NS_PER_S)
        self._restart_every = settings.hold_restart_samples
        self._warn_every = max(1, int(settings.rate_hz))  # a second of samples
        step_one = getattr(law, 'step_one', None)
        self._step = step_one if step_one is not None else self._step_arrays
        self._refs: OrderedDict[int, tuple[float, float]] = OrderedDict()
        self._latest_ref: tuple[float, float] | None = None
        self._latest_ref_ns = 0
        self._pending: tuple[int, float, float, float, float] | None = None
        self._last_stamp_ns: int | None = None
        self._last_command = (math.nan, math.nan)
        self._last_from_law = False  # False: the last command echoed the hold
        self._not_applied = 0  # consecutive samples whose outputs were not the law's
        self.steps = 0
        self.restarts = 0
        self.hold_echoes = 0
        self.stale_samples = 0
        self.stale_in_a_row = 0
        self.stale_reference = 0
        self.last_stale_age_ns = 0
        self._last_dropped_stale = False
        self._error_sq_sum = 0.0  # tracking error r - tip of the samples answered by the law
        self._error_max = 0.0
        self._error_count = 0

    def _step_arrays(self, r: float, rd: float, macro: float, tip: float) -> tuple[float, float]:
        import numpy as np

        current, voltage = self.law.step(
            np.array([r]), np.array([rd]), np.array([macro]), np.array([tip])
        )
        return float(current[0]), float(voltage[0])

    def tracking_error(self) -> tuple[float, float, int]:
        """RMS and largest tracking error ``r - tip`` (m, by the tip sensor) of the samples the
        law answered since the last call, and their number; the window starts over."""
        n = self._error_count
        rms = math.sqrt(self._error_sq_sum / n) if n else math.nan
        largest = self._error_max if n else math.nan
        self._error_sq_sum, self._error_max, self._error_count = 0.0, 0.0, 0
        return rms, largest, n

    @property
    def waiting_for_reference(self) -> bool:
        """A lockstep sample waits for the reference of its stamp (the node should wake on
        references now)."""
        return self._pending is not None

    @property
    def stale_warning(self) -> str:
        """Non-empty when the last sample completed a second's worth of samples dropped in a
        row as stale: why no command comes (the process cannot keep up with the rate)."""
        if not self._last_dropped_stale or self.stale_in_a_row % self._warn_every:
            return ''
        return (
            f'{self.stale_in_a_row} state samples in a row arrived older than '
            f'stale_sample_periods ({self._stale_ns / 1e6:g} ms; this one '
            f'{self.last_stale_age_ns / 1e6:.2f} ms) and were dropped: this process cannot keep '
            'up with the loop rate, and the bridge holds the limbs while no command comes'
        )

    def on_reference(self, stamp_ns: int, position_m: float, velocity_m_s: float, now_ns: int):
        """Take the limb's reference for ``stamp_ns``; the command of a sample that waited
        for it (lockstep), else None. Non-finite references are ignored."""
        if not (math.isfinite(position_m) and math.isfinite(velocity_m_s)):
            return None
        ref = (position_m, velocity_m_s)
        refs = self._refs
        refs[stamp_ns] = ref
        if len(refs) > REFERENCE_BUFFER:
            refs.popitem(last=False)
        self._latest_ref = ref
        self._latest_ref_ns = now_ns
        pending = self._pending
        if pending is not None and pending[0] == stamp_ns:
            self._pending = None
            return self._compute(pending, ref)
        return None

    def on_sample(
        self,
        stamp_ns: int,
        macro_m: float,
        tip_m: float,
        applied_current_a: float,
        applied_voltage_v: float,
        now_ns: int,
    ) -> Command | None:
        """The command answering this sample, or None (not newer, stale, or waiting for its
        reference). ``now_ns`` is the graph clock (sample age in real time)."""
        self._last_dropped_stale = False
        if self._last_stamp_ns is not None and stamp_ns <= self._last_stamp_ns:
            return None
        if not self.lockstep:
            age_ns = now_ns - stamp_ns
            if age_ns > self._stale_ns:
                self.stale_samples += 1
                self.stale_in_a_row += 1
                self.last_stale_age_ns = age_ns
                self._last_dropped_stale = True
                return None
            self.stale_in_a_row = 0
        sample = (stamp_ns, macro_m, tip_m, applied_current_a, applied_voltage_v)
        ref = self._refs.get(stamp_ns)
        if ref is None and not self.lockstep and self._latest_ref is not None:
            ref = self._latest_ref
            if now_ns - self._latest_ref_ns > self._reference_timeout_ns:
                self.stale_reference += 1
        if ref is None:
            self._pending = sample  # computed when the reference of this stamp arrives
            return None
        return self._compute(sample, ref)

    def _compute(self, sample, ref) -> Command:
        stamp_ns, macro, tip, applied_current, applied_voltage = sample
        applied = (applied_current, applied_voltage)
        if applied == self._last_command and self._last_from_law:
            self._not_applied = 0
        else:
            # Not the law's outputs (hold, waiting, first tick, or an echo of the hold).
            self._not_applied += 1
            if (self._not_applied - 1) % self._restart_every:
                self.hold_echoes += 1
                return self._answer(stamp_ns, applied, from_law=False)
            self.law.reset(
                current_a=applied_current,
                voltage_v=applied_voltage,
                macro_position_m=macro,
                tip_position_m=tip,
            )
            self.restarts += 1
        outputs = self._step(ref[0], ref[1], macro, tip)
        self.steps += 1
        error = ref[0] - tip
        self._error_sq_sum += error * error
        self._error_count += 1
        if abs(error) > self._error_max:
            self._error_max = abs(error)
        return self._answer(stamp_ns, outputs, from_law=True)

    def _answer(self, stamp_ns: int, outputs: tuple[float, float], from_law: bool) -> Command:
        self._last_command = outputs
        self._last_from_law = from_law
        self._last_stamp_ns = stamp_ns
        return Command(stamp_ns, outputs[0], outputs[1], from_law)
