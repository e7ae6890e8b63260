"""The ``player`` node: replay a rosbag2 MCAP bag with its original timing and QoS.

Wraps a :class:`smc_stewart.bag.reader.BagReader` and the pure schedule of
:func:`smc_stewart.bag.replay.playback_schedule`. One publisher per topic, with the QoS
the recorded publishers offered (reliability and durability; keep-last history of
``bag.playback_depth``); messages are republished as the recorded CDR bytes, each at its
due time on the steady clock (scaled by ``rate``). With ``clock`` the node also publishes
``/clock`` carrying the bag's log time, so ``use_sim_time`` consumers follow the replay.

Replaying only ``/platform/pose_setpoint`` into a live graph re-runs an experiment.

The schedule runs in a worker thread that waits on an event (so stopping is immediate);
the executor keeps spinning in the main thread. Parameters: ``bag_path``, ``rate``,
``loop``, ``topics``, ``start_offset_s``, ``clock``, ``wait_for_subscribers`` and the
``bag.*`` keys of config/bag.yaml.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import ROSInterruptException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.qos import rclpy_qos_from_dicts
from smc_stewart.bag.reader import BagReader
from smc_stewart.bag.replay import PlaybackOptions, playback_schedule
from smc_stewart.core.params import ConfigError, load_params
from smc_stewart.interfaces import CLOCK, NS_PER_S, ns_to_sec_nanosec
from smc_stewart.nodes.common import check_overrides, init_ros, parse_node_args
from smc_stewart.nodes.recorder import message_class

__all__ = ['PlayerNode', 'main', 'run_player']

NODE_NAME = 'player'
SUBSCRIBER_POLL_S = 0.05  # seconds between subscription-count checks
ACKNOWLEDGE_TIMEOUT_S = 5.0  # at the end, wait this long for reliable subscribers to confirm


class PlayerNode(Node):
    """Republishes a bag; :attr:`done` turns true after the last message (without loop)."""

    def __init__(
        self,
        parameter_overrides: list[Parameter] | None = None,
        params_files: Sequence[str] = (),
    ) -> None:
        super().__init__(NODE_NAME, parameter_overrides=parameter_overrides or [])
        defaults = load_params(('bag',), params_files, node_name=NODE_NAME)
        bag_path = self.declare_parameter('bag_path', '').value
        values = {n: self.declare_parameter(n, v).value for n, v in defaults.items()}
        topics = self.declare_parameter('topics', Parameter.Type.STRING_ARRAY).value or []
        self.options = PlaybackOptions.from_params(
            values,
            rate=float(self.declare_parameter('rate', 1.0).value),
            loop=bool(self.declare_parameter('loop', False).value),
            topics=tuple(t for t in topics if t),
            start_offset_s=float(self.declare_parameter('start_offset_s', 0.0).value),
            clock=bool(self.declare_parameter('clock', False).value),
            wait_for_subscribers=bool(self.declare_parameter('wait_for_subscribers', False).value),
        )
        check_overrides(self)
        if not bag_path:
            raise ConfigError("parameter 'bag_path' is empty: which bag should be played?")
        self._reader = BagReader(bag_path)
        unknown = [t for t in self.options.topics if t not in self._reader.topics]
        if unknown:
            raise BagError(
                f'topic(s) {unknown} not in {bag_path}; it has {sorted(self._reader.topics)}'
            )
        selected = self.options.topics or tuple(self._reader.topics)
        self._publishers_by_topic: dict[str, Any] = {}
        for topic in selected:
            info = self._reader.topics[topic]
            qos = rclpy_qos_from_dicts(info.qos_profiles, self.options.depth)
            self._publishers_by_topic[topic] = self.create_publisher(
                message_class(info.type_name), topic, qos
            )
        self._clock_pub = None
        self._clock_msg_type = None
        if self.options.clock:
            from rosgraph_msgs.msg import Clock as ClockMsg

            self._clock_msg_type = ClockMsg
            self._clock_pub = self.create_publisher(ClockMsg, CLOCK, QoSProfile(depth=10))
        self.published = 0
        self.done = False
        self.error: BagError | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play, name='player', daemon=True)
        self.get_logger().info(
            f'playing {bag_path}: {len(selected)} topic(s), rate {self.options.rate}, '
            f'{"looping" if self.options.loop else "once"}'
            f'{", publishing /clock" if self._clock_pub else ""}'
        )
        self._thread.start()

    def _publish_clock(self, stamp_ns: int) -> None:
        msg = self._clock_msg_type()
        msg.clock.sec, msg.clock.nanosec = ns_to_sec_nanosec(stamp_ns)
        self._clock_pub.publish(msg)

    def _wait_for_subscribers(self) -> bool:
        """Until every replay publisher is matched (or the timeout); False if stopped."""
        deadline = time.monotonic() + self.options.wait_timeout_s
        while time.monotonic() < deadline:
            waiting = [t for t, p in self._publishers_by_topic.items()
                       if p.get_subscription_count() == 0]  # fmt: skip
            if not waiting:
                return True
            if self._stop.wait(SUBSCRIBER_POLL_S):
                return False
        self.get_logger().warning(
            f'no subscriber after {self.options.wait_timeout_s} s on {waiting}: playing anyway'
        )
        return True

    def _play(self) -> None:
        if self.options.wait_for_subscribers and not self._wait_for_subscribers():
            return
        if self._stop.wait(self.options.delay_s):
            return
        clock_period_ns = int(NS_PER_S / self.options.clock_rate_hz)
        last_clock_ns: int | None = None
        start = time.monotonic()
        try:
            for due_s, message in playback_schedule(self._reader, self.options):
                wait_s = start + due_s - time.monotonic()
                if wait_s > 0.0 and self._stop.wait(wait_s):
                    return
                if self._stop.is_set():
                    return
                if self._clock_pub is not None and (
                    last_clock_ns is None
                    or message.log_time_ns - last_clock_ns >= clock_period_ns
                    or message.log_time_ns < last_clock_ns
                ):
                    self._publish_clock(message.log_time_ns)
                    last_clock_ns = message.log_time_ns
                self._publishers_by_topic[message.topic].publish(message.data)
                self.published += 1
        except BagError as exc:
            self.error = exc
            self.get_logger().error(f'playback stopped: {exc}')
        except (ROSInterruptException, RuntimeError) as exc:
            # The context was shut down (SIGTERM) while a message was being published.
            self.get_logger().debug(f'playback interrupted: {exc}')
            return
        else:
            self._wait_until_delivered()
        finally:
            self.done = True
        self.get_logger().info(f'playback finished: {self.published} messages')

    def _wait_until_delivered(self) -> None:
        """Before the node goes away, until every reliable subscriber has acknowledged the
        last messages (a message still in retransmission would be lost with the process)."""
        timeout = Duration(seconds=ACKNOWLEDGE_TIMEOUT_S)
        for topic, publisher in self._publishers_by_topic.items():
            if not publisher.wait_for_all_acked(timeout):
                self.get_logger().warning(
                    f'{topic}: not every subscriber confirmed the last messages within '
                    f'{ACKNOWLEDGE_TIMEOUT_S} s'
                )

    def stop(self) -> None:
        """Stop the playback thread and wait for it."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)


