"""The ``trajectory`` ROS executable.

It turns pose setpoints into limb references (inverse kinematics).
"""

import sys

from smc_stewart.nodes._pending import pending_main


def main(argv=None) -> int:
    summary = 'turns pose setpoints into limb references (inverse kinematics)'
    return pending_main('trajectory', summary, 5, argv)


if __name__ == '__main__':
    sys.exit(main())
