"""The umbrella ``smc-stewart`` command.

Each group of verbs lives in its own module under :mod:`smc_stewart.commands` and exposes
``register(subparsers)``; this file only assembles them. Command modules import their heavy
dependencies (rclpy, matplotlib, python-control) inside the verb functions, so ``--help``
and the kinematics verbs start fast.

ROS arguments (``--ros-args ...``) are stripped before argparse sees the command line and
are handed to rclpy by the verbs that start nodes.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from smc_stewart import __version__

# Modules under smc_stewart.commands that provide verbs (each has ``register(subparsers)``).
COMMAND_MODULES: list[str] = [
    'bag',
    'kinematics',
    'graph',
    'operator',
    'demo',
    'design',
    'verify',
    'bench',
]


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser: every registered verb."""
    parser = argparse.ArgumentParser(
        prog='smc-stewart',
        description='Sliding-mode control of a dual-stage 6-dof Stewart platform (ROS 2 Jazzy).',
    )
    parser.add_argument('--version', action='version', version=f'smc-stewart {__version__}')
    subparsers = parser.add_subparsers(dest='verb', metavar='VERB')
    for name in COMMAND_MODULES:
        importlib.import_module(f'smc_stewart.commands.{name}').register(subparsers)
    return parser


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``argv`` into (application args, ROS args incl. the ``--ros-args`` markers).

    Same rule as ``rclpy.utilities.remove_ros_args`` but without importing rclpy: everything
    from ``--ros-args`` up to ``--`` (or the end) belongs to ROS.
    """
    app: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
            ros.append(arg)
        elif inside and arg == '--':
            inside = False
            ros.append(arg)
        elif inside:
            ros.append(arg)
        else:
            app.append(arg)
    return app, ros


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``smc-stewart`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    app_args, ros_args = split_ros_args(argv)
    parser = build_parser()
    args = parser.parse_args(app_args)
    args.ros_args = ros_args
    if not getattr(args, 'func', None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
