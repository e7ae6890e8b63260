"""Test helper process: publishes the contract topics the bag tools read, with counters.

Usage: bag_publisher.py [--rate HZ] [--count N] [--late-topic-after-s S] [--sim-clock]

- ``/platform/pose_reference``, ``/platform/pose`` (PoseStamped; x = k * 1e-7 m, the
  measured pose lags by 2e-9 m), ``/limbs/reference`` (JointState limb_1..limb_6,
  position k * 1e-8 m), ``/limbs/state`` (limb_<i>_macro, limb_<i>_tip; tip = reference -
  i * 1e-9 m, so limb i has a tracking error of i nm), ``/diagnostics`` every 10th tick;
  ``/limbs/state`` is offered transient-local (depth 5), the rest volatile.
- ``--late-topic-after-s``: ``/late/topic`` (std_msgs/String) starts after S seconds.
- ``--sim-clock``: publishes ``/clock`` (t = k ms) before each tick's messages.
- ``--count``: stop after N ticks (default: run until stopped).
"""

import argparse
import sys
import time

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

TIP_ERROR_M = 1e-9


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('--rate', type=float, default=200.0)
    parser.add_argument('--count', type=int, default=0)
    parser.add_argument('--late-topic-after-s', type=float, default=-1.0)
    parser.add_argument('--sim-clock', action='store_true')
    args = parser.parse_args()
    rclpy.init()
    node = Node('bag_test_publisher')
    pose_ref = node.create_publisher(PoseStamped, '/platform/pose_reference', 10)
    pose = node.create_publisher(PoseStamped, '/platform/pose', 10)
    limbs_ref = node.create_publisher(JointState, '/limbs/reference', 10)
    state_qos = QoSProfile(depth=5, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    limbs_state = node.create_publisher(JointState, '/limbs/state', state_qos)
    diagnostics = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
    clock = node.create_publisher(Clock, '/clock', 10) if args.sim_clock else None
    late = None
    started = time.monotonic()
    k = 0

    def tick() -> None:
        nonlocal k, late
        k += 1
        if args.count and k > args.count:
            raise SystemExit(0)
        stamp = Time(sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
        if clock is not None:
            clock.publish(Clock(clock=stamp))
        ref = PoseStamped()
        ref.header.stamp = stamp
        ref.header.frame_id = 'base'
        ref.pose.position.x = k * 1e-7
        ref.pose.position.z = 0.3
        ref.pose.orientation.w = 1.0
        pose_ref.publish(ref)
        meas = PoseStamped()
        meas.header = ref.header
        meas.pose.position.x = k * 1e-7 - 2e-9
        meas.pose.position.z = 0.3
        meas.pose.orientation.w = 1.0
        pose.publish(meas)
        r = JointState()
        r.header = ref.header
        r.name = [f'limb_{i}' for i in range(1, 7)]
        r.position = [k * 1e-8] * 6
        limbs_ref.publish(r)
        s = JointState()
        s.header = ref.header
        s.name = [f'limb_{i}_{part}' for i in range(1, 7) for part in ('macro', 'tip')]
        s.position = [
            k * 1e-8 - (0.0 if part == 'macro' else i * TIP_ERROR_M)
            for i in range(1, 7)
            for part in ('macro', 'tip')
        ]
        limbs_state.publish(s)
        if k % 10 == 0:
            status = DiagnosticStatus(level=DiagnosticStatus.OK, name='bag_test', message='ok')
            status.values = [KeyValue(key='tick', value=str(k))]
            diagnostics.publish(DiagnosticArray(header=ref.header, status=[status]))
        if args.late_topic_after_s >= 0 and time.monotonic() - started > args.late_topic_after_s:
            if late is None:
                late = node.create_publisher(String, '/late/topic', 10)
            late.publish(String(data=str(k)))

    node.create_timer(1.0 / args.rate, tick)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException, SystemExit):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
