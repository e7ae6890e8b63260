"""The ``limb_controller`` node: the dual-stage SMC with observers for one limb (param ``limb``).

Wraps one core controller (``smc_stewart.core.dual_stage.make_limb_controller``, the
thesis's scheme 5.4 with the SMC law 2.15/4.6 and the observers 4.2-4.9). Per sample of
``/limbs/state`` (stamp t_k) it takes the limb's reference for t_k from ``/limbs/reference``,
steps the law once and publishes ``/limb_<i>/command`` stamped t_k (motor current A, piezo
voltage V in ``effort``).

Lockstep: the command for t_k is computed only when both the state and the reference of
t_k are here, whichever arrives second. Real time: the newest reference is used, and a state
sample older than ``stale_sample_periods`` on arrival is dropped (its command would act on
the past); a second's worth of samples dropped in a row is logged as a warning, since the
limb then gets no command at all. A sample is never stepped twice.

Hold detection: the state message reports the outputs in force; when they differ from this
node's last command the limb was held (or the drive was waiting), so the law restarts
bumpless from the applied outputs instead of winding up. The restart and the step that
follows cost about twice a plain step; a sustained hold does not need them every sample. In
a hold the law restarts on the first sample and then once every ``HOLD_RESTART_SAMPLES``;
in between the node answers each sample with the outputs in force (a command equal to the
hold, so the bridge's watchdog sees the limb alive, and applying it is bumpless). It cannot
tell an applied echo from the hold, so it never steps the law on top of one: the next
restart starts from those outputs. After a re-enable the limb therefore keeps the hold
outputs for at most ``HOLD_RESTART_SAMPLES`` periods, then the restarted law takes over.
The start (no command yet) is a one-sample hold: the law restarts at the first sample and
runs from the second, as without echoes.
"""

from __future__ import annotations

import sys
import time
from collections import OrderedDict

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from smc_stewart.core.dual_stage import MODE_NAMES, make_limb_controller
from smc_stewart.core.loop_timing import SampleWindow
from smc_stewart.core.params import require_float, require_int, require_str
from smc_stewart.nodes import messages as m
from smc_stewart.nodes.common import declare_params, parse_node_args, poll_sim_clock, run_nodes
from smc_stewart.nodes.tick_executor import set_polled, take_pending

DEFAULT_FILES = ('system', 'platform', 'limb', 'controller')
REFERENCE_BUFFER = 64  # references kept by stamp (lockstep look-up)
# In a sustained hold the law restarts once per this many samples; the samples in between are
# answered with the outputs in force (module docstring).
HOLD_RESTART_SAMPLES = 10


def _validate(params: dict) -> None:
    from smc_stewart.core.design import check_stable

    require_int(params, 'limb', min_value=1, max_value=m.N_LIMBS)
    mode = require_str(params, 'mode', choices=MODE_NAMES)
    rate_hz = require_float(params, 'rate_hz', min_value=1.0, max_value=20000.0)
    require_float(params, 'diagnostics_period_s', min_value=0.01)
    require_float(params, 'reference_timeout_s', min_value=0.0)
    require_int(params, 'stale_sample_periods', min_value=1)
    # Refuse gains that are unstable at this rate (UnstableGains names the loop).
    del mode  # every mode shares the same designed loops
    check_stable(params, rate_hz)


