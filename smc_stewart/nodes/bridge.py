"""The ``bridge`` ROS executable: simulated limb plants or CANopen drives."""

import sys

from smc_stewart.nodes._pending import pending_main


def main(argv=None) -> int:
    return pending_main('bridge', 'simulated limb plants or CANopen drives', 5, argv)


if __name__ == '__main__':
    sys.exit(main())
