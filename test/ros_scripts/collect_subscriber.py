"""Test helper process: collects every message of one JointState topic; prints them on SIGINT.

Usage: collect_subscriber.py TOPIC [--depth N]

Subscribes raw (RELIABLE, KEEP_LAST depth N, default 1000) and, when stopped with SIGINT or
SIGTERM, prints one JSON object ``{"positions": [first position of every message, in the
order received]}``.
"""

import argparse
import json
import signal
import sys

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('topic')
    parser.add_argument('--depth', type=int, default=1000)
    args = parser.parse_args()
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(1))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('collect_subscriber')
    positions: list[float] = []

    def on_message(data: bytes) -> None:
        msg = deserialize_message(data, JointState)
        positions.append(float(msg.position[0]) if len(msg.position) else float('nan'))

    qos = QoSProfile(depth=args.depth, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(JointState, args.topic, on_message, qos, raw=True)
    print('subscribed', flush=True)
    while not stop:
        rclpy.spin_once(node, timeout_sec=0.05)
    for _ in range(100):  # what already arrived
        rclpy.spin_once(node, timeout_sec=0.0)
    print(json.dumps({'positions': positions}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
