"""The ``limb_controller`` ROS executable.

It runs the dual-stage SMC with disturbance observers for one limb.
"""

import sys

from smc_stewart.nodes._pending import pending_main


def main(argv=None) -> int:
    summary = 'dual-stage SMC with disturbance observers for one limb'
    return pending_main('limb_controller', summary, 5, argv)


if __name__ == '__main__':
    sys.exit(main())
