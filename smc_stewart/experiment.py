"""The demo experiment: the thesis's platform p_x sigmoids through the real graph, in lockstep.

Starts a recorder and the node graph (bridge in lockstep owning ``/clock``, trajectory, six
limb controllers) as processes, schedules the setpoints at exact simulated times, starts the
clock once the recorder has subscribed to every topic, waits for the end of the scenario,
stops everything (recorder, then bridge first), and computes the figures from the bag.
Because time is simulated and every tick waits for all six commands, two runs record the
same data whatever the machine load.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from smc_stewart.core.params import (
    ConfigError,
    load_params,
    require_array,
    require_float,
)
from smc_stewart.interfaces import (
    CLOCK,
    DIAGNOSTICS,
    ENABLED,
    LIMB_NUMBERS,
    LIMBS_REFERENCE,
    LIMBS_STATE,
    NS_PER_S,
    POSE_MEASURED,
    POSE_REFERENCE,
    POSE_SETPOINT,
    POSE_TRUE,
    SETPOINT_STATUS,
    command_topic,
)

POLL_S = 0.02  # the demo's own node looks at the graph's progress this often (wall s)
DRAIN_MAX = 50  # callbacks served per poll at most
RECORDER_DRAIN_S = 1.0  # wall seconds between stopping the graph and stopping the recorder
# Real time: the scenario's clock starts this long (wall s) after the bridge runs, so that the
# scheduled setpoints reach the trajectory node before the first one is due.
REALTIME_SCHEDULE_AHEAD_S = 1.0
RECORDED_TOPICS = (
    CLOCK,
    LIMBS_REFERENCE,
    LIMBS_STATE,
    POSE_MEASURED,
    POSE_REFERENCE,
    POSE_SETPOINT,
    SETPOINT_STATUS,
    POSE_TRUE,
    ENABLED,
    DIAGNOSTICS,
    *(command_topic(limb) for limb in LIMB_NUMBERS),
)


@dataclass(frozen=True)
class DemoScenario:
    """p_x goals (m from home) reached by successive sigmoid moves (``config/demo.yaml``)."""

    px_targets_m: tuple[float, ...]
    move_duration_s: float
    dwell_s: float
    lead_in_s: float
    settle_s: float
    startup_timeout_s: float
    run_timeout_s: float

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> DemoScenario:
        targets = require_array(params, 'demo.px_targets_m')
        if targets.ndim != 1 or targets.size == 0:
            raise ConfigError("parameter 'demo.px_targets_m' must be a non-empty list (m)")
        return cls(
            px_targets_m=tuple(float(x) for x in targets),
            move_duration_s=require_float(params, 'demo.move_duration_s', min_value=0.001),
            dwell_s=require_float(params, 'demo.dwell_s', min_value=0.0),
            lead_in_s=require_float(params, 'demo.lead_in_s', min_value=0.0),
            settle_s=require_float(params, 'demo.settle_s', min_value=0.0),
            startup_timeout_s=require_float(params, 'demo.startup_timeout_s', min_value=1.0),
            run_timeout_s=require_float(params, 'demo.run_timeout_s', min_value=1.0),
        )

    def moves(self) -> list[tuple[float, float, str]]:
        """``(start_s, px_m, label)`` of every move, on the simulated clock."""
        out, previous = [], 0.0
        for k, px in enumerate(self.px_targets_m):
            start = self.lead_in_s + k * (self.move_duration_s + self.dwell_s)
            out.append((start, px, f'{_fmt_m(previous)} -> {_fmt_m(px)}'))
            previous = px
        return out

    @property
    def end_s(self) -> float:
        last_start = self.moves()[-1][0]
        return last_start + self.move_duration_s + self.settle_s

    def segments(self) -> list[tuple[str, float, float]]:
        moves = self.moves()
        ends = [m[0] for m in moves[1:]] + [self.end_s]
        return [(label, start, end) for (start, _, label), end in zip(moves, ends, strict=True)]


def _fmt_m(value_m: float) -> str:
    if value_m == 0:
        return '0'
    if abs(value_m) >= 1e-4:
        return f'{value_m * 1e3:g} mm'
    return f'{value_m * 1e6:g} um'


def write_overrides(path: Path, scenario: DemoScenario, realtime: bool = False) -> None:
    """The demo's parameter file: move duration; in lockstep the clock held until the start,
    the end of the clock and a deterministic bag."""
    values: dict[str, Any] = {'trajectory': {'min_duration_s': scenario.move_duration_s}}
    if not realtime:
        # A long bounded wait: on a loaded machine a late command must be waited for, not
        # skipped, or the run would not be reproducible (a dead node still is detected,
        # after this many seconds per tick).
        values['lockstep'] = {'autostart': False, 'end_s': scenario.end_s, 'timeout_s': 5.0}
        values['bag'] = {'deterministic': True}
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': values}}, sort_keys=False))


class _Driver:
    """The demo's own node: schedules setpoints, starts the clock, follows progress."""

    def __init__(self, ros_args: Sequence[str], follow_references: bool = True) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        from smc_stewart.nodes import messages as m
        from smc_stewart.nodes.tick_executor import TickExecutor

        self.rclpy, self.m = rclpy, m
        rclpy.init(args=['smc_stewart_demo', *ros_args],
                   signal_handler_options=SignalHandlerOptions.NO)  # fmt: skip
        # No use_sim_time: this node never reads the clock, and every /clock subscriber costs
        # the bridge a send per tick.
        self.node = rclpy.create_node('smc_stewart_demo')
        self.executor = TickExecutor()
        self.executor.add_node(self.node)
        self.verdicts: list[DiagnosticStatus] = []
        self.node.create_subscription(
            DiagnosticStatus, m.SETPOINT_STATUS, self.verdicts.append, m.SETPOINT_QOS
        )
        # Progress and the end from the bridge's diagnostics (a few per second, and one at
        # once when the lockstep end is reached), plus the newest reference stamp: no
        # subscription to the per-tick topics, which would cost their publishers a send each.
        self.bridge: dict[str, str] = {}
        self.node.create_subscription(DiagnosticArray, m.DIAGNOSTICS, self._on_diagnostics, 50)
        # follow_references: the newest reference stamp (the real-time end, and the lockstep
        # end of a graph of separate processes); one send a tick for its publisher.
        self.follow_references = follow_references
        self.reference_ns = -1
        if follow_references:
            newest_only = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
            self.node.create_subscription(
                JointState, m.LIMBS_REFERENCE, self._on_reference, newest_only
            )
        self.setpoints = self.node.create_publisher(PoseStamped, m.POSE_SETPOINT, m.SETPOINT_QOS)
        self.start_client = self.node.create_client(Trigger, m.START_SERVICE)
        self._pose_type = PoseStamped
        self._trigger = Trigger

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name == 'bridge':
                self.bridge = {kv.key: kv.value for kv in status.values}

    def _on_reference(self, msg) -> None:
        self.reference_ns = max(self.reference_ns, self.m.stamp_to_ns(msg.header.stamp))

    @property
    def sim_s(self) -> float:
        """Simulated time the bridge last reported (s)."""
        try:
            return float(self.bridge.get('sim_time_s', 0.0))
        except ValueError:
            return 0.0

    @property
    def bridge_finished(self) -> bool:
        """The bridge reached ``lockstep.end_s`` and had every command of the last tick."""
        return self.bridge.get('lockstep_finished') == 'True'

    def last_tick_complete(self, end_ns: int, period_ns: int) -> bool:
        """Every per-tick message of the last tick has been published.

        The bridge reports the end only once the six commands of the last tick are in (its
        state and poses were published before them); the trajectory's reference after the
        last tick is seen here. Only then is the bag the same on every run: stopping the
        graph earlier loses whichever message was still to be published. Composed (without
        ``follow_references``), the trajectory's reference is published in the same executor
        turn, before the bridge has the commands that end it.
        """
        if not self.follow_references:
            return self.bridge_finished
        return self.bridge_finished and self.reference_ns >= end_ns + period_ns

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Poll ``predicate`` every :data:`POLL_S`, taking what arrived in between.

        The per-tick topics are followed on depth-1 queues (only the newest stamp matters):
        this node wakes 1/POLL_S times a second, not once per message, and leaves the CPU to
        the graph.
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(POLL_S)
            for _ in range(DRAIN_MAX):
                if not self.executor.spin_once(timeout_sec=0.0):
                    break
        return predicate()

    def recorder_ready(self, topics: Sequence[str]) -> bool:
        for topic in topics:
            infos = self.node.get_subscriptions_info_by_topic(topic)
            if not any(info.node_name == 'recorder' for info in infos):
                return False
        return True

    def graph_ready(self, realtime: bool = False) -> bool:
        return (
            self.start_client.service_is_ready()
            and self.setpoints.get_subscription_count() >= 1
            # 6 controllers + trajectory + recorder
            and self.node.count_subscribers(self.m.LIMBS_STATE) >= 8
            and self.node.count_subscribers(self.m.LIMBS_REFERENCE) >= 7
            # lockstep: the trajectory's clock + the recorder
            and (realtime or self.node.count_subscribers(self.m.CLOCK) >= 2)
            and self.node.count_publishers(self.m.DIAGNOSTICS) >= 1
        )

    def fresh_bridge(self, timeout_s: float = 5.0) -> dict[str, str]:
        """The bridge's next report after now."""
        self.bridge = {}
        self.spin_until(lambda: bool(self.bridge), timeout_s)
        return dict(self.bridge)

    def schedule(self, start_s: float, position_m: np.ndarray) -> None:
        msg = self._pose_type()
        self.m.fill_pose(msg, position_m, (0.0, 0.0, 0.0, 1.0), int(round(start_s * NS_PER_S)))
        msg.header.frame_id = self.m.BASE_FRAME
        self.setpoints.publish(msg)

    def start_clock(self, timeout_s: float) -> str:
        future = self.start_client.call_async(self._trigger.Request())
        self.spin_until(future.done, timeout_s)
        if not future.done():
            return 'the bridge did not answer /bridge/start'
        result = future.result()
        return '' if result.success else result.message

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown()