def _spin_until_done(node: PlayerNode) -> None:
    while rclpy.ok() and not node.done:
        rclpy.spin_once(node, timeout_sec=0.05)


def run_player(
    bag: str,
    *,
    rate: float = 1.0,
    loop: bool = False,
    topics: Sequence[str] = (),
    start_offset_s: float = 0.0,
    clock: bool = False,
    delay_s: float | None = None,
    wait_for_subscribers: bool = False,
    ros_args: Sequence[str] = (),
    params_files: Sequence[str] = (),
) -> int:
    """Play a bag until it ends (or Ctrl-C / SIGTERM); return an exit code."""
    if not init_ros(['smc-stewart', *ros_args]):
        return 0
    overrides = [
        Parameter('bag_path', Parameter.Type.STRING, str(bag)),
        Parameter('rate', Parameter.Type.DOUBLE, float(rate)),
        Parameter('loop', Parameter.Type.BOOL, bool(loop)),
        Parameter('start_offset_s', Parameter.Type.DOUBLE, float(start_offset_s)),
        Parameter('clock', Parameter.Type.BOOL, bool(clock)),
        Parameter('wait_for_subscribers', Parameter.Type.BOOL, bool(wait_for_subscribers)),
    ]
    if topics:
        overrides.append(Parameter('topics', Parameter.Type.STRING_ARRAY, list(topics)))
    if delay_s is not None:
        overrides.append(Parameter('bag.playback_delay_s', Parameter.Type.DOUBLE, float(delay_s)))
    return _run(lambda: PlayerNode(overrides, params_files))


def _run(make_node) -> int:
    node = None
    try:
        node = make_node()
        _spin_until_done(node)
    except ExternalShutdownException:  # Ctrl-C / SIGTERM (common.init_ros)
        pass
    except RuntimeError:
        if rclpy.ok():
            raise
        # Ctrl-C / SIGTERM shut the context down while a callback used it (RCLError): a stop.
    except (BagError, ConfigError) as exc:
        print(f'player: {exc}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
    return 1 if node is not None and node.error is not None else 0


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run smc_stewart player --ros-args -p bag_path:=BAG [-p rate:=2.0 ...]``."""
    args = parse_node_args(
        'player',
        'Replay the rosbag2 MCAP bag bag_path with its original timing and QoS. Parameters: '
        'rate, loop, topics, start_offset_s, clock (publish /clock), wait_for_subscribers, '
        'config/bag.yaml (bag.playback_*). Example: --ros-args -p bag_path:=run1 -p rate:=2.0',
        argv,
    )
    if not init_ros(args):
        return 0
    return _run(PlayerNode)


if __name__ == '__main__':
    sys.exit(main())
