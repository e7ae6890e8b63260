"""CPU per delivered message: rclpy's SingleThreadedExecutor and EventsExecutor against ours.

Usage: ``.venv/bin/python tools/perf/bench_executor.py [--messages N]`` (set ``ROS_DOMAIN_ID``
to a free domain). One process, two nodes over DDS: a publisher, and a subscriber shaped
like a limb controller (two subscriptions, a diagnostics timer, the parameter services every
node has). Each round publishes one JointState and spins until it has been delivered;
printed: the median over 5 repetitions of process CPU time per round (publish + wait +
take + callback), for each executor (``SingleThreadedExecutor``, rclpy's experimental
``EventsExecutor``, spun from the main thread, and our ``TickExecutor``), and their ratios to
ours. CPU time, so the machine's other load inflates the figures less than wall time would.
"""

from __future__ import annotations

import argparse
import statistics
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState

from smc_stewart.nodes.tick_executor import TickExecutor


def cpu_us_per_message(executor, publisher, received: list, messages: int) -> float:
    msg = JointState()
    msg.name = [f'limb_{i}' for i in range(12)]
    msg.position = [0.0] * 12
    start = time.process_time()
    for _ in range(messages):
        count = len(received)
        publisher.publish(msg)
        while len(received) == count:
            if isinstance(executor, TickExecutor):
                executor.spin_once()
            else:
                executor.spin_once(timeout_sec=1.0)
    return (time.process_time() - start) / messages * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--messages', type=int, default=2000)
    args = parser.parse_args()
    rclpy.init()
    results: dict[str, list[float]] = {'single_threaded': [], 'events': [], 'tick': []}
    make = {
        'single_threaded': SingleThreadedExecutor,
        'events': EventsExecutor,
        'tick': TickExecutor,
    }
    for _ in range(5):
        for name in results:
            sender = rclpy.create_node('bench_executor_pub')
            receiver = rclpy.create_node('bench_executor_sub')
            publisher = sender.create_publisher(JointState, '/bench_executor', 10)
            received: list = []
            receiver.create_subscription(JointState, '/bench_executor', received.append, 10)
            receiver.create_subscription(JointState, '/bench_executor_other', print, 10)
            receiver.create_timer(0.5, lambda: None)
            executor = make[name]()
            executor.add_node(receiver)
            while publisher.get_subscription_count() < 1:
                time.sleep(0.01)
            cpu_us_per_message(executor, publisher, received, 50)  # warm-up
            results[name].append(cpu_us_per_message(executor, publisher, received, args.messages))
            executor.shutdown()
            receiver.destroy_node()
            sender.destroy_node()
    medians = {name: statistics.median(values) for name, values in results.items()}
    tick = medians['tick']
    for name, label in (('single_threaded', 'SingleThreadedExecutor'),
                        ('events', 'EventsExecutor'), ('tick', 'TickExecutor')):  # fmt: skip
        print(f'{label + ":":24s}{medians[name]:7.1f} us CPU per message (median of 5), '
              f'{medians[name] / tick:5.2f}x ours')  # fmt: skip
    rclpy.shutdown()


if __name__ == '__main__':
    main()
