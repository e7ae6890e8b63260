"""The ``limb_controller`` node: the dual-stage SMC with observers for one limb (param ``limb``).

Wraps one core controller (``smc_stewart.core.dual_stage.make_limb_controller``, the
thesis's scheme 5.4 with the SMC law 2.15/4.6 and the observers 4.2-4.9) in its per-sample
policy (:class:`smc_stewart.core.limb_loop.LimbLoop`: reference matching, stale samples, hold
detection and bumpless restart). Per sample of ``/limbs/state`` (stamp t_k) it hands the
limb's reference and sample to the loop and publishes what it answers on
``/limb_<i>/command``, stamped t_k (motor current A, piezo voltage V in ``effort``).

``/limbs/reference`` normally arrives before the sample it belongs to: it is polled when the
state comes (one wake-up per tick, not two), and waited on only while a lockstep sample waits
for the reference of its stamp.
"""

from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState

from smc_stewart.core.dual_stage import MODE_NAMES, make_limb_controller
from smc_stewart.core.limb_loop import HOLD_RESTART_SAMPLES, LimbLoop, LimbLoopSettings
from smc_stewart.core.loop_timing import SampleWindow
from smc_stewart.core.node_params import validate_limb_controller
from smc_stewart.core.parameter_check import NODE_DEFAULT_FILES
from smc_stewart.core.params import require_float, require_int, require_str
from smc_stewart.nodes import messages as m
from smc_stewart.nodes.common import (
    GraphNode,
    declare_params,
    parse_node_args,
    poll_sim_clock,
    run_nodes,
)
from smc_stewart.nodes.tick_executor import set_polled, take_pending

__all__ = ['HOLD_RESTART_SAMPLES', 'LimbControllerNode', 'main']

DEFAULT_FILES = NODE_DEFAULT_FILES['limb_controller']


class LimbControllerNode(GraphNode):
    """One limb's controller; ``limb`` and ``mode`` are parameters."""

    def __init__(self, limb: int | None = None, **kwargs) -> None:
        name = f'limb_controller_{limb}' if limb is not None else 'limb_controller'
        super().__init__(name, **kwargs)
        extra = {'limb': limb} if limb is not None else None
        params = declare_params(self, DEFAULT_FILES, validate_limb_controller, extra_defaults=extra)
        if limb is not None:
            params['limb'] = int(self.get_parameter('limb').value)
        self.limb = require_int(params, 'limb', min_value=1, max_value=m.N_LIMBS)
        self.index = self.limb - 1
        self.mode = require_str(params, 'mode', choices=MODE_NAMES)
        settings = LimbLoopSettings.from_params(params)
        self._lockstep = bool(self.get_parameter('use_sim_time').value)
        law = make_limb_controller(
            params, n_limbs=1, period_s=1.0 / settings.rate_hz, mode=self.mode
        )
        self._loop = LimbLoop(law, settings, self._lockstep)
        self._law = law
        self._compute_s = SampleWindow(256)  # s, the law's samples (percentiles once a second)

        qos = m.CONTROL_QOS
        # Per-tick inputs as raw CDR, decoded without building rclpy message objects.
        logger = self.get_logger()
        self._read_reference = m.limb_reference_reader(self.limb, logger)
        self._read_state = m.limb_state_reader(self.limb, logger)
        self._ref_sub = self.create_subscription(
            JointState, m.LIMBS_REFERENCE, self._on_reference, qos, raw=True
        )
        set_polled(self._ref_sub)
        self.create_subscription(JointState, m.LIMBS_STATE, self._on_state, qos, raw=True)
        # The command publisher after the inputs: a lockstep bridge starts its clock once it
        # sees it (core.lockstep), and the first sample must then find the subscriptions.
        self._cmd_pub = self.create_publisher(JointState, m.command_topic(self.limb), qos)
        self._cmd_layout = m.COMMAND_LAYOUTS[self.limb]
        self._diag_pub = self.create_publisher(DiagnosticArray, m.DIAGNOSTICS, 10)
        # Lockstep: the node clock stamps only the diagnostics; /clock need not wake it.
        self._refresh_clock = poll_sim_clock(self)
        period = require_float(params, 'diagnostics_period_s')
        self.create_timer(
            period, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f'limb {self.limb}: mode {self.mode}, {settings.rate_hz:g} Hz'
            f'{", lockstep" if self._lockstep else ""}, core {type(law).__name__}'
        )

    # ---- inputs ---------------------------------------------------------------------------

    def _now_ns(self) -> int:
        """The graph clock for sample ages: real time is the system clock (ROS time without
        ``use_sim_time``), read without building an rclpy Time; lockstep never needs it."""
        return 0 if self._lockstep else time.time_ns()

    def _on_reference(self, data: bytes) -> None:
        decoded = self._read_reference(data)
        if decoded is None:
            return
        stamp_ns, position_m, rate_m_s = decoded
        command = self._loop.on_reference(stamp_ns, position_m, rate_m_s, self._now_ns())
        if command is not None:
            set_polled(self._ref_sub)  # the waiting sample is answered
            self._send(command)

    def _on_state(self, data: bytes) -> None:
        decoded = self._read_state(data)
        if decoded is None:
            return
        take_pending(self._ref_sub)  # the references that arrived since the last sample
        loop = self._loop
        start = time.perf_counter()
        command = loop.on_sample(*decoded, self._now_ns())
        if command is not None:
            self._send(command)
            if command.from_law:
                self._compute_s.add(time.perf_counter() - start)
        elif loop.waiting_for_reference:
            set_polled(self._ref_sub, False)  # lockstep: wake on the reference of this stamp
        else:
            warning = loop.stale_warning
            if warning:
                self.get_logger().warning(f'limb {self.limb}: {warning}')

    def _send(self, command) -> None:
        """Publish the command (current A, voltage V) answering the sample of its stamp."""
        self._cmd_pub.publish(
            self._cmd_layout.encode_values(command.stamp_ns, command.current_a, command.voltage_v)
        )

    # ---- diagnostics ---------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        loop = self._loop
        error_rms_m, error_max_m, _ = loop.tracking_error()
        values = {
            'limb': self.limb,
            'mode': self.mode,
            'steps': loop.steps,
            # Since the last report, by the tip sensor: r - tip of the samples the law answered.
            'tracking_error_rms_m': error_rms_m,
            'tracking_error_max_m': error_max_m,
            'restarts_after_hold': loop.restarts,
            'hold_samples_echoed': loop.hold_echoes,
            'stale_reference_ticks': loop.stale_reference,
            'stale_samples_dropped': loop.stale_samples,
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
        if loop.steps == 0:
            level, message = DiagnosticStatus.WARN, 'no state/reference received yet'
        elif loop.stale_reference:
            level, message = DiagnosticStatus.WARN, 'reference stream late'
        self._refresh_clock()
        report = m.status_report(f'limb_controller_{self.limb}', level, message, values)
        self._diag_pub.publish(m.diagnostics_bytes(self.get_clock().now().nanoseconds, [report]))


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
