"""``send_pose`` / ``smc-stewart send-pose``: publish one pose setpoint, wait for the verdict.

One pose per call, ``X Y Z [ROLL PITCH YAW]`` as for ``ik`` (:mod:`smc_stewart.core.pose_args`):
the trajectory node takes one PoseStamped per setpoint (a new one re-plans from the current
reference), so a sequence is several calls, each with its ``--at`` start time.

Exit code 0 when the trajectory node accepted the setpoint, 1 when it refused it (the reason
is printed), 2 for arguments outside the grammar (no ROS contact), 3 when no trajectory node
answered in time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from smc_stewart.core.pose_args import PoseArgumentError, add_pose_arguments, pose_from_args
from smc_stewart.interfaces import BASE_FRAME, NS_PER_S

POSITION_MATCH_M = 1e-12
EXIT_ACCEPTED, EXIT_REJECTED, EXIT_INVALID, EXIT_NO_ANSWER = 0, 1, 2, 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """One pose (:mod:`smc_stewart.core.pose_args`, the grammar of ``ik``) and the options."""
    add_pose_arguments(parser)
    parser.add_argument(
        '--at', type=float, default=0.0, metavar='S',
        help="start time on the graph's clock (s); default 0 = now",
    )  # fmt: skip
    parser.add_argument('--frame', default=BASE_FRAME, help='frame_id of the setpoint')
    parser.add_argument(
        '--timeout', type=float, default=10.0, metavar='S',
        help='seconds to wait for a trajectory node and its verdict',
    )  # fmt: skip


def quaternion_of(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), quaternion xyzw (4,)) from the parsed command line.

    Raises PoseArgumentError (a ValueError naming the argument) for a pose outside the
    grammar; a ``--quat`` quaternion is passed on as given, for the trajectory node to judge.
    """
    pose = pose_from_args(args)
    return pose.position_m, pose.quaternion_xyzw()


def send(args: argparse.Namespace, ros_args: list[str]) -> int:
    try:
        position, quaternion = quaternion_of(args)
    except PoseArgumentError as exc:  # refused before any ROS contact
        print(f'send-pose: {exc}', file=sys.stderr)
        return EXIT_INVALID

    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from geometry_msgs.msg import PoseStamped

    from smc_stewart.nodes import messages as m

    rclpy.init(args=['send_pose', *ros_args])
    node = rclpy.create_node(f'send_pose_{int(time.time() * 1e3) % 1_000_000}')
    verdicts: list[DiagnosticStatus] = []
    node.create_subscription(DiagnosticStatus, m.SETPOINT_STATUS, verdicts.append, m.SETPOINT_QOS)
    pub = node.create_publisher(PoseStamped, m.POSE_SETPOINT, m.SETPOINT_QOS)
    deadline = time.monotonic() + args.timeout
    try:
        while time.monotonic() < deadline and not (
            pub.get_subscription_count() > 0 and node.count_publishers(m.SETPOINT_STATUS) > 0
        ):
            rclpy.spin_once(node, timeout_sec=0.05)
        if pub.get_subscription_count() == 0:
            print(
                f'send-pose: no trajectory node subscribes to {m.POSE_SETPOINT} '
                f'(waited {args.timeout:g} s)',
                file=sys.stderr,
            )
            return EXIT_NO_ANSWER
        time.sleep(0.2)  # let the verdict subscription match on the trajectory's side too
        msg = PoseStamped()
        stamp_ns = int(round(args.at * NS_PER_S))
        m.fill_pose(msg, position, quaternion, stamp_ns)
        msg.header.frame_id = args.frame
        pub.publish(msg)
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
            for status in verdicts:
                values = {kv.key: kv.value for kv in status.values}
                try:
                    same = int(values.get('stamp_ns', '-1')) == stamp_ns and np.allclose(
                        json.loads(values.get('position_m', '[]')), position,
                        rtol=0.0, atol=POSITION_MATCH_M, equal_nan=True,
                    )  # fmt: skip
                except (ValueError, TypeError):
                    same = False
                if not same:
                    continue
                if values.get('accepted') == 'True':
                    print(f'accepted: {status.message}')
                    return EXIT_ACCEPTED
                print(f'rejected: {status.message}', file=sys.stderr)
                return EXIT_REJECTED
            verdicts.clear()
        print(f'send-pose: no verdict within {args.timeout:g} s', file=sys.stderr)
        return EXIT_NO_ANSWER
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv=None) -> int:
    from smc_stewart.cli import CommandParser, split_ros_args

    argv = list(sys.argv[1:] if argv is None else argv)
    app, ros = split_ros_args(argv)
    parser = CommandParser(
        prog='send_pose', description='Publish one pose setpoint and wait for the verdict.'
    )
    add_arguments(parser)
    return send(parser.parse_args(app), ros)


if __name__ == '__main__':
    sys.exit(main())
