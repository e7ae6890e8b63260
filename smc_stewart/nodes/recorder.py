"""The ``recorder`` node: record topics into a rosbag2 MCAP bag (``smc-stewart record``).

Wraps one :class:`smc_stewart.bag.writer.BagWriter`. Subscriptions are raw (the CDR bytes
are written as received, nothing is deserialised), with a QoS adapted to the publishers'
offers as ``ros2 bag record`` does, and the offered QoS of every publisher is stored with
the topic. Log time is the node clock at reception (simulated time under
``use_sim_time``), publish time the middleware's source timestamp.

When no topic list is given every topic is recorded, including topics that appear later
(the graph is polled every ``bag.discovery_period_s``). SIGINT and SIGTERM both close the
bag (``metadata.yaml`` written). A write error (disk full, directory removed) is logged as
an ERROR, recording stops and the node keeps running, so a composed control graph never
goes down because of its recorder.

Parameters: ``output_dir`` (string), ``topics`` (string array, empty = all) and the
``bag.*`` keys of ``config/bag.yaml``.
"""

from __future__ import annotations

import importlib
import signal
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.qos import qos_dict_from_rclpy
from smc_stewart.bag.schemas import has_leading_stamp, leading_stamp_ns, message_definition
from smc_stewart.bag.writer import BagWriter, WriterOptions
from smc_stewart.core.params import ConfigError, load_params, require_bool, require_float
from smc_stewart.core.params import require_int as _require_int
from smc_stewart.nodes.common import GraphNode, bounded_teardown, parse_node_args
from smc_stewart.nodes.tick_executor import TickExecutor

__all__ = ['RecorderNode', 'main', 'message_class', 'run_recorder']

NODE_NAME = 'recorder'
# Infrastructure topics left out of "all" (name them explicitly to record them).
EXCLUDED_BY_DEFAULT = frozenset({'/parameter_events', '/rosout'})
DETERMINISTIC_HOLD_NS = 50_000_000  # log time an instant stays open for late messages
DRAIN_MAX_PER_TOPIC = 1000  # messages taken per topic per wake-up (bounds one callback)


def message_class(type_name: str) -> type:
    """The Python message class of ``pkg/msg/Type`` (raises BagError if not installed)."""
    package, _, name = type_name.partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f'message type {type_name} is not installed: {exc}') from exc


def _declare_bag_params(node: Node, defaults: dict[str, Any]) -> dict[str, Any]:
    """Declare every ``bag.*`` parameter with its config/bag.yaml default; return the values."""
    values = {}
    for name, default in defaults.items():
        if name.startswith('bag.'):
            values[name] = node.declare_parameter(name, default).value
    return values


