"""The ``recorder`` node: record topics into a rosbag2 MCAP bag (``smc-stewart record``).

Wraps one :class:`smc_stewart.bag.writer.BagWriter`. Subscriptions are raw (the CDR bytes
are written as received, nothing is deserialised), with a QoS adapted to the publishers'
offers as ``ros2 bag record`` does, and the offered QoS of every publisher is stored with
the topic. Log time is the node clock at reception (simulated time under
``use_sim_time``), publish time the middleware's source timestamp.

In a composed process with intra-process delivery (``composed --record DIR``), the
messages of the process's own publishers are taken where they are published (a tap of the
intra-process manager: no subscription queue, no callback per message), and the bag is
written by a child process (:mod:`smc_stewart.bag.recording_process`); its subscriptions then
carry only what publishers outside the process send. Log time and order:
:mod:`smc_stewart.bag.recording`.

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
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.qos import qos_dict_from_rclpy
from smc_stewart.bag.recording import Recording
from smc_stewart.bag.recording_process import RecordingProcess
from smc_stewart.bag.schemas import message_definition
from smc_stewart.bag.writer import WriterOptions
from smc_stewart.core.params import ConfigError, load_params, require_bool, require_float
from smc_stewart.core.params import require_int as _require_int
from smc_stewart.nodes import intra_process
from smc_stewart.nodes.common import (
    GraphNode,
    bounded_teardown,
    check_overrides,
    parse_node_args,
)
from smc_stewart.nodes.intra_process import DELIVERED_IN_PROCESS
from smc_stewart.nodes.tick_executor import TickExecutor

__all__ = ['RecorderNode', 'main', 'message_class', 'run_recorder']

NODE_NAME = 'recorder'
# Infrastructure topics left out of "all" (name them explicitly to record them).
EXCLUDED_BY_DEFAULT = frozenset({'/parameter_events', '/rosout'})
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
    recording_in_child_process : bool
        Write the bag in a child process (:class:`~smc_stewart.bag.recording_process.
        RecordingProcess`): for a recorder composed with the control loop, which then only
        hands the messages over.
    """

    def __init__(
        self,
        parameter_overrides: list[Parameter] | None = None,
        params_files: Sequence[str] = (),
        *,
        recording_in_child_process: bool = False,
    ) -> None:
        super().__init__(NODE_NAME, parameter_overrides=parameter_overrides or [])
        defaults = load_params(('bag',), params_files, node_name=NODE_NAME)
        output_dir = self.declare_parameter('output_dir', '').value
        topics = self.declare_parameter('topics', Parameter.Type.STRING_ARRAY).value or []
        values = _declare_bag_params(self, defaults)
        check_overrides(self)
        options = WriterOptions.from_params(values)
        self._discovery_period_s = require_float(
            values, 'bag.discovery_period_s', min_value=0.0, min_inclusive=False
        )
        self._depth = _require_int(values, 'bag.subscription_depth', min_value=1)
        self._deterministic = require_bool(values, 'bag.deterministic')
        if not output_dir:
            raise ConfigError("parameter 'output_dir' is empty: where should the bag go?")
        self._wanted = {t for t in topics if t}
        recording_class = RecordingProcess if recording_in_child_process else Recording
        self._recording = recording_class(
            output_dir,
            options,
            deterministic=self._deterministic,
            custom_data={'recorder': 'smc_stewart'},
        ).open()
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self._recorded: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._failed = False
        # Composed with intra-process delivery: this process's messages from the tap.
        self._manager = intra_process.manager_for(self.context)
        if self._manager is not None:
            self._manager.add_tap(self, self._on_local_message, self._recorded.__contains__)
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
        return self._recording.path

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
        try:
            self._recording.add_topic(topic, type_name, offered, type_hash=type_hash)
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
            if DELIVERED_IN_PROCESS not in info:  # through the middleware: take its burst
                self._drain()

        if self._manager is not None:
            # The tap has this process's messages: the subscription takes only what comes
            # from outside, so it must not join the intra-process delivery as well.
            subscription = Node.create_subscription(
                self, msg_type, topic, on_message, qos, raw=True
            )
        else:
            subscription = self.create_subscription(msg_type, topic, on_message, qos, raw=True)
        self._recorded[topic] = subscription
        if self._manager is not None and transient:
            for publisher, msg, info in self._manager.latched(topic):
                self._on_local_message(publisher, msg, info)  # as a late joiner gets them
        self.get_logger().info(f'recording {topic} [{type_name}] from {len(infos)} publisher(s)')

    # -- messages ------------------------------------------------------------------------
    def _receive_ns(self, topic: str, info: dict) -> int | None:
        """The receive time the recording needs for ``topic`` (node clock: simulated under
        ``use_sim_time``), read only when it is needed."""
        if not self._recording.needs_receive_time(topic):
            return None
        if self._sim_time:
            return self.get_clock().now().nanoseconds
        return info.get('received_timestamp') or time.time_ns()

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        """A message through the middleware."""
        if self._failed:
            return
        self.received += 1
        try:
            self._recording.record(
                topic,
                data,
                self._receive_ns(topic, info),
                info.get('source_timestamp'),
                info.get('publication_sequence_number') or 0,
            )
        except BagError as exc:
            self._fail(exc)

    def _on_local_message(self, publisher, msg, info: dict) -> None:
        """A message published in this process (the intra-process tap)."""
        topic = publisher.topic
        if self._failed or topic not in self._recorded:
            return
        self.received += 1
        try:
            self._recording.record(
                topic,
                msg if isinstance(msg, bytes) else serialize_message(msg),
                self._receive_ns(topic, info),
                info['source_timestamp'],
                info['publication_sequence_number'],
            )
        except BagError as exc:
            self._fail(exc)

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
            self._recording.flush_due()
        except BagError as exc:
            self._fail(exc)

    def _fail(self, exc: BagError) -> None:
        """Stop recording after a write error; the node (and its executor) keep running."""
        self._failed = True
        if self._manager is not None:
            self._manager.remove_tap(self)
        self._recording.abort()
        for subscription in self._recorded.values():
            self.destroy_subscription(subscription)
        self._recorded.clear()
        self.get_logger().error(
            f'recording stopped: {exc}. What was written so far can be recovered with '
            f'`smc-stewart bag recover {self._recording.path}`'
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
        if self._manager is not None:
            self._manager.remove_tap(self)
        try:
            self._recording.close()
        except BagError as exc:
            self._fail(exc)
            return
        self.get_logger().info(
            f'bag closed: {self._recording.path} ({self._recording.message_count} messages, '
            f'{len(self._recording.files)} file(s))'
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
