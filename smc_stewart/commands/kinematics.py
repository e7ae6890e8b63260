"""Verbs ``ik`` and ``fk``: the platform kinematics at the command line.

``smc-stewart ik X Y Z ROLL PITCH YAW`` (m, rad, REP-103 roll/pitch/yaw) prints the six limb
lengths and elongations and whether the pose is reachable; ``--quat QX QY QZ QW`` replaces
the angles by a quaternion, ``--zyz`` reads the three angles as the thesis's ZYZ Euler
angles (6.35). ``smc-stewart fk L1 .. L6`` (limb lengths, m) prints the pose. Poses are
absolute, of the platform frame in frame ``base``. ``--json`` prints exactly one JSON
document with the keys of ARCHITECTURE.md section 3.

Exit codes: 0 success, 1 unreachable pose / forward kinematics failure (reason on
stderr), 2 invalid input or configuration.
"""

from __future__ import annotations

import argparse
import json
import re
import sys

# argparse only takes '-0.5'-like strings as negative numbers; widen it to exponents too
# (``-1e-3``), which are common for small displacements. No option of these verbs looks
# like a number, so nothing becomes ambiguous.
_NEGATIVE_NUMBER = re.compile(r'^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$', re.IGNORECASE)

EXIT_OK = 0
EXIT_UNREACHABLE = 1
EXIT_INVALID = 2


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        '--params',
        metavar='FILE',
        action='append',
        default=[],
        help='ROS 2 parameter YAML overriding config/platform.yaml (repeatable)',
    )
    parser.add_argument('--json', action='store_true', help='print one JSON document')
    parser._negative_number_matcher = _NEGATIVE_NUMBER


def register(subparsers) -> None:
    """Add the ``ik`` and ``fk`` verbs to the umbrella command's subparsers."""
    ik = subparsers.add_parser(
        'ik',
        help='inverse kinematics of one pose: limb lengths, elongations, reachability',
        description='Limb lengths (m) of a platform pose in frame base, eq. (6.33).',
    )
    ik.add_argument('x', type=float, metavar='X', help='position x (m)')
    ik.add_argument('y', type=float, metavar='Y', help='position y (m)')
    ik.add_argument('z', type=float, metavar='Z', help='position z (m); home is 0.300')
    ik.add_argument(
        'angles',
        type=float,
        nargs='*',
        metavar='ANGLE',
        help='ROLL PITCH YAW (rad, REP 103), or PHI THETA PSI with --zyz; omit with --quat',
    )
    ik.add_argument(
        '--quat',
        type=float,
        nargs=4,
        metavar=('QX', 'QY', 'QZ', 'QW'),
        help='orientation as a quaternion (x, y, z, w) instead of angles',
    )
    ik.add_argument(
        '--zyz', action='store_true', help='the angles are ZYZ Euler angles (thesis eq. 6.35)'
    )
    _add_common(ik)
    ik.set_defaults(func=run_ik)

    fk = subparsers.add_parser(
        'fk',
        help='forward kinematics of six limb lengths: platform pose',
        description='Platform pose in frame base from six limb lengths (m), Newton-Raphson.',
    )
    fk.add_argument('lengths', type=float, nargs=6, metavar='L', help='limb lengths 1..6 (m)')
    _add_common(fk)
    fk.set_defaults(func=run_fk)


def _geometry(args):
    from smc_stewart.core.geometry import PlatformGeometry
    from smc_stewart.core.params import load_params

    return PlatformGeometry.from_params(load_params(('platform',), args.params))


def _error(message: str) -> None:
    print(f'smc-stewart: {message}', file=sys.stderr)


def _pose_from_args(args):
    from smc_stewart.core.kinematics import Pose

    position = [args.x, args.y, args.z]
    if args.quat is not None:
        if args.angles:
            raise ValueError('give either ROLL PITCH YAW or --quat, not both')
        if args.zyz:
            raise ValueError('--zyz applies to angles, not to --quat')
        return Pose.from_quaternion(position, args.quat)
    if len(args.angles) != 3:
        raise ValueError(f'expected 3 angles after X Y Z, got {len(args.angles)}')
    if args.zyz:
        return Pose.from_zyz(position, args.angles)
    return Pose.from_rpy(position, args.angles)


def run_ik(args: argparse.Namespace) -> int:
    """``smc-stewart ik``: print lengths, elongations and the reachability verdict."""
    from smc_stewart.core.kinematics import inverse_kinematics_pose
    from smc_stewart.core.params import ConfigError

    try:
        geometry = _geometry(args)
        pose = _pose_from_args(args)
    except (ConfigError, ValueError) as exc:
        _error(f'ik: {exc}')
        return EXIT_INVALID
    result = inverse_kinematics_pose(geometry, pose)
    if args.json:
        doc = {
            'lengths_m': [float(v) for v in result.lengths_m],
            'elongations_m': [float(v) for v in result.elongations_m],
            'reachable': bool(result.reachable),
            'reason': result.reason,
        }
        print(_dumps(doc))
    else:
        print(f'{"limb":>4}  {"length_m":>12}  {"elongation_m":>13}')
        for i, (length, elong) in enumerate(
            zip(result.lengths_m, result.elongations_m, strict=True), start=1
        ):
            print(f'{i:>4}  {length:>12.9f}  {elong:>+13.9f}')
        print(f'reachable: {"yes" if result.reachable else "no"}')
    if not result.reachable:
        _error(f'ik: pose unreachable: {result.reason}')
        return EXIT_UNREACHABLE
    return EXIT_OK


def _dumps(doc: dict) -> str:
    """JSON with non-finite numbers (a NaN pose) written as null, so it stays valid JSON."""
    import math

    def clean(value):
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, list):
            return [clean(v) for v in value]
        return value

    return json.dumps({k: clean(v) for k, v in doc.items()}, allow_nan=False)


def run_fk(args: argparse.Namespace) -> int:
    """``smc-stewart fk``: print the platform pose for six limb lengths."""
    from smc_stewart.core.kinematics import ForwardKinematicsError, forward_kinematics
    from smc_stewart.core.params import ConfigError

    try:
        geometry = _geometry(args)
        result = forward_kinematics(geometry, args.lengths)
    except (ConfigError, ValueError) as exc:
        _error(f'fk: {exc}')
        return EXIT_INVALID
    except ForwardKinematicsError as exc:
        _error(f'fk: {exc}')
        return EXIT_UNREACHABLE
    position = [float(v) for v in result.position_m]
    quaternion = [float(v) for v in result.quaternion_xyzw]
    rpy = [float(v) for v in result.rpy_rad]
    if args.json:
        doc = {
            'position_m': position,
            'quaternion_xyzw': quaternion,
            'rpy_rad': rpy,
            'iterations': int(result.iterations),
        }
        print(_dumps(doc))
    else:
        print('position_m (x y z):        ' + ' '.join(f'{v:.9f}' for v in position))
        print('quaternion_xyzw:           ' + ' '.join(f'{v:.12f}' for v in quaternion))
        print('rpy_rad (roll pitch yaw):  ' + ' '.join(f'{v:.12f}' for v in rpy))
        print(f'iterations: {result.iterations}  residual_m: {result.residual_m:.3g}')
    return EXIT_OK
