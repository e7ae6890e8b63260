"""The ``send_pose`` ROS executable: publish one pose setpoint and wait for acceptance."""

import sys

from smc_stewart.nodes._pending import pending_main


def main(argv=None) -> int:
    return pending_main('send_pose', 'publish one pose setpoint and wait for acceptance', 5, argv)


if __name__ == '__main__':
    sys.exit(main())