class _Progress:
    """A progress bar on a terminal; a line per tenth of the run otherwise (logs, CI)."""

    def __init__(self, total_s: float, stream=sys.stderr) -> None:
        self.total_s, self.stream = total_s, stream
        self.tty = stream.isatty()
        self._tenth = -1

    def show(self, sim_s: float) -> None:
        frac = min(max(sim_s / self.total_s, 0.0), 1.0)
        text = f'[{"#" * int(30 * frac):<30}] {sim_s:6.2f} / {self.total_s:.2f} s simulated'
        if self.tty:
            self.stream.write('\r  ' + text)
        elif int(frac * 10) > self._tenth:
            self._tenth = int(frac * 10)
            self.stream.write('  ' + text + '\n')
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write('\n')


def run_demo(
    out_dir: Path,
    params_files: Sequence[str] = (),
    backend: str = 'sim',
    mode: str | None = None,
    composed: bool = True,
    ros_args: Sequence[str] = (),
    plot: bool = True,
    log=print,
    realtime: bool = False,
    intra_process: bool | None = None,
) -> dict:
    """Run the scenario, write ``bag/``, ``metrics.json`` and ``tracking.png`` into ``out_dir``.

    Lockstep (default): simulated time, the clock held until the recorder subscribed and the
    setpoints are scheduled, reproducible bit for bit. ``realtime``: the graph in real time
    (``rate_hz`` on the wall clock); the setpoints are scheduled on the wall clock, a lead-in
    after the bridge reports running, and the figures are taken from that instant on (the
    start-up re-centring of the piezo happened before it).
    """
    from smc_stewart.bag.tracking_metrics import load_run, plot_run, tracking_metrics
    from smc_stewart.core.geometry import PlatformGeometry
    from smc_stewart.launcher import GraphProcesses, ProcessSpec, graph_specs

    params = load_params(['system', 'platform', 'demo'], params_files)
    scenario = DemoScenario.from_params(params)
    geometry = PlatformGeometry.from_params(params)
    rate_hz = require_float(params, 'rate_hz', min_value=1.0)

    out_dir.mkdir(parents=True, exist_ok=True)
    bag_dir = out_dir / 'bag'
    if bag_dir.exists():
        log(f'replacing the previous demo bag in {bag_dir}')
        shutil.rmtree(bag_dir)
    overrides = out_dir / 'demo_params.yaml'
    write_overrides(overrides, scenario, realtime)
    files = [*map(str, params_files), str(overrides)]
    logs = out_dir / 'logs'
    topics = [t for t in RECORDED_TOPICS if not (realtime and t == CLOCK)]
    # Composed, the recorder is a node of the container (its messages handed over in the
    # process, as rosbag2's composable recorder); otherwise a process of its own.
    recorders = [] if composed else [ProcessSpec(
        'recorder',
        'smc_stewart.nodes.recorder',
        [
            *[a for f in files for a in ('--params-file', str(Path(f).resolve()))],
            '-p', f'output_dir:={bag_dir}',
            '-p', f'use_sim_time:={"false" if realtime else "true"}',
            '-p', f'topics:={json.dumps(topics)}',
        ],
    )]  # fmt: skip
    specs = graph_specs(
        files, lockstep=not realtime, backend=backend, mode=mode, composed=composed,
        intra_process=intra_process, record=(bag_dir, topics) if composed else None,
    )  # fmt: skip
    recorder_proc = GraphProcesses(recorders, log_dir=logs)
    graph = GraphProcesses(specs, log_dir=logs)
    driver = None
    wall_start = time.monotonic()
    origin_s = 0.0  # the graph-clock time the scenario's times count from
    bridge_start: dict[str, str] = {}
    try:
        recorder_proc.start()
        graph.start()
        driver = _Driver(ros_args, follow_references=realtime or not composed)
        log(
            f'graph: {len(specs)} process(es){"" if composed else " + recorder"}, '
            f'{"real time" if realtime else "lockstep"} at {rate_hz:g} Hz; '
            f'scenario {scenario.end_s:.2f} s'
        )
        needed = [t for t in topics if t != DIAGNOSTICS]

        def ready() -> bool:
            return driver.graph_ready(realtime) and driver.recorder_ready(needed)

        def exited() -> dict[str, int]:
            return {**graph.exited(), **recorder_proc.exited()}

        driver.spin_until(lambda: bool(exited()) or ready(), scenario.startup_timeout_s)
        if exited():  # a node refused its parameters or failed at start: say why, at once
            report = graph.exit_report() + recorder_proc.exit_report()
            raise RuntimeError('\n'.join([*report, f'(logs in {logs})']))
        if not ready():
            raise RuntimeError(
                f'graph not ready within {scenario.startup_timeout_s:g} s (logs in {logs})'
            )
        if realtime:
            if not driver.spin_until(lambda: driver.bridge.get('state') == 'running', 30.0):
                raise RuntimeError(
                    f'the bridge does not run (state {driver.bridge.get("state", "unknown")!r}; '
                    f'logs in {logs})'
                )
            bridge_start = dict(driver.bridge)
            origin_s = time.time() + REALTIME_SCHEDULE_AHEAD_S
        home = geometry.home_position_m
        moves = scenario.moves()
        for start_s, px, _label in moves:
            driver.schedule(origin_s + start_s, home + np.array([px, 0.0, 0.0]))
        if not driver.spin_until(lambda: len(driver.verdicts) >= len(moves), 10.0):
            raise RuntimeError('the trajectory node did not confirm the scheduled setpoints')
        refused = [v.message for v in driver.verdicts if v.level != b'\x00']
        if refused:
            raise RuntimeError(f'setpoints refused: {refused}')
        if not realtime:
            problem = driver.start_clock(10.0)
            if problem:
                raise RuntimeError(problem)
        end_ns = int(round((origin_s + scenario.end_s) * NS_PER_S))
        run_start = time.monotonic()
        last_print = 0.0
        progress = _Progress(scenario.end_s)

        def scenario_s() -> float:
            return time.time() - origin_s if realtime else driver.sim_s

        def done() -> bool:
            nonlocal last_print
            now = time.monotonic()
            if now - last_print > 0.5:
                last_print = now
                progress.show(scenario_s())
            exited = graph.exited()
            if exited:
                raise RuntimeError(f'graph process(es) exited during the run: {exited}')
            if realtime:
                return driver.reference_ns >= end_ns
            return driver.bridge_finished

        finished = driver.spin_until(done, scenario.run_timeout_s)
        progress.show(scenario_s())
        progress.close()
        if not finished:
            raise RuntimeError(f'scenario not finished within {scenario.run_timeout_s:g} s wall')
        period_ns = int(round(NS_PER_S / rate_hz))
        if not realtime and not driver.spin_until(
            lambda: driver.last_tick_complete(end_ns, period_ns), 30.0
        ):
            raise RuntimeError('the last tick was not completed by every node within 30 s')
        run_wall_s = time.monotonic() - run_start
        bridge_end = driver.fresh_bridge() if realtime else {}
    finally:
        if driver is not None:
            driver.close()
        # The graph first (nothing more is published), then a moment for the messages in
        # flight to reach the recorder, then the recorder: it drains its queues on SIGINT.
        graph.stop()
        time.sleep(RECORDER_DRAIN_S)
        recorder_proc.stop()
    series = load_run(bag_dir, from_s=origin_s if realtime else None)
    segments = [(label, origin_s + a, origin_s + b) for label, a, b in scenario.segments()]
    metrics = tracking_metrics(series, segments)
    result = {
        **metrics.to_json(),
        'ticks': int(round(scenario.end_s * rate_hz)),
        'rate_hz': rate_hz,
        'simulated_s': scenario.end_s,
        'wall_time_s': time.monotonic() - wall_start,
        'run_wall_time_s': run_wall_s,
        'simulated_s_per_wall_s': scenario.end_s / run_wall_s,
        'backend': backend,
        'mode': mode or 'dual_stage',
        'composed': composed,
        'realtime': realtime,
        'bag': str(bag_dir),
    }
    if realtime:
        from smc_stewart.benchmarks.rate import window_counts

        window = window_counts(bridge_start, bridge_end)
        result['loop'] = {
            'on_time_ratio': window['on_time_ratio'],
            'held_ratio': window['held'] / window['ticks'] if window['ticks'] else 0.0,
            'missed_ticks': window['missed'],
        }
    (out_dir / 'metrics.json').write_text(json.dumps(result, indent=2) + '\n')
    if plot:
        plot_run(series, out_dir / 'tracking.png')
    return result


