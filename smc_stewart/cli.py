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
import copy
import importlib
import re
import sys
from collections.abc import Sequence

from smc_stewart import __version__

_MENTIONS_DEFAULT = re.compile(r'\bdefault\b', re.IGNORECASE)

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


class HelpFormatter(argparse.HelpFormatter):
    """Help that shows each option's default, and ``[A B C]`` for an all-or-none positional.

    ``(default: X)`` is added where a default is set and says something: not for ``None``,
    ``False`` (a flag) or an empty list (a repeatable option), nor where the help text
    already speaks of its default. A positional with a ``usage_metavar`` attribute (see
    :mod:`smc_stewart.core.pose_args`) shows that in the usage line.
    """

    @staticmethod
    def _shows_default(action: argparse.Action) -> bool:
        default = action.default
        return not (
            default is None
            or default is False
            or default is argparse.SUPPRESS
            or action.help is argparse.SUPPRESS
            or (isinstance(default, (list, tuple)) and not default)
            or not (action.option_strings or action.nargs in (argparse.OPTIONAL, '*'))
        )

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ''
        if (
            not self._shows_default(action)
            or '%(default)' in text
            or _MENTIONS_DEFAULT.search(text)
        ):
            return text
        return f'{text} (default: %(default)s)'

    def _format_action(self, action: argparse.Action) -> str:
        if not action.help and self._shows_default(action):  # no help text, but a default
            action = copy.copy(action)
            action.help = '(default: %(default)s)'
        return super()._format_action(action)

    def _format_args(self, action: argparse.Action, default_metavar: str) -> str:
        usage = getattr(action, 'usage_metavar', None)
        return usage if usage else super()._format_args(action, default_metavar)


class CommandParser(argparse.ArgumentParser):
    """``ArgumentParser`` whose help is formatted by :class:`HelpFormatter` unless told otherwise.

    Used for the umbrella command, so every verb's subparser (and theirs) inherits it.
    """

    def __init__(self, *args, formatter_class=HelpFormatter, **kwargs) -> None:
        super().__init__(*args, formatter_class=formatter_class, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser: every registered verb."""
    parser = CommandParser(
        prog='smc-stewart',
        description='Sliding-mode control of a dual-stage 6-dof Stewart platform (ROS 2 Jazzy).',
    )
    parser.add_argument('--version', action='version', version=f'smc-stewart {__version__}')
    # parser_class: every verb's parser (and a verb's own subparsers) shows its defaults.
    subparsers = parser.add_subparsers(dest='verb', metavar='VERB', parser_class=CommandParser)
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
