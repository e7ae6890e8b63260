"""Verbs that run the node graph: ``launch`` and ``send-pose``."""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

STATUS_PERIOD_S = 2.0  # seconds between status lines of `launch`


def register(subparsers) -> None:
    launch = subparsers.add_parser(
        'launch',
        help='start the whole graph (trajectory, 6 limb controllers, bridge)',
        description='Start bridge, trajectory and six limb controllers (in one process with '
        'intra-process delivery, the real-time deployment; --separate: one process each), '
        'print their status, stop cleanly on Ctrl-C / SIGTERM (the bridge first, so the '
        'drives hold before anything else stops).',
    )
    add_graph_arguments(launch)
    launch.add_argument('--log-dir', type=Path, help='write each process log to DIR/<name>.log')
    launch.add_argument(
        '--record', type=Path, metavar='DIR',
        help='also record into the rosbag2 MCAP bag directory DIR (composed: a recorder in the '
        'same process; --separate: `smc-stewart record` in its own process)',
    )  # fmt: skip
    launch.add_argument(
        '--record-topic', action='append', default=[], metavar='TOPIC',
        help='with --record: record only this topic (repeatable; default: every topic)',
    )  # fmt: skip
    launch.add_argument(
        '--duration', type=float, metavar='S', help='stop by itself after S seconds (wall)'
    )
    launch.set_defaults(func=run_launch)

    from smc_stewart.nodes import send_pose

    sp = subparsers.add_parser(
        'send-pose',
        help='publish one pose setpoint and wait for acceptance',
        description='Publish one setpoint on /platform/pose_setpoint; exit 0 when accepted, '
        '1 with the reason when rejected, 3 when no trajectory node answers.',
    )
    send_pose.add_arguments(sp)
    sp.set_defaults(func=lambda args: send_pose.send(args, _ros_args(args)))


def add_graph_arguments(parser: argparse.ArgumentParser, lockstep_option: bool = True) -> None:
    """Options shared by the verbs that start the graph (launch, demo)."""
    from smc_stewart.core.dual_stage import MODE_NAMES

    add_deployment_arguments(parser)
    parser.add_argument(
        '--params', action='append', default=[], metavar='FILE',
        help='ROS 2 parameter YAML overriding the defaults (repeatable)',
    )  # fmt: skip
    parser.add_argument('--backend', choices=('sim', 'canopen'), help='bridge back-end')
    parser.add_argument('--mode', choices=MODE_NAMES, help='limb controller mode')
    if lockstep_option:
        parser.add_argument(
            '--lockstep', action='store_true',
            help='simulated time owned by the bridge (/clock, use_sim_time)',
        )  # fmt: skip


def add_deployment_arguments(parser: argparse.ArgumentParser) -> None:
    """``--separate`` / ``--composed`` and ``--intra-process`` (launch, demo, bench)."""
    kind = parser.add_mutually_exclusive_group()
    kind.add_argument(
        '--separate', action='store_true',
        help='one process per node (default: all nodes in one process)',
    )  # fmt: skip
    kind.add_argument(
        '--composed', action='store_true',
        help='all nodes in one process with intra-process delivery (the default)',
    )  # fmt: skip
    parser.add_argument(
        '--intra-process', choices=('on', 'off'), default=None,
        help='composed: hand messages between the nodes directly (on, default) or send '
        'them all through DDS (off, for comparison)',
    )  # fmt: skip


def deployment(args: argparse.Namespace) -> tuple[bool, bool | None]:
    """``(composed, intra_process)`` from :func:`add_deployment_arguments`' options."""
    composed = not args.separate
    choice = getattr(args, 'intra_process', None)
    if choice is not None and not composed:
        raise SystemExit('--intra-process applies to the composed graph, not with --separate')
    return composed, None if choice is None else choice == 'on'


def _ros_args(args: argparse.Namespace) -> list[str]:
    return list(getattr(args, 'ros_args', []) or [])


