"""Entry point for a ROS executable whose node has not landed yet.

It parses ``--help`` and ``--ros-args ...`` like the real node will and exits cleanly with a
plain message, so ``ros2 run smc_stewart <exe>`` never shows a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from smc_stewart.cli import split_ros_args


def pending_main(executable: str, summary: str, issue: int, argv: Sequence[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    app_args, _ros_args = split_ros_args(argv)
    parser = argparse.ArgumentParser(prog=executable, description=summary)
    parser.parse_args(app_args)
    print(
        f'{executable}: not yet available in this version (planned in issue {issue}).',
        file=sys.stderr,
    )
    return 2
