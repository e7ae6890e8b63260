"""Test helper process: pings /smc_test/ping until N echoes came back, prints a JSON summary."""

import json
import sys
import time

import rclpy
from rclpy.node import Node
from std_msgs.msg import String

WANTED = int(sys.argv[1]) if len(sys.argv) > 1 else 10
TIMEOUT_S = float(sys.argv[2]) if len(sys.argv) > 2 else 20.0


def main():
    rclpy.init()
    node = Node('smc_test_ping')
    replies: list[str] = []
    node.create_subscription(String, '/smc_test/pong', lambda m: replies.append(m.data), 10)
    pub = node.create_publisher(String, '/smc_test/ping', 10)
    sent = 0
    deadline = time.monotonic() + TIMEOUT_S
    next_send = 0.0
    while len(set(replies)) < WANTED and time.monotonic() < deadline:
        now = time.monotonic()
        if now >= next_send:
            pub.publish(String(data=str(sent)))
            sent += 1
            next_send = now + 0.05
        rclpy.spin_once(node, timeout_sec=0.01)
    print(json.dumps({'sent': sent, 'replies': sorted(set(replies))}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if len(set(replies)) >= WANTED else 1


if __name__ == '__main__':
    sys.exit(main())
