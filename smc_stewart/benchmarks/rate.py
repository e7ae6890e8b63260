"""Real-time loop benchmark of the full graph (bridge, trajectory, six controllers) over DDS.

The bridge itself counts, tick by tick, whether all six commands computed from the previous
sample arrived before the tick (``ticks_commands_on_time`` / ``ticks_commands_late``), its
period jitter and the command latency (state sent to command received); this benchmark starts
the graph in real time, waits until it runs, takes the bridge's counters at the start and at
the end of the window, and the CPU time of every process from ``/proc``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import yaml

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


def run_rate_benchmark(
    rate_hz: float,
    duration_s: float,
    composed: bool,
    params_files: Sequence[str],
    work_dir: Path,
    startup_timeout_s: float = 120.0,
    specs: Callable[..., list] | None = None,
) -> dict:
    """Run the graph in real time at ``rate_hz`` for ``duration_s``; the figures as a dict.

    ``specs`` (default :func:`smc_stewart.launcher.graph_specs`, same arguments) makes the
    processes, e.g. with some replaced (``scripts/bench_rate_c_probes.py``).
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.signals import SignalHandlerOptions
    from std_srvs.srv import Trigger

    from smc_stewart.launcher import GraphProcesses, graph_specs
    from smc_stewart.nodes import messages as m

    work_dir.mkdir(parents=True, exist_ok=True)
    override = work_dir / 'bench_rate.yaml'
    override.write_text(
        yaml.safe_dump(
            {'/**': {'ros__parameters': {'rate_hz': float(rate_hz), 'diagnostics_period_s': 0.5}}}
        )
    )
    make_specs = graph_specs if specs is None else specs
    graph = GraphProcesses(
        make_specs([*params_files, str(override)], composed=composed), log_dir=work_dir / 'logs'
    )
    bridge: dict[str, str] = {}
    limbs: dict[str, dict[str, str]] = {}  # the limb controllers' last diagnostics, by name
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('smc_stewart_bench_rate')

    def on_diag(msg) -> None:
        for status in msg.status:
            if status.name == 'bridge':
                bridge.clear()
                bridge.update({kv.key: kv.value for kv in status.values})
                bridge['_received'] = str(time.monotonic())
            elif status.name.startswith('limb_controller'):
                limbs[status.name] = {kv.key: kv.value for kv in status.values}

    node.create_subscription(DiagnosticArray, m.DIAGNOSTICS, on_diag, 50)
    enable = node.create_client(Trigger, m.ENABLE_SERVICE)

    def spin_for(seconds: float, until=lambda: False) -> bool:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if until():
                return True
            rclpy.spin_once(node, timeout_sec=0.05)
        return until()

    def fresh() -> dict[str, str]:
        """The next bridge report after now."""
        since = time.monotonic()
        spin_for(5.0, lambda: float(bridge.get('_received', 0.0)) > since)
        return dict(bridge)

    try:
        graph.start()
        # Up once the bridge has run; an overloaded graph may already have tripped the
        # watchdog (running -> holding) before its first report: re-enabled below.
        running = spin_for(
            startup_timeout_s,
            lambda: bridge.get('state') in ('running', 'holding') or bool(graph.exited()),
        )
        if graph.exited():
            raise RuntimeError(
                f'graph process(es) exited at start: {graph.exited()} (exit code 2 is a refused '
                f'configuration, e.g. gains unstable at {rate_hz:g} Hz; logs in '
                f'{work_dir / "logs"})'
            )
        if not running:
            raise RuntimeError(
                f'graph not running within {startup_timeout_s:g} s '
                f'(bridge: {bridge.get("state", "no diagnostics")}; logs in {work_dir / "logs"})'
                + _stale_reason(limbs, rate_hz)
            )
        spin_for(1.0)  # past the start-up transient
        # A start-up transient (the last controller process still warming up) can trip the
        # watchdog into the safe hold, and a held platform sends no commands to count: an
        # explicit re-enable, as an operator would, before the window opens.
        re_enables = 0
        start = fresh()
        while start.get('state') == 'holding' and re_enables < MAX_RE_ENABLES:
            re_enables += 1
            future = enable.call_async(Trigger.Request())
            spin_for(5.0, future.done)
            spin_for(5.0, lambda: bridge.get('state') == 'running')
            spin_for(1.0)
            start = fresh()
        cpu0 = {name: _cpu_s(pid) for name, pid in graph.pids().items()}
        t0 = time.monotonic()
        spin_for(duration_s)
        end = fresh()
        wall = time.monotonic() - t0
        cpu1 = {name: _cpu_s(pid) for name, pid in graph.pids().items()}
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        graph.stop()

    def count(report, key) -> int:
        return int(float(report.get(key, 0)))

    on_time = count(end, 'ticks_commands_on_time') - count(start, 'ticks_commands_on_time')
    late = count(end, 'ticks_commands_late') - count(start, 'ticks_commands_late')
    ticks = on_time + late
    return {
        'rate_hz': float(rate_hz),
        'composed': composed,
        'duration_s': wall,
        'ticks': ticks,
        'expected_ticks': int(round(wall * rate_hz)),
        'on_time_ratio': on_time / ticks if ticks else 0.0,
        'period_jitter_p99_us': float(end.get('period_jitter_p99_us', 'nan')),
        'command_latency_p50_us': float(end.get('command_latency_p50_us', 'nan')),
        'command_latency_p99_us': float(end.get('command_latency_p99_us', 'nan')),
        'missed_ticks': count(end, 'missed_ticks') - count(start, 'missed_ticks'),
        'holds': count(end, 'holds') - count(start, 'holds'),  # within the window
        # Share of the window's ticks that ran held (WAITING or SAFE HOLD, no law output
        # applied): an overloaded graph trips the watchdog, and a held controller mostly
        # echoes the hold, so on_time_ratio then times the messaging, not the laws.
        'held_ratio': (count(end, 'ticks_held') - count(start, 'ticks_held')) / ticks
        if ticks
        else 0.0,
        'state_at_end': end.get('state', ''),
        're_enables_before_window': re_enables,
        'cpu_share': {name: (cpu1[name] - cpu0[name]) / wall for name in cpu1},
        'cores': os.cpu_count(),
    }