class RecorderNode(GraphNode):
    """Subscribes (raw) to the selected topics and writes every message to a bag.

    Parameters
    ----------
    parameter_overrides : list of rclpy.parameter.Parameter, optional
        E.g. ``output_dir``, ``topics`` from the command line.
    params_files : sequence of path, optional
        Extra ROS 2 parameter files on top of ``config/bag.yaml`` (defaults only).
    """

    def __init__(
        self,
        parameter_overrides: list[Parameter] | None = None,
        params_files: Sequence[str] = (),
    ) -> None:
        super().__init__(NODE_NAME, parameter_overrides=parameter_overrides or [])
        defaults = load_params(('bag',), params_files, node_name=NODE_NAME)
        output_dir = self.declare_parameter('output_dir', '').value
        topics = self.declare_parameter('topics', Parameter.Type.STRING_ARRAY).value or []
        values = _declare_bag_params(self, defaults)
        options = WriterOptions.from_params(values)
        self._discovery_period_s = require_float(
            values, 'bag.discovery_period_s', min_value=0.0, min_inclusive=False
        )
        self._depth = _require_int(values, 'bag.subscription_depth', min_value=1)
        self._deterministic = require_bool(values, 'bag.deterministic')
        if not output_dir:
            raise ConfigError("parameter 'output_dir' is empty: where should the bag go?")
        self._wanted = {t for t in topics if t}
        self._writer = BagWriter(output_dir, options, custom_data={'recorder': 'smc_stewart'})
        self._writer.open()
        self._recorded: dict[str, Any] = {}
        self._skipped: set[str] = set()
        # Deterministic mode: messages held per log time until that instant is complete.
        self._held: dict[int, list[tuple[str, int, bytes]]] = {}
        self._newest_ns = 0
        self._stamped: dict[str, bool] = {}
        self._failed = False
        self.received = 0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Steady clock: discovery and flushing must go on while simulated time is paused.
        self._discovery_timer = self.create_timer(
            self._discovery_period_s, self._discover, clock=steady
        )
        self._flush_timer = self.create_timer(
            options.flush_period_s / 2.0, self._on_flush_timer, clock=steady
        )
        self.get_logger().info(
            f'recording {"all topics" if not self._wanted else sorted(self._wanted)} '
            f'to {output_dir} ({options.compression}, flush every {options.flush_period_s} s)'
        )
        self._discover()

    @property
    def bag_path(self):
        return self._writer.path

    # -- graph discovery -------------------------------------------------------------------
    def _selected(self, topic: str) -> bool:
        if self._wanted:
            return topic in self._wanted
        return topic not in EXCLUDED_BY_DEFAULT

    def _discover(self) -> None:
        if self._failed:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or topic in self._skipped:
                continue
            if not self._selected(topic):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # a subscriber only: wait for a publisher to learn its QoS
            self._subscribe(topic, types[0], infos)

    def _subscribe(self, topic: str, type_name: str, infos: list) -> None:
        try:
            msg_type = message_class(type_name)
            message_definition(type_name)
        except BagError as exc:
            self._skipped.add(topic)
            self.get_logger().warning(f'not recording {topic}: {exc}')
            return
        offered = [qos_dict_from_rclpy(i.qos_profile) for i in infos]
        type_hash = str(infos[0].topic_type_hash)
        self._stamped[topic] = has_leading_stamp(type_name)
        try:
            self._writer.add_topic(topic, type_name, offered, type_hash=type_hash)
        except BagError as exc:
            self._fail(exc)
            return
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        transient = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        qos = QoSProfile(
            depth=self._depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=(
                DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE
            ),
        )

        def on_message(data: bytes, info: dict, topic: str = topic) -> None:
            self._on_message(topic, data, info)
            self._drain()

        self._recorded[topic] = self.create_subscription(msg_type, topic, on_message, qos, raw=True)
        self.get_logger().info(f'recording {topic} [{type_name}] from {len(infos)} publisher(s)')

    # -- messages ------------------------------------------------------------------------
    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        if self._failed:
            return
        self.received += 1
        log_ns = self.get_clock().now().nanoseconds
        sequence = info.get('publication_sequence_number') or 0
        try:
            if self._deterministic:
                self._hold(topic, data, log_ns, sequence)
            else:
                publish_ns = info.get('source_timestamp') or log_ns
                self._writer.write(topic, data, log_ns, publish_ns, sequence)
        except BagError as exc:
            self._fail(exc)

    def _hold(self, topic: str, data: bytes, receive_ns: int, sequence: int) -> None:
        """Deterministic mode: time from the message's own stamp, reproducible order.

        A message that starts with a header (or is a Clock) is logged at its stamp, any
        other at its (simulated) receive time; publish time = log time. Messages of one
        log time are written together, sorted by (topic, sequence, bytes), once the
        newest log time seen is ``DETERMINISTIC_HOLD_NS`` past them (or on the flush timer).
        """
        log_ns = leading_stamp_ns(data) if self._stamped[topic] else receive_ns
        self._held.setdefault(log_ns, []).append((topic, sequence, data))
        self._newest_ns = max(self._newest_ns, log_ns)
        self._write_held(self._newest_ns - DETERMINISTIC_HOLD_NS)

    def _write_held(self, before_ns: int | None = None) -> None:
        """Write the held instants older than ``before_ns`` (all when None), in time order."""
        for log_ns in sorted(t for t in self._held if before_ns is None or t < before_ns):
            for topic, sequence, data in sorted(self._held.pop(log_ns)):
                self._writer.write(topic, data, log_ns, log_ns, sequence)

    def _drain(self) -> None:
        """Take every message already queued on every recorded topic.

        At the graph's ~10 k messages/s the executor's cost per callback (rebuilding the
        wait set) dominates; taking the queued burst here, as the executor itself does
        (``handle.take_message``), serves it with one wake-up.
        """
        for topic, subscription in list(self._recorded.items()):
            for _ in range(DRAIN_MAX_PER_TOPIC):
                if self._failed:
                    return
                try:
                    with subscription.handle:
                        taken = subscription.handle.take_message(subscription.msg_type, True)
                except InvalidHandle:
                    break
                if taken is None:
                    break
                self._on_message(topic, taken[0], taken[1])

    def _on_flush_timer(self) -> None:
        if self._failed:
            return
        try:
            if self._held:
                self._write_held()
            self._writer.maybe_flush()
        except BagError as exc:
            self._fail(exc)

    def _fail(self, exc: BagError) -> None:
        """Stop recording after a write error; the node (and its executor) keep running."""
        self._failed = True
        self._writer.abort()
        for subscription in self._recorded.values():
            self.destroy_subscription(subscription)
        self._recorded.clear()
        self.get_logger().error(
            f'recording stopped: {exc}. What was written so far can be recovered with '
            f'`smc-stewart bag recover {self._writer.path}`'
        )

    @property
    def failed(self) -> bool:
        return self._failed

    def close(self) -> None:
        """Write what is buffered, finish the bag and write ``metadata.yaml`` (idempotent)."""
        if self._failed:
            return
        try:
            # Messages that reached the middleware before the stop belong to the recording.
            self._drain()
        except RuntimeError as exc:  # rclpy's RCLError once the context is shut down
            self.get_logger().debug(f'no final drain: {exc}')
        try:
            if self._held:
                self._write_held()
            self._writer.close()
        except BagError as exc:
            self._fail(exc)
            return
        self.get_logger().info(
            f'bag closed: {self._writer.path} ({self._writer.message_count} messages, '
            f'{len(self._writer.files)} file(s))'
        )


