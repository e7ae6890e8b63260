"""Test helper process: republishes every std_msgs/String from /smc_test/ping on /smc_test/pong."""

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import String


class Echo(Node):
    def __init__(self):
        super().__init__('smc_test_echo')
        self._pub = self.create_publisher(String, '/smc_test/pong', 10)
        self.create_subscription(String, '/smc_test/ping', self._on_ping, 10)

    def _on_ping(self, msg: String) -> None:
        self._pub.publish(String(data=f'echo:{msg.data}'))


def main():
    rclpy.init()
    node = Echo()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
