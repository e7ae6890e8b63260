"""Real-time loop benchmark of the full graph (bridge, trajectory, six controllers).

The bridge itself counts, tick by tick, whether all six commands computed from the previous
sample arrived before the tick (``ticks_commands_on_time`` / ``ticks_commands_late``), its
period jitter and the command latency (tick start to the last of its six commands received); this
benchmark starts
the graph in real time (composed with intra-process delivery by default, or one process per
node), waits until it runs, takes the bridge's counters at the start and at the end of the
window, and the CPU time of every process from ``/proc``.

``on_time_ratio`` is the share of the window's *periods* whose tick had every command of the
previous sample: a period the bridge's timer skipped (``missed_ticks``) counts as not on time,
so a loop that keeps its commands in time only by ticking less often does not pass. The
window's length (``window_s``) is the bridge's own clock between the two reports, and the
bridge counts missed periods on its timer's grid, so ``ticks + missed_ticks`` is
``expected_ticks`` within one period however loaded the machine (``duration_s``, the
monitor's wall time, adds the reports' delivery).

``record``: ``smc-stewart record`` records every topic in a process of its own during the run;
the result then says how many messages the bag holds per topic and how many the publishers'
sequence numbers say were lost (:func:`smc_stewart.bag.losses.sequence_losses`).

:func:`run_rate_sweep` finds the highest rate that holds: it runs the graph at a ladder of
rates, each with gains synthesized for that rate (``smc-stewart design --synthesize``).
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import yaml

from smc_stewart.interfaces import sec_nanosec_to_ns

CLOCK_TICKS_PER_S = os.sysconf('SC_CLK_TCK')
MAX_RE_ENABLES = 3  # attempts to leave a start-up safe hold before the window


def _stale_reason(limbs: dict[str, dict[str, str]], rate_hz: float) -> str:
    """Why the controllers sent nothing, when it is that they dropped every sample as stale."""
    dropped = {
        name: int(float(values.get('stale_samples_dropped', 0)))
        for name, values in sorted(limbs.items())
        if float(values.get('steps', 0)) == 0 and float(values.get('stale_samples_dropped', 0))
    }
    if not dropped:
        return ''
    counts = ', '.join(f'{name} ({n} dropped)' for name, n in dropped.items())
    return (
        f': {counts} never stepped, every state sample reaching them older than '
        f'stale_sample_periods: the graph cannot keep up with {rate_hz:g} Hz here'
    )


def _cpu_s(pid: int) -> float:
    """User + system CPU time of a process (s), 0 if it has gone."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return 0.0
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS_PER_S


def steal_s() -> float:
    """CPU time the hypervisor took from this virtual machine since boot (s, summed over its
    cores: the ``steal`` column of ``/proc/stat``); nan where the kernel does not say.

    During a stall of a few milliseconds no core runs, so every deployment misses the same
    periods: the benchmarks report the steal of their window beside the on-time ratio.
    """
    try:
        # The first line: cpu user nice system idle iowait irq softirq steal ...
        fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()
        return int(fields[8]) / CLOCK_TICKS_PER_S
    except (OSError, IndexError, ValueError):
        return float('nan')


HOLDS_ON_TIME_RATIO = 0.999  # a rate holds when on_time_ratio reaches this with nothing held


# A window in which the hypervisor took more than this share of the machine's CPU time
# (host_steal_s over cores x duration) was decided by the host (run_rate_sweep retries it).
STALLED_STEAL_SHARE = 0.01
STALLED_RETRIES = 2


def host_stalled(result: dict) -> bool:
    """The hypervisor took more than STALLED_STEAL_SHARE of the CPU in this run's window."""
    capacity_s = (result['cores'] or 1) * result['duration_s']
    return result['host_steal_s'] > STALLED_STEAL_SHARE * capacity_s


def holds(result: dict) -> bool:
    """The graph held the rate in this run: on time >= 0.999 of the periods, nothing held."""
    return result['on_time_ratio'] >= HOLDS_ON_TIME_RATIO and result['held_ratio'] == 0.0


def _count(report: dict, key: str) -> int:
    return int(float(report.get(key, 0)))


