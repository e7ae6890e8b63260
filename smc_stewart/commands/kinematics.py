"""Verbs ``ik`` and ``fk``: the platform kinematics at the command line.

``smc-stewart ik X Y Z [ROLL PITCH YAW]`` (m, rad, REP-103 roll/pitch/yaw; no angles: no
rotation) prints the six limb lengths and elongations and whether the pose is reachable;
``--quat QX QY QZ QW`` replaces the angles by a quaternion, ``--zyz`` reads the three angles
as the thesis's ZYZ Euler angles (6.35). The pose grammar is ``send-pose``'s, from
:mod:`smc_stewart.core.pose_args`. ``smc-stewart fk L1 .. L6`` (limb lengths, m) prints
the pose. Poses are absolute, of the platform frame in frame ``base``. ``--json`` prints
exactly one JSON document with the keys of ARCHITECTURE.md section 3.

Exit codes: 0 success, 1 unreachable pose / forward kinematics failure (reason on
stderr), 2 invalid input or configuration.
"""

from __future__ import annotations

import argparse
import json
import sys

from smc_stewart.core.pose_args import NEGATIVE_NUMBER, add_pose_arguments, pose_from_args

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
    parser._negative_number_matcher = NEGATIVE_NUMBER


def register(subparsers) -> None:
    """Add the ``ik`` and ``fk`` verbs to the umbrella command's subparsers."""
    ik = subparsers.add_parser(
        'ik',
        help='inverse kinematics of one pose: limb lengths, elongations, reachability',
        description='Limb lengths (m) of a platform pose in frame base, eq. (6.33).',
    )
    add_pose_arguments(ik)  # the same grammar as send-pose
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


def run_ik(args: argparse.Namespace) -> int:
    """``smc-stewart ik``: print lengths, elongations and the reachability verdict."""
    from smc_stewart.core.kinematics import inverse_kinematics_pose
    from smc_stewart.core.params import ConfigError

    try:
        geometry = _geometry(args)
        pose = pose_from_args(args).pose()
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