def _check_params(paths) -> None:
    from smc_stewart.core.params import load_param_file

    for path in paths:
        load_param_file(path)  # ConfigError names the file and the problem


def run_launch(args: argparse.Namespace) -> int:
    from smc_stewart.core.params import ConfigError
    from smc_stewart.launcher import GraphProcesses, graph_specs, recorder_spec

    try:
        _check_params(args.params)
    except ConfigError as exc:
        print(f'launch: {exc}', file=sys.stderr)
        return 2
    if args.record_topic and args.record is None:
        print('launch: --record-topic needs --record DIR', file=sys.stderr)
        return 2
    composed, intra = deployment(args)
    record = None if args.record is None else (args.record.resolve(), args.record_topic)
    specs = graph_specs(
        args.params,
        lockstep=args.lockstep,
        backend=args.backend,
        mode=args.mode,
        composed=composed,
        intra_process=intra,
        record=record if composed else None,
    )
    if record is not None and not composed:
        specs.insert(0, recorder_spec(args.params, *record))  # recording before the first tick
    graph = GraphProcesses(specs, log_dir=args.log_dir)
    stop = {'why': ''}

    def on_signal(signum, _frame):
        stop['why'] = signal.Signals(signum).name

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    graph.start()
    for name, pid in graph.pids().items():
        print(f'started {name} (pid {pid})', file=sys.stderr)
    monitor = _StatusMonitor(_ros_args(args))
    code = 0
    started = time.monotonic()
    try:
        while not stop['why']:
            monitor.spin(STATUS_PERIOD_S)
            exited = graph.exited()
            if exited:
                for name, rc in exited.items():
                    print(f'{name} exited with code {rc}', file=sys.stderr)
                if any(n in ('bridge', 'graph') for n in exited) or all(
                    n in exited for n in graph.procs
                ):
                    code = 1
                    break
            print(monitor.line(), file=sys.stderr)
            if args.duration is not None and time.monotonic() - started >= args.duration:
                break
    finally:
        monitor.close()
        print(f'stopping ({stop["why"] or "done"}): bridge first', file=sys.stderr)
        codes = graph.stop()
        for s, handler in previous.items():
            signal.signal(s, handler)
        print('stopped: ' + ', '.join(f'{n}={c}' for n, c in codes.items()), file=sys.stderr)
    return code


class _StatusMonitor:
    """Listens to /diagnostics and condenses the graph's state into one line."""

    def __init__(self, ros_args: list[str]) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.signals import SignalHandlerOptions

        from smc_stewart.nodes import messages as m

        self._rclpy = rclpy
        rclpy.init(args=['smc_stewart_launch', *ros_args],
                   signal_handler_options=SignalHandlerOptions.NO)  # fmt: skip
        self._node = rclpy.create_node('smc_stewart_launch_monitor')
        self._status: dict[str, tuple[int, str, dict]] = {}
        self._node.create_subscription(DiagnosticArray, m.DIAGNOSTICS, self._on_diag, 50)

    def _on_diag(self, msg) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            self._status[status.name] = (status.level[0], status.message, values)

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self._rclpy.spin_once(self._node, timeout_sec=0.05)

    def line(self) -> str:
        names = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
        bridge = self._status.get('bridge')
        parts = []
        if bridge:
            level, message, values = bridge
            parts.append(f'bridge {names.get(level, level)} {message} tick {values.get("tick")}')
        else:
            parts.append('bridge: no diagnostics yet')
        ok = sum(
            1 for name, (lvl, _, _) in self._status.items()
            if name.startswith('limb_controller_') and lvl == 0
        )  # fmt: skip
        parts.append(f'controllers OK {ok}/6')
        traj = self._status.get('trajectory')
        if traj:
            parts.append(f'trajectory {traj[1]}')
        return ' | '.join(parts)

    def close(self) -> None:
        self._node.destroy_node()
        self._rclpy.try_shutdown()