def window_counts(start: dict[str, str], end: dict[str, str]) -> dict:
    """Ticks, missed periods and the on-time ratio between two bridge reports."""
    on_time = _count(end, 'ticks_commands_on_time') - _count(start, 'ticks_commands_on_time')
    late = _count(end, 'ticks_commands_late') - _count(start, 'ticks_commands_late')
    missed = _count(end, 'missed_ticks') - _count(start, 'missed_ticks')
    periods = on_time + late + missed
    return {
        'ticks': on_time + late,
        'on_time': on_time,
        'late': late,
        'missed': missed,
        'periods': periods,
        'on_time_ratio': on_time / periods if periods else 0.0,
        'held': _count(end, 'ticks_held') - _count(start, 'ticks_held'),
    }


class GraphMonitor:
    """The benchmarks' own node: follows the bridge and the controllers on ``/diagnostics``
    and can call ``/bridge/enable``."""

    def __init__(self, name: str) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.signals import SignalHandlerOptions
        from std_srvs.srv import Trigger

        from smc_stewart.nodes import messages as m

        self._rclpy = rclpy
        self._trigger = Trigger
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name)
        self.bridge: dict[str, str] = {}
        self.limbs: dict[str, dict[str, str]] = {}  # the controllers' last reports, by name
        self.node.create_subscription(DiagnosticArray, m.DIAGNOSTICS, self._on_diag, 50)
        self._enable = self.node.create_client(Trigger, m.ENABLE_SERVICE)

    def _on_diag(self, msg) -> None:
        for status in msg.status:
            if status.name == 'bridge':
                self.bridge = {kv.key: kv.value for kv in status.values}
                self.bridge['_received'] = str(time.monotonic())
                stamp = msg.header.stamp  # the bridge's clock as it read its counters
                self.bridge['_stamp_ns'] = str(sec_nanosec_to_ns(stamp.sec, stamp.nanosec))
            elif status.name.startswith('limb_controller'):
                self.limbs[status.name] = {kv.key: kv.value for kv in status.values}

    def spin_for(self, seconds: float, until=lambda: False) -> bool:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if until():
                return True
            self._rclpy.spin_once(self.node, timeout_sec=0.05)
        return until()

    def fresh(self) -> dict[str, str]:
        """The next bridge report after now."""
        since = time.monotonic()
        self.spin_for(5.0, lambda: float(self.bridge.get('_received', 0.0)) > since)
        return dict(self.bridge)

    def wait_running(self, graph, rate_hz: float, timeout_s: float, logs: Path) -> None:
        """Until the bridge has run (an overloaded graph may already hold); RuntimeError with
        the reason when a process exits or nothing runs within ``timeout_s``."""
        running = self.spin_for(
            timeout_s,
            lambda: self.bridge.get('state') in ('running', 'holding') or bool(graph.exited()),
        )
        if graph.exited():
            report = '\n'.join(graph.exit_report())
            raise RuntimeError(f'graph process(es) exited at start:\n{report}\n(logs in {logs})')
        if not running:
            raise RuntimeError(
                f'graph not running within {timeout_s:g} s '
                f'(bridge: {self.bridge.get("state", "no diagnostics")}; logs in {logs})'
                + _stale_reason(self.limbs, rate_hz)
            )

    def leave_startup_hold(self) -> tuple[dict[str, str], int]:
        """The first report of the window, after re-enabling (as an operator would) if a
        start-up transient tripped the watchdog; and how many re-enables it took."""
        re_enables = 0
        start = self.fresh()
        while start.get('state') == 'holding' and re_enables < MAX_RE_ENABLES:
            re_enables += 1
            future = self._enable.call_async(self._trigger.Request())
            self.spin_for(5.0, future.done)
            self.spin_for(5.0, lambda: self.bridge.get('state') == 'running')
            self.spin_for(1.0)
            start = self.fresh()
        return start, re_enables

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.try_shutdown()


