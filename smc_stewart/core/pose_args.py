"""The pose grammar of the command line, one for ``ik`` and ``send-pose``.

``X Y Z [ROLL PITCH YAW]``: an absolute pose of the platform frame in frame ``base``,
position in m, orientation as REP-103 roll, pitch, yaw in rad (identity when omitted).
``--zyz`` reads the three angles as the thesis's ZYZ Euler angles PHI THETA PSI (6.35);
``--quat QX QY QZ QW`` gives the orientation as a quaternion instead of the angles.

Every number must be finite: ``inf``, ``nan`` or a word is refused naming the argument and
the value (``Y = inf: must be a finite number``). The numbers are read as strings by
argparse and checked by :func:`pose_from_args`, which raises :class:`PoseArgumentError`
(a ``ValueError``); the verbs print it and exit 2. Whether the pose is reachable is not a
question of grammar: ``ik`` answers it, the trajectory node decides it for ``send-pose``.
No rclpy here, so the grammar is tested without a ROS graph.
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass

import numpy as np

from smc_stewart.core import rotations

__all__ = [
    'ANGLE_NAMES',
    'NEGATIVE_NUMBER',
    'PoseArgs',
    'PoseArgumentError',
    'QUATERNION_NAMES',
    'add_pose_arguments',
    'finite_number',
    'pose_from_args',
]

# argparse only takes '-0.5'-like strings as negative numbers; widen it to exponents
# (``-1e-3``, common for small displacements) and to ``-inf``/``-nan`` (so they reach the
# finiteness check instead of being taken for options). No option of the pose verbs looks
# like a number, so nothing becomes ambiguous.
NEGATIVE_NUMBER = re.compile(r'^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$', re.IGNORECASE)

POSITION_NAMES = ('X', 'Y', 'Z')
ANGLE_NAMES = {'rpy': ('ROLL', 'PITCH', 'YAW'), 'zyz': ('PHI', 'THETA', 'PSI')}
QUATERNION_NAMES = ('QX', 'QY', 'QZ', 'QW')


class PoseArgumentError(ValueError):
    """A pose argument that does not follow the grammar; the message names it."""


@dataclass(frozen=True)
class PoseArgs:
    """A pose as the command line gave it (checked finite, not checked reachable).

    Attributes
    ----------
    position_m : numpy.ndarray, shape (3,)
        Position of the platform frame in frame base (m).
    orientation : str
        ``'rpy'``, ``'zyz'`` or ``'quat'``: how ``values`` reads.
    values : numpy.ndarray, shape (3,) or (4,)
        The angles (rad) or the quaternion ``(x, y, z, w)`` exactly as given.
    """

    position_m: np.ndarray
    orientation: str
    values: np.ndarray

    def quaternion_xyzw(self) -> np.ndarray:
        """The orientation as a quaternion; a ``--quat`` one as given (not normalised)."""
        if self.orientation == 'quat':
            return self.values.copy()
        if self.orientation == 'zyz':
            return rotations.matrix_to_quaternion(rotations.zyz_to_matrix(self.values))
        return rotations.rpy_to_quaternion(self.values)

    def pose(self):
        """The :class:`~smc_stewart.core.kinematics.Pose`; ValueError for a bad quaternion."""
        from smc_stewart.core.kinematics import Pose

        if self.orientation == 'quat':
            return Pose.from_quaternion(self.position_m, self.values)
        if self.orientation == 'zyz':
            return Pose.from_zyz(self.position_m, self.values)
        return Pose.from_rpy(self.position_m, self.values)


class _AllOrNone(argparse.Action):
    """Positional taking none or all of its names; usage shows ``[A B C]``, not ``[A ...]``.

    The count is checked by :func:`pose_from_args` (its message depends on ``--zyz``);
    ``usage_metavar`` is read by :class:`smc_stewart.cli.HelpFormatter`.
    """

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, **kwargs)
        self.usage_metavar = f'[{self.metavar}]'

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, list(values))


def add_pose_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``X Y Z [ROLL PITCH YAW]``, ``--quat`` and ``--zyz`` to a verb's parser."""
    for name, extra in zip(POSITION_NAMES, ('', '', '; home is 0.300'), strict=True):
        parser.add_argument(
            name.lower(), metavar=name, help=f'position {name.lower()} in frame base (m){extra}'
        )
    parser.add_argument(
        'angles',
        nargs='*',
        action=_AllOrNone,
        metavar=' '.join(ANGLE_NAMES['rpy']),
        help='orientation, REP-103 roll, pitch, yaw (rad); with --zyz the thesis ZYZ Euler '
        'angles PHI THETA PSI (rad); omitted: no rotation, or --quat',
    )
    parser.add_argument(
        '--quat',
        nargs=4,
        metavar=QUATERNION_NAMES,
        help='orientation as a unit quaternion (x, y, z, w) instead of the angles',
    )
    parser.add_argument(
        '--zyz', action='store_true', help='the angles are ZYZ Euler angles (thesis eq. 6.35)'
    )
    parser._negative_number_matcher = NEGATIVE_NUMBER


def finite_number(name: str, text: str) -> float:
    """``text`` as a finite float, or PoseArgumentError naming ``name`` and the value."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        value = math.nan
    if not math.isfinite(value):
        raise PoseArgumentError(f'{name} = {text}: must be a finite number')
    return value


def pose_from_args(args: argparse.Namespace) -> PoseArgs:
    """The pose of :func:`add_pose_arguments`' arguments, or PoseArgumentError."""
    position = np.array([finite_number(n, getattr(args, n.lower())) for n in POSITION_NAMES])
    angles = list(args.angles or [])
    if args.quat is not None:
        if angles:
            raise PoseArgumentError('give either ROLL PITCH YAW or --quat, not both')
        if args.zyz:
            raise PoseArgumentError('--zyz applies to the angles, not to --quat')
        values = [finite_number(n, v) for n, v in zip(QUATERNION_NAMES, args.quat, strict=True)]
        return PoseArgs(position, 'quat', np.array(values))
    convention = 'zyz' if args.zyz else 'rpy'
    names = ANGLE_NAMES[convention]
    if not angles and args.zyz:
        raise PoseArgumentError(f'--zyz needs the three angles {" ".join(names)} after X Y Z')
    if angles and len(angles) != 3:
        raise PoseArgumentError(
            f'expected 3 angles after X Y Z ({" ".join(names)}) or none, got {len(angles)}: '
            f'{" ".join(angles)}'
        )
    if not angles:
        return PoseArgs(position, convention, np.zeros(3))  # no rotation
    values = [finite_number(n, v) for n, v in zip(names, angles, strict=True)]
    return PoseArgs(position, convention, np.array(values))
