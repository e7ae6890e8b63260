"""The ``player`` ROS executable: replay a rosbag2 MCAP bag."""

import sys

from smc_stewart.nodes._pending import pending_main


def main(argv=None) -> int:
    return pending_main('player', 'replay a rosbag2 MCAP bag', 6, argv)


if __name__ == '__main__':
    sys.exit(main())