class LimbControllerNode(Node):
    """One limb's controller; ``limb`` and ``mode`` are parameters."""

    def __init__(self, limb: int | None = None, **kwargs) -> None:
        name = f'limb_controller_{limb}' if limb is not None else 'limb_controller'
        super().__init__(name, **kwargs)
        extra = {'limb': limb} if limb is not None else None
        params = declare_params(self, DEFAULT_FILES, _validate, extra_defaults=extra)
        if limb is not None:
            params['limb'] = int(self.get_parameter('limb').value)
        self.limb = require_int(params, 'limb', min_value=1, max_value=m.N_LIMBS)
        self.index = self.limb - 1
        self.mode = require_str(params, 'mode', choices=MODE_NAMES)
        rate_hz = require_float(params, 'rate_hz')
        self._lockstep = bool(self.get_parameter('use_sim_time').value)
        self._law = make_limb_controller(params, n_limbs=1, period_s=1.0 / rate_hz, mode=self.mode)
        self._reference_timeout_s = require_float(params, 'reference_timeout_s')
        self._stale_sample_ns = int(
            require_int(params, 'stale_sample_periods', min_value=1) * 1e9 / rate_hz
        )
        self._stale_samples = 0
        self._stale_in_a_row = 0  # consecutive samples dropped as stale (the warning's count)
        self._stale_warn_every = max(1, int(rate_hz))  # a second of samples

        self._refs: OrderedDict[int, tuple[float, float]] = OrderedDict()
        self._latest_ref: tuple[float, float] | None = None
        self._latest_ref_mono = 0.0
        self._pending_state: tuple[int, float, float, float, float] | None = None
        self._last_stamp_ns: int | None = None
        self._last_command = (np.nan, np.nan)
        self._last_command_from_law = False  # False: the last command echoed the hold
        self._samples_not_applied = 0  # consecutive samples whose outputs were not the law's
        self._restarts = 0
        self._hold_echoes = 0
        self._steps = 0
        self._stale_reference = 0
        self._compute_s = SampleWindow(2048)

        qos = m.CONTROL_QOS
        self._cmd_pub = self.create_publisher(JointState, m.command_topic(self.limb), qos)
        self._cmd_layout = m.COMMAND_LAYOUTS[self.limb]
        self._diag_pub = self.create_publisher(DiagnosticArray, m.DIAGNOSTICS, 10)
        # Per-tick inputs as raw CDR, decoded without building rclpy message objects.
        logger = self.get_logger()
        self._read_reference = m.reference_reader(logger)
        self._read_state = m.state_reader(logger)
        # The reference of a sample normally arrives before the sample: it is polled when the
        # state comes (one wake-up per tick, not two), and waited on only while a state waits
        # for the reference of its stamp (lockstep).
        self._ref_sub = self.create_subscription(
            JointState, m.LIMBS_REFERENCE, self._on_reference, qos, raw=True
        )
        set_polled(self._ref_sub)
        self.create_subscription(JointState, m.LIMBS_STATE, self._on_state, qos, raw=True)
        # Lockstep: the node clock stamps only the diagnostics; /clock need not wake it.
        self._refresh_clock = poll_sim_clock(self)
        period = require_float(params, 'diagnostics_period_s')
        self.create_timer(
            period, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f'limb {self.limb}: mode {self.mode}, {rate_hz:g} Hz'
            f'{", lockstep" if self._lockstep else ""}'
        )

    # ---- inputs ---------------------------------------------------------------------------

    def _on_reference(self, data: bytes) -> None:
        decoded = self._read_reference(data)
        if decoded is None:
            return
        stamp_ns, pos, vel = decoded
        ref = (float(pos[self.index]), float(vel[self.index]))
        if not (np.isfinite(ref[0]) and np.isfinite(ref[1])):
            return
        self._refs[stamp_ns] = ref
        while len(self._refs) > REFERENCE_BUFFER:
            self._refs.popitem(last=False)
        self._latest_ref = ref
        self._latest_ref_mono = time.monotonic()
        pending = self._pending_state
        if pending is not None and pending[0] == stamp_ns:
            self._pending_state = None
            set_polled(self._ref_sub)
            self._compute(pending, ref)

    def _on_state(self, data: bytes) -> None:
        decoded = self._read_state(data)
        if decoded is None:
            return
        take_pending(self._ref_sub)  # the references that arrived since the last sample
        stamp_ns, macro, tip, effort = decoded
        if self._last_stamp_ns is not None and stamp_ns <= self._last_stamp_ns:
            return  # a sample that is not newer than the last one computed: never step twice
        if not self._lockstep:
            age_ns = self.get_clock().now().nanoseconds - stamp_ns
            if age_ns > self._stale_sample_ns:
                # Real time: a sample older than this is from a backlog (this process fell
                # behind); computing on it would only send a command for the past. Drop it
                # and answer the newest sample instead.
                self._stale_samples += 1
                self._stale_in_a_row += 1
                if self._stale_in_a_row % self._stale_warn_every == 0:
                    self._warn_stale(age_ns)  # a second of samples dropped: say so, once a second
                return
            self._stale_in_a_row = 0
        sample = (
            stamp_ns,
            float(macro[self.index]),
            float(tip[self.index]),
            float(effort[self.index, 0]),
            float(effort[self.index, 1]),
        )
        ref = self._refs.get(stamp_ns)
        if ref is None and not self._lockstep and self._latest_ref is not None:
            ref = self._latest_ref
            if time.monotonic() - self._latest_ref_mono > self._reference_timeout_s:
                self._stale_reference += 1
        if ref is None:
            self._pending_state = sample  # computed when the reference of this stamp arrives
            if self._lockstep:
                set_polled(self._ref_sub, False)  # so wait for it (real time: the next sample)
            return
        self._compute(sample, ref)

    def _warn_stale(self, age_ns: int) -> None:
        """Say why no command comes while every sample arrives too old (sustained overload)."""
        self.get_logger().warning(
            f'limb {self.limb}: {self._stale_in_a_row} state samples in a row arrived older '
            f'than stale_sample_periods ({self._stale_sample_ns / 1e6:g} ms; this one '
            f'{age_ns / 1e6:.2f} ms) and were dropped: this process cannot keep up with the '
            'loop rate, and the bridge holds the limbs while no command comes'
        )

    # ---- the law --------------------------------------------------------------------------

    def _compute(self, sample, ref) -> None:
        stamp_ns, macro, tip, applied_current, applied_voltage = sample
        start = time.perf_counter()
        applied = (applied_current, applied_voltage)
        if applied == self._last_command and self._last_command_from_law:
            self._samples_not_applied = 0
        else:
            # Not the law's outputs (hold, waiting, first tick, or an echo of the hold).
            self._samples_not_applied += 1
            if (self._samples_not_applied - 1) % HOLD_RESTART_SAMPLES:
                self._send(stamp_ns, applied, from_law=False)
                self._hold_echoes += 1
                return
            # Restart from what acts on the limb.
            self._law.reset(
                current_a=applied_current,
                voltage_v=applied_voltage,
                macro_position_m=macro,
                tip_position_m=tip,
            )
            self._restarts += 1
        current, voltage = self._law.step(
            np.array([ref[0]]), np.array([ref[1]]), np.array([macro]), np.array([tip])
        )
        self._steps += 1
        self._send(stamp_ns, (float(current[0]), float(voltage[0])), from_law=True)
        self._compute_s.add(time.perf_counter() - start)

    def _send(self, stamp_ns: int, outputs: tuple[float, float], from_law: bool) -> None:
        """Publish the command (current A, voltage V) answering the sample of ``stamp_ns``."""
        self._cmd_pub.publish(self._cmd_layout.encode(stamp_ns, effort=outputs))
        self._last_command = outputs
        self._last_command_from_law = from_law
        self._last_stamp_ns = stamp_ns

    # ---- diagnostics ---------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        values = {
            'limb': self.limb,
            'mode': self.mode,
            'steps': self._steps,
            'restarts_after_hold': self._restarts,
            'hold_samples_echoed': self._hold_echoes,
            'stale_reference_ticks': self._stale_reference,
            'stale_samples_dropped': self._stale_samples,
            'inputs_deserialised_by_rclpy': (
                self._read_state.deserialised + self._read_reference.deserialised
            ),
            'inputs_refused': self._read_state.refused + self._read_reference.refused,
            'compute_p50_us': self._compute_s.percentile(50) * 1e6,
            'compute_p99_us': self._compute_s.percentile(99) * 1e6,
        }
        for key, value in self._law.diagnostics().items():
            values[key] = value
        level = DiagnosticStatus.OK
        message = 'running'
        if self._steps == 0:
            level, message = DiagnosticStatus.WARN, 'no state/reference received yet'
        elif self._stale_reference:
            level, message = DiagnosticStatus.WARN, 'reference stream late'
        array = DiagnosticArray()
        self._refresh_clock()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [m.diagnostic_status(f'limb_controller_{self.limb}', level, message, values)]
        self._diag_pub.publish(array)


def main(argv=None) -> int:
    args = parse_node_args(
        'limb_controller',
        'Dual-stage SMC with disturbance observers for one limb: subscribes /limbs/reference '
        'and /limbs/state, publishes /limb_<i>/command. Parameters: limb (1..6), mode '
        '(dual_stage | single_stage | pid | ...), config/controller.yaml and limb.yaml.',
        argv,
    )
    return run_nodes([LimbControllerNode], args)


if __name__ == '__main__':
    sys.exit(main())