def results_table(result: dict) -> str:
    """The printed results table of the demo."""
    lines = [
        f'{"segment":<22}{"platform RMS":>16}{"platform max":>16}{"p_x RMS":>14}',
    ]
    for row in result['segments']:
        lines.append(
            f'{row["segment"]:<22}{_nm(row["platform_rms_error_m"]):>16}'
            f'{_nm(row["platform_max_error_m"]):>16}{_nm(row["platform_px_rms_error_m"]):>14}'
        )
    lines.append(
        f'{"whole run":<22}{_nm(result["platform_rms_error_m"]):>16}'
        f'{_nm(result["platform_max_error_m"]):>16}{_nm(result["platform_px_rms_error_m"]):>14}'
    )
    limbs = ', '.join(_nm(v) for v in result['limb_rms_error_m'])
    lines.append(f'limb RMS tracking errors (tip sensor): {limbs}')
    lines.append(
        f'start-up (piezo re-centring before the first move): max '
        f'{_nm(result["startup_max_error_m"])}'
    )
    lines.append(
        f'{result["ticks"]} ticks at {result["rate_hz"]:g} Hz, {result["simulated_s"]:.2f} s '
        f'simulated in {result["run_wall_time_s"]:.1f} s wall '
        f'({result["simulated_s_per_wall_s"]:.2f}x real time); platform error from '
        f'{result["platform_error_source"]}'
    )
    loop = result.get('loop')
    if loop:
        lines.append(
            f'real time: on time {loop["on_time_ratio"]:.4f} of the periods, held '
            f'{loop["held_ratio"]:.4f}, {loop["missed_ticks"]} missed'
        )
    return '\n'.join(lines)


def _nm(value_m: float) -> str:
    if abs(value_m) >= 1e-6:
        return f'{value_m * 1e6:.3f} um'
    return f'{value_m * 1e9:.2f} nm'
