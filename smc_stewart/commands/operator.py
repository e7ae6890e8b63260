"""Operator verbs for a machine without the ROS tools: ``enable``, ``hold`` and ``status``.

- ``smc-stewart enable``: calls ``/bridge/enable`` (leave a safe hold); exit 0 when granted, 1
  with the bridge's reason when refused (e.g. a limb still silent), 3 when no bridge answers.
- ``smc-stewart hold``: calls ``/bridge/hold`` (operator stop: every limb holds now, latched
  until ``enable``); same exit codes.
- ``smc-stewart status [--wait S] [--json]``: one screen from ``/diagnostics`` (as soon as every
  node has reported, or after ``--wait`` with what came): the bridge's
  state and rate, the loop's on-time and held ratios, jitter, latency and CPU per tick, the
  trajectory's last verdicts, and per limb the tracking error and saturation counts. Exit 0
  when the bridge reports running, 1 when it holds or waits, 3 when it reports nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

EXIT_OK = 0
EXIT_REFUSED = 1
EXIT_NO_ANSWER = 3


def register(subparsers) -> None:
    for verb, service, what in (
        ('enable', 'ENABLE_SERVICE', 'leave a safe hold (refused while a limb is silent)'),
        ('hold', 'HOLD_SERVICE', 'operator stop: every limb holds now, until `enable`'),
    ):
        p = subparsers.add_parser(verb, help=what, description=f'Call /bridge/{verb}: {what}.')
        p.add_argument('--timeout', type=float, default=10.0, metavar='S',
                       help='wait this long for the bridge (default 10 s)')  # fmt: skip
        p.set_defaults(func=lambda args, service=service: call_bridge(args, service))
    status = subparsers.add_parser(
        'status',
        help='one screen of the running graph from /diagnostics',
        description='Listen to /diagnostics for a few seconds and print the state of the bridge, '
        'the loop timing, the trajectory and every limb (tracking error, saturation).',
    )
    status.add_argument(
        '--wait', type=float, default=5.0, metavar='S',
        help='listen at most this long for every node to report (default 5 s; reports come '
        'every second)',
    )  # fmt: skip
    status.add_argument('--json', action='store_true', help='print the reports as JSON')
    status.set_defaults(func=run_status)


def _ros_args(args) -> list[str]:
    return list(getattr(args, 'ros_args', []) or [])


class _Client:
    """A short-lived node of this CLI (no signal handlers: Ctrl-C stays a KeyboardInterrupt)."""

    def __init__(self, name: str, ros_args: list[str]) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        self.rclpy = rclpy
        rclpy.init(args=[name, *ros_args], signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name)

    def spin_until(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.rclpy.spin_once(self.node, timeout_sec=0.05)
        return predicate()

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def call_bridge(args: argparse.Namespace, service_name: str) -> int:
    """Call a ``/bridge/*`` Trigger service; print the answer (see the module docstring)."""
    from std_srvs.srv import Trigger

    from smc_stewart.nodes import messages as m

    service = getattr(m, service_name)
    client = _Client('smc_stewart_operator', _ros_args(args))
    try:
        caller = client.node.create_client(Trigger, service)
        if not client.spin_until(caller.service_is_ready, args.timeout):
            print(f'no bridge answers {service} within {args.timeout:g} s (is the graph '
                  'running, in this ROS domain?)', file=sys.stderr)  # fmt: skip
            return EXIT_NO_ANSWER
        future = caller.call_async(Trigger.Request())
        if not client.spin_until(future.done, args.timeout):
            print(f'{service}: no answer within {args.timeout:g} s', file=sys.stderr)
            return EXIT_NO_ANSWER
        result = future.result()
    finally:
        client.close()
    print(('granted: ' if result.success else 'refused: ') + result.message)
    return EXIT_OK if result.success else EXIT_REFUSED


def collect_diagnostics(
    ros_args: list[str], wait_s: float, complete=lambda reports: False
) -> dict[str, dict]:
    """The newest report of every status on ``/diagnostics``, listening for at most
    ``wait_s``, or until ``complete(reports)`` (checked after each message):
    ``{name: {'level': int, 'message': str, 'values': {key: str}}}``."""
    from diagnostic_msgs.msg import DiagnosticArray

    from smc_stewart.nodes import messages as m

    reports: dict[str, dict] = {}

    def on_diag(msg) -> None:
        for status in msg.status:
            reports[status.name] = {
                'level': status.level[0],
                'message': status.message,
                'values': {kv.key: kv.value for kv in status.values},
            }

    client = _Client('smc_stewart_status', ros_args)
    try:
        client.node.create_subscription(DiagnosticArray, m.DIAGNOSTICS, on_diag, 50)
        client.spin_until(lambda: complete(reports), wait_s)
    finally:
        client.close()
    return reports


def _float(values: dict, key: str) -> float:
    try:
        return float(values.get(key, 'nan'))
    except ValueError:
        return float('nan')


def _fixed(value: float, digits: int) -> str:
    return 'n/a' if value != value else f'{value:.{digits}f}'


def _nm(value_m: float) -> str:
    return 'n/a' if value_m != value_m else f'{value_m * 1e9:.2f} nm'


def _first(text: str) -> str:
    """The first element of a rendered list ``[a, b]`` (one limb's count), or the text."""
    return text.strip('[]').split(',')[0].strip() if text else ''


def status_screen(reports: dict[str, dict]) -> str:
    """The one screen of ``smc-stewart status`` from :func:`collect_diagnostics`' reports."""
    levels = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
    lines = []
    bridge = reports.get('bridge')
    if bridge is None:
        lines.append('bridge      no report (not running, or another ROS domain)')
    else:
        v = bridge['values']
        lines.append(
            f'bridge      {levels.get(bridge["level"], "?")} {bridge["message"]} '
            f'({v.get("mode", "?")}, {_float(v, "rate_hz"):g} Hz, tick {v.get("tick", "?")}, '
            f'backend {v.get("backend", "?")})'
        )
        on_time = _float(v, 'ticks_commands_on_time')
        late = _float(v, 'ticks_commands_late')
        ticks = on_time + late
        held = _float(v, 'ticks_held')
        since_start = on_time / ticks if ticks else float('nan')
        held_ratio = held / ticks if ticks else float('nan')
        if v.get('mode') == 'lockstep':  # wall-clock timing means nothing there
            lines.append(
                f'loop        lockstep: commands on time {_fixed(since_start, 5)} since start; '
                f'held {_fixed(held_ratio, 4)}; command latency p99 '
                f'{_fixed(_float(v, "command_latency_p99_us"), 0)} us (wall clock)'
            )
        else:
            lines.append(
                f'loop        on time {_fixed(_float(v, "window_on_time_ratio"), 4)} last '
                f'window, {_fixed(since_start, 5)} since start; held {_fixed(held_ratio, 4)}; '
                f'jitter p99 {_fixed(_float(v, "period_jitter_p99_us"), 0)} us; command '
                f'latency p99 {_fixed(_float(v, "command_latency_p99_us"), 0)} us; CPU '
                f'{_fixed(_float(v, "cpu_per_tick_us"), 0)} us per tick'
            )
    trajectory = reports.get('trajectory')
    if trajectory is not None:
        v = trajectory['values']
        lines.append(
            f'trajectory  {trajectory["message"]} (setpoints accepted '
            f'{v.get("setpoints_accepted", "?")}, rejected {v.get("setpoints_rejected", "?")})'
        )
        if v.get('last_rejection'):
            lines.append(f'            last rejection: {v["last_rejection"]}')
    limbs = sorted(
        (name for name in reports if name.startswith('limb_controller_')),
        key=lambda n: int(n.rsplit('_', 1)[1]) if n.rsplit('_', 1)[1].isdigit() else 0,
    )
    if limbs:
        lines.append(
            f'{"limb":<6}{"state":<7}{"mode":<14}{"error rms":>11}{"error max":>11}'
            f'{"saturated macro/micro":>23}{"restarts":>10}{"stale":>7}'
        )
        for name in limbs:
            r = reports[name]
            v = r['values']
            sat = f'{_first(v.get("macro_saturation_count", ""))} / '
            sat += _first(v.get('micro_saturation_count', ''))
            lines.append(
                f'{v.get("limb", name[-1]):<6}{levels.get(r["level"], "?"):<7}'
                f'{v.get("mode", "?"):<14}{_nm(_float(v, "tracking_error_rms_m")):>11}'
                f'{_nm(_float(v, "tracking_error_max_m")):>11}{sat:>23}'
                f'{v.get("restarts_after_hold", "?"):>10}{v.get("stale_samples_dropped", "?"):>7}'
            )
    else:
        lines.append('limbs       no limb controller reports')
    return '\n'.join(lines)


def graph_reported(reports: dict[str, dict]) -> bool:
    """Every node of the graph has reported: the bridge, the trajectory and as many limb
    controllers as the bridge has limbs."""
    bridge = reports.get('bridge')
    if bridge is None or 'trajectory' not in reports:
        return False
    try:
        n_limbs = len(json.loads(bridge['values'].get('command_age_periods', '[]')))
    except ValueError:
        n_limbs = 0
    controllers = sum(name.startswith('limb_controller_') for name in reports)
    return controllers >= max(n_limbs, 1)


def run_status(args: argparse.Namespace) -> int:
    reports = collect_diagnostics(_ros_args(args), args.wait, graph_reported)
    if args.json:
        print(json.dumps(reports, indent=2, sort_keys=True))
    else:
        print(status_screen(reports))
    bridge = reports.get('bridge')
    if bridge is None:
        return EXIT_NO_ANSWER
    return EXIT_OK if bridge['values'].get('state') == 'running' else EXIT_REFUSED
