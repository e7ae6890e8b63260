"""``send_pose`` / ``smc-stewart send-pose``: publish one pose setpoint, wait for the verdict.

Exit code 0 when the trajectory node accepted the setpoint, 1 when it refused it (the reason
is printed), 3 when no trajectory node answered in time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from smc_stewart.interfaces import BASE_FRAME, NS_PER_S

POSITION_MATCH_M = 1e-12
EXIT_ACCEPTED, EXIT_REJECTED, EXIT_NO_ANSWER = 0, 1, 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        'values',
        nargs='+',
        type=float,
        metavar='X Y Z [ROLL PITCH YAW]',
        help='absolute platform pose in frame base: position (m) and REP-103 roll, pitch, yaw '
        '(rad); the orientation may be given with --quat or --zyz instead',
    )
    parser.add_argument('--quat', nargs=4, type=float, metavar=('QX', 'QY', 'QZ', 'QW'))
    parser.add_argument(
        '--zyz', action='store_true', help='the three angles are the thesis ZYZ Euler angles (6.35)'
    )
    parser.add_argument(
        '--at', type=float, default=0.0, metavar='S',
        help="start time on the graph's clock (s); default 0 = now",
    )  # fmt: skip
    parser.add_argument(
        '--frame', default=BASE_FRAME, help=f'frame_id of the setpoint ({BASE_FRAME})'
    )
    parser.add_argument(
        '--timeout', type=float, default=10.0, metavar='S',
        help='seconds to wait for a trajectory node and its verdict',
    )  # fmt: skip


def quaternion_of(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), quaternion xyzw (4,)) from the parsed command line."""
    from smc_stewart.core import rotations

    values = list(args.values)
    if args.quat is not None:
        if len(values) != 3:
            raise SystemExit('send-pose: with --quat give only X Y Z')
        return np.array(values), np.array(args.quat)
    if len(values) not in (3, 6):
        raise SystemExit('send-pose: give X Y Z ROLL PITCH YAW (or X Y Z --quat QX QY QZ QW)')
    angles = np.array(values[3:] if len(values) == 6 else [0.0, 0.0, 0.0])
    if args.zyz:
        quaternion = rotations.matrix_to_quaternion(rotations.zyz_to_matrix(angles))
    else:
        quaternion = rotations.rpy_to_quaternion(angles)
    return np.array(values[:3]), quaternion


def send(args: argparse.Namespace, ros_args: list[str]) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from geometry_msgs.msg import PoseStamped

    from smc_stewart.nodes import messages as m

    position, quaternion = quaternion_of(args)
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
    from smc_stewart.cli import split_ros_args

    argv = list(sys.argv[1:] if argv is None else argv)
    app, ros = split_ros_args(argv)
    parser = argparse.ArgumentParser(
        prog='send_pose', description='Publish one pose setpoint and wait for the verdict.'
    )
    add_arguments(parser)
    return send(parser.parse_args(app), ros)


if __name__ == '__main__':
    sys.exit(main())