def run_recorder(
    output_dir: str,
    topics: Sequence[str] = (),
    *,
    ros_args: Sequence[str] = (),
    params_files: Sequence[str] = (),
    use_sim_time: bool = False,
    duration_s: float | None = None,
    extra: dict[str, Any] | None = None,
) -> int:
    """Record until Ctrl-C / SIGTERM (or ``duration_s`` of steady time); return an exit code."""
    _init(['smc-stewart', *ros_args])
    overrides = [
        Parameter('output_dir', Parameter.Type.STRING, str(output_dir)),
        Parameter('use_sim_time', Parameter.Type.BOOL, use_sim_time),
    ]
    if topics:
        overrides.append(Parameter('topics', Parameter.Type.STRING_ARRAY, list(topics)))
    for name, value in (extra or {}).items():
        overrides.append(Parameter(name, value=value))
    return _run(lambda: RecorderNode(overrides, params_files), duration_s)


def _init(args: Sequence[str]) -> None:
    """``rclpy.init`` without rclpy's signal handlers: :func:`_run` handles SIGINT/SIGTERM.

    rclpy's handlers shut the context down at once, and the messages already queued in the
    middleware could then no longer be taken: the end of a recording would depend on when
    the signal came. Here the signal only ends the spin; the bag is closed after a last
    drain with the context still valid.
    """
    rclpy.init(args=list(args), signal_handler_options=SignalHandlerOptions.NO)


class _StopOnSignals:
    """SIGINT and SIGTERM set ``stop`` (main thread only); the previous handlers come back."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.stop = threading.Event()
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> _StopOnSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, lambda *_: self.stop.set())
        return self

    def __exit__(self, *exc_info) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def _run(make_node, duration_s: float | None = None) -> int:
    """Spin a recorder until Ctrl-C / SIGTERM (or ``duration_s``), close the bag, exit code.

    The signal handlers stay in place until the bag is closed: a second Ctrl-C or SIGTERM
    while the last messages are drained and the summary written is ignored, not a
    KeyboardInterrupt (or a kill) that would leave the file without its summary.
    """
    node = None
    executor = TickExecutor()
    with _StopOnSignals() as signals:
        try:
            node = make_node()
            executor.add_node(node)
            deadline = None if duration_s is None else time.monotonic() + duration_s
            while (
                rclpy.ok()
                and not signals.stop.is_set()
                and (deadline is None or time.monotonic() < deadline)
            ):
                executor.spin_once(timeout_sec=0.1)
        except (BagError, ConfigError) as exc:
            print(f'recorder: {exc}', file=sys.stderr)
            return 1
        finally:
            if node is not None:
                executor.remove_node(node)
                node.close()
            with bounded_teardown():  # the bag is closed: only the middleware is left
                if node is not None:
                    node.destroy_node()
                executor.shutdown()
                rclpy.try_shutdown()
    return 1 if node is not None and node.failed else 0


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run smc_stewart recorder --ros-args -p output_dir:=OUT [-p topics:=[...]]``."""
    args = parse_node_args(
        'recorder',
        'Record topics (parameter topics, empty: all, discovered while running) into the '
        'rosbag2 MCAP bag directory output_dir. Parameters: config/bag.yaml (bag.*); '
        'SIGINT/SIGTERM close the bag. Example: --ros-args -p output_dir:=run1 '
        '-p topics:="[\'/limbs/state\']"',
        argv,
    )
    _init(args)
    return _run(RecorderNode)


if __name__ == '__main__':
    sys.exit(main())