def run_rate_benchmark(
    rate_hz: float,
    duration_s: float,
    composed: bool,
    params_files: Sequence[str],
    work_dir: Path,
    startup_timeout_s: float = 120.0,
    specs: Callable[..., list] | None = None,
    intra_process: bool | None = None,
    record: bool = False,
) -> dict:
    """Run the graph in real time at ``rate_hz`` for ``duration_s``; the figures as a dict.

    ``specs`` (default :func:`smc_stewart.launcher.graph_specs`, same arguments) makes the
    processes, e.g. with some replaced (``tools/perf/bench_rate_c_probes.py``).
    ``intra_process`` (composed): on, off, or None (the default, on).
    """
    from smc_stewart.launcher import GraphProcesses, graph_specs, recorder_spec

    work_dir.mkdir(parents=True, exist_ok=True)
    override = work_dir / 'bench_rate.yaml'
    overrides = {
        'rate_hz': float(rate_hz),
        'diagnostics_period_s': 1.0,  # the window's counters come from the reports
        # The jitter and latency percentiles of the end report cover exactly the window.
        'timing_window_periods': max(16, int(round(duration_s * rate_hz))),
    }
    override.write_text(yaml.safe_dump({'/**': {'ros__parameters': overrides}}))
    make_specs = graph_specs if specs is None else specs
    files = [*map(str, params_files), str(override)]
    options = {'composed': composed}
    if intra_process is not None:
        options['intra_process'] = intra_process
    graph = GraphProcesses(make_specs(files, **options), log_dir=work_dir / 'logs')
    bag_dir = work_dir / 'bag'
    if record and bag_dir.exists():
        shutil.rmtree(bag_dir)  # this benchmark's own bag of an earlier run
    recorder = GraphProcesses(
        [recorder_spec(files, bag_dir)] if record else [], log_dir=work_dir / 'logs'
    )
    monitor = GraphMonitor('smc_stewart_bench_rate')
    try:
        recorder.start()
        graph.start()
        monitor.wait_running(graph, rate_hz, startup_timeout_s, work_dir / 'logs')
        monitor.spin_for(1.0)  # past the start-up transient
        start, re_enables = monitor.leave_startup_hold()
        pids = {**graph.pids(), **recorder.pids()}
        cpu0 = {name: _cpu_s(pid) for name, pid in pids.items()}
        steal0, t0 = steal_s(), time.monotonic()
        monitor.spin_for(duration_s)
        end = monitor.fresh()
        wall = time.monotonic() - t0
        cpu1 = {name: _cpu_s(pid) for name, pid in pids.items()}
        steal1 = steal_s()
        if recorder.exited():
            raise RuntimeError(
                f'the recorder exited during the run: {recorder.exited()} (logs in '
                f'{work_dir / "logs"})'
            )
    finally:
        monitor.close()
        graph.stop()
        recorder.stop()  # after the graph: it drains what is in flight, then closes the bag

    window = window_counts(start, end)
    ticks, missed = window['ticks'], window['missed']
    # The window by the bridge's clock: from the report whose counters start it to the one
    # whose counters end it (the monitor's wall time adds the reports' delivery to it).
    window_s = (int(end['_stamp_ns']) - int(start['_stamp_ns'])) * 1e-9
    count = _count
    result = {
        'rate_hz': float(rate_hz),
        'composed': composed,
        'intra_process': (intra_process is not False) if composed else False,
        'duration_s': wall,
        'window_s': window_s,
        'ticks': ticks,
        # The window's periods at the rate: ticks + missed_ticks, within one period.
        'expected_ticks': int(round(window_s * rate_hz)),
        'on_time_ratio': window['on_time_ratio'],
        # The window's ticks judged on time and late (they sum to ticks); with missed_ticks,
        # every period of the window (on_time_ratio = on_time_ticks over all three).
        'on_time_ticks': window['on_time'],
        'late_ticks': window['late'],
        'period_jitter_p99_us': float(end.get('period_jitter_p99_us', 'nan')),
        'command_latency_p50_us': float(end.get('command_latency_p50_us', 'nan')),
        'command_latency_p99_us': float(end.get('command_latency_p99_us', 'nan')),
        'missed_ticks': missed,
        'holds': count(end, 'holds') - count(start, 'holds'),  # within the window
        # Share of the window's ticks that ran held (WAITING or SAFE HOLD, no law output
        # applied): an overloaded graph trips the watchdog, and a held controller mostly
        # echoes the hold, so on_time_ratio then times the messaging, not the laws.
        'held_ratio': window['held'] / ticks if ticks else 0.0,
        'held_ticks': window['held'],
        'state_at_end': end.get('state', ''),
        're_enables_before_window': re_enables,
        'cpu_share': {name: (cpu1[name] - cpu0[name]) / wall for name in cpu1},
        'cpu_per_tick_us': float(end.get('cpu_per_tick_us', 'nan')),
        'cores': os.cpu_count(),
        # CPU time the hypervisor took in the window (s, all cores; see steal_s).
        'host_steal_s': steal1 - steal0,
    }
    result['rate_holds'] = holds(result)
    if record:
        result['recorder'] = _recording(bag_dir)
    return result


