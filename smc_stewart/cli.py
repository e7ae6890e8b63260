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
COMMAND_MODULES: list[str] = ['bag', 'kinematics', 'graph', 'demo', 'design', 'verify']

# Verbs of the contract (ARCHITECTURE.md section 3) whose implementation has not landed yet:
# verb -> (one-line help, the issue that delivers it). They are listed in --help and say so
# plainly when called, with exit code 2, instead of pretending to work.
PLANNED_VERBS: dict[str, tuple[str, int]] = {
    'bench': ('real-time rate and tracking benchmarks', 7),
}


def _planned(verb: str, issue: int):
    def run(_args: argparse.Namespace) -> int:
        print(
            f'smc-stewart {verb}: not yet available in this version (planned in issue {issue}).',
            file=sys.stderr,
        )
        return 2

    return run


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser: every registered verb plus the planned ones."""
    parser = argparse.ArgumentParser(
        prog='smc-stewart',
        description='Sliding-mode control of a dual-stage 6-dof Stewart platform (ROS 2 Jazzy).',
    )
    parser.add_argument('--version', action='version', version=f'smc-stewart {__version__}')
    subparsers = parser.add_subparsers(dest='verb', metavar='VERB')
    for name in COMMAND_MODULES:
        importlib.import_module(f'smc_stewart.commands.{name}').register(subparsers)
    for verb, (help_text, issue) in PLANNED_VERBS.items():
        if verb in subparsers.choices:
            continue
        sub = subparsers.add_parser(verb, help=f'{help_text} [not yet available]')
        sub.add_argument('rest', nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        sub.set_defaults(func=_planned(verb, issue))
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