def _recording(bag_dir: Path) -> dict:
    """What the recorder kept: messages per per-tick topic and the losses (sequence gaps)."""
    from smc_stewart.bag.errors import BagError
    from smc_stewart.bag.losses import sequence_losses

    try:
        losses = sequence_losses(bag_dir)
    except BagError as exc:
        return {'error': str(exc)}
    return {'bag': str(bag_dir), **losses}


def write_synthesized(path: Path, rate_hz: float, params_files: Sequence[str]) -> Path:
    """The gains for ``rate_hz`` (on top of ``params_files``) as a parameter file at ``path``,
    as ``smc-stewart design --rate HZ --synthesize --out PATH`` writes it."""
    from smc_stewart.core.gain_synthesis import synthesized_file_text
    from smc_stewart.core.params import load_params

    params = load_params(('system', 'limb'), params_files)
    command = f'smc-stewart bench rate --sweep ({rate_hz:g} Hz)'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(synthesized_file_text(params, rate_hz, command))
    return path


def run_rate_sweep(
    composed: bool,
    params_files: Sequence[str],
    work_dir: Path,
    duration_s: float = 10.0,
    rates_hz: Sequence[float] = (),
    progress: Callable[[dict], None] | None = None,
) -> dict:
    """The highest rate that holds (:func:`holds`): each rate of ``rates_hz`` (default a
    ladder up to 4 kHz, stopping after the second rate that fails) with gains synthesized for
    it, then bisection between the highest that held and the next one tried.

    A rate that fails in a window in which the hypervisor took more than
    :data:`STALLED_STEAL_SHARE` of the machine's CPU (``host_steal_s``) is run again, up to
    :data:`STALLED_RETRIES` times: the host, not the graph, decided that window. Its rows stay
    in ``rows``, marked ``"host_stalled": true``.

    Returns ``{"composed", "rows": [result of each run], "highest_rate_hz"}`` (0 when none
    held).
    """
    ladder = list(rates_hz) or [100.0, 200.0, 300.0, 400.0, 500.0, 750.0, 1000.0, 1500.0,
                                2000.0, 3000.0, 4000.0]  # fmt: skip
    rows: list[dict] = []

    def run(rate: float) -> bool:
        gains = work_dir / f'gains_{rate:g}hz.yaml'
        write_synthesized(gains, rate, params_files)
        for _ in range(1 + STALLED_RETRIES):
            result = run_rate_benchmark(
                rate, duration_s, composed, [*params_files, str(gains)], work_dir / f'{rate:g}hz'
            )
            result['host_stalled'] = host_stalled(result)
            rows.append(result)
            if progress is not None:
                progress(result)
            if result['rate_holds'] or not result['host_stalled']:
                break
        return result['rate_holds']

    best, failing = 0.0, []
    for rate in ladder:
        if run(rate):
            best = rate
        else:
            failing.append(rate)
            if len(failing) >= 2:
                break
    above = [rate for rate in failing if rate > best]
    if best and above and not rates_hz:
        low, high = best, min(above)
        for _ in range(3):  # to about an eighth of the gap
            middle = round((low + high) / 2.0 / 10.0) * 10.0
            if middle in (low, high):
                break
            if run(middle):
                low = best = middle
            else:
                high = middle
    return {'composed': composed, 'rows': rows, 'highest_rate_hz': best}
