"""Verb ``verify-kinematics``: our kinematics and payload statics against MuJoCo.

``smc-stewart verify-kinematics [--poses N] [--seed S] [--params FILE] [--json]
[--write-model FILE]`` builds the MuJoCo model of the platform from the configured geometry
(config/platform.yaml), drives its slides to our inverse-kinematics lengths for N seeded
random poses and for the thesis's trajectories (20 mm in x; 10 mm in x and y), lets it
settle, and compares the plate pose with the commanded one and our limb forces for the
payload with MuJoCo's (see :mod:`smc_stewart.verification.kinematics_check`). Settings and
tolerances: config/verification.yaml.

``--json`` prints exactly one document: ``max_position_error_m``,
``max_orientation_error_rad``, ``max_constraint_residual`` (ARCHITECTURE.md), plus
``max_force_error_n``, ``max_force_relative_error``, ``max_limb_force_n``,
``max_lateral_force_n``, ``poses``, ``max_settle_steps``, ``all_settled``, ``passed``,
``failures``, ``tolerances``, ``sets`` (the same figures per pose set), ``mujoco_version``,
``timestep_s``, ``gravity_m_s2``, ``payload_mass_kg``, ``payload_com_m``. Force figures
are ``null`` when gravity is off.

Exit codes: 0 every figure within tolerance, 1 a figure beyond its tolerance, 2 invalid
input or configuration, or ``mujoco`` not installed.
"""

from __future__ import annotations

import argparse
import json
import sys

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_INVALID = 2
# Parameter files the verb reads, in order (later ones override earlier ones).
CONFIG_NAMES = ('system', 'platform', 'verification')


def register(subparsers) -> None:
    """Add the ``verify-kinematics`` verb."""
    p = subparsers.add_parser(
        'verify-kinematics',
        help='check our kinematics against an independent MuJoCo model',
        description='Drive a MuJoCo model of the 6-SPS platform (generated from the '
        'configured geometry) to our inverse-kinematics limb lengths for random poses and '
        "the thesis's trajectories, and compare the settled plate pose and the limb forces "
        'for the payload with ours.',
    )
    p.add_argument(
        '--poses',
        type=int,
        metavar='N',
        help='number of random poses (default: verification.poses.count)',
    )
    p.add_argument(
        '--seed', type=int, metavar='S', help='random seed (default: verification.poses.seed)'
    )
    p.add_argument(
        '--params',
        metavar='FILE',
        action='append',
        default=[],
        help='ROS 2 parameter YAML overriding config/{platform,verification}.yaml (repeatable)',
    )
    p.add_argument(
        '--write-model',
        metavar='FILE',
        help='also write the generated MJCF model to FILE (view it with python -m mujoco.viewer)',
    )
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.set_defaults(func=run)


def _error(message: str) -> None:
    print(f'smc-stewart verify-kinematics: {message}', file=sys.stderr)


def _fmt(value: float | None) -> str:
    return 'n/a' if value is None else f'{value:.3g}'


def run(args: argparse.Namespace) -> int:
    """Run the check; print the figures; exit 0 within tolerance, 1 beyond, 2 invalid."""
    from smc_stewart.core.geometry import PlatformGeometry
    from smc_stewart.core.params import ConfigError, load_params

    if args.poses is not None and args.poses < 0:
        _error(f'--poses {args.poses}: must be >= 0')
        return EXIT_INVALID

    from smc_stewart.verification.kinematics_check import CheckConfig, verify_kinematics
    from smc_stewart.verification.mujoco_model import build_mjcf

    try:
        params = load_params(CONFIG_NAMES, args.params)
        geometry = PlatformGeometry.from_params(params)
        config = CheckConfig.from_params(params, pose_count=args.poses, seed=args.seed)
        model_xml = build_mjcf(geometry, config.model)
    except (ConfigError, ValueError) as exc:
        _error(str(exc))
        return EXIT_INVALID
    if args.write_model:
        try:
            with open(args.write_model, 'w', encoding='utf-8') as out:
                out.write(model_xml)
        except OSError as exc:
            _error(f'cannot write the model to {args.write_model}: {exc.strerror}')
            return EXIT_INVALID
    try:
        import mujoco  # noqa: F401 (optional dependency: say so plainly when it is missing)
    except ImportError as exc:
        _error(f'needs the optional dependency mujoco ({exc}): pip install mujoco')
        return EXIT_INVALID
    try:
        result = verify_kinematics(geometry, config)
    except ValueError as exc:  # e.g. random pose ranges beyond the workspace
        _error(str(exc))
        return EXIT_INVALID
    doc = result.to_json()
    if args.json:
        print(json.dumps(doc))
        for failure in result.failures:
            _error(failure)
    else:
        _print_table(doc, result)
    return EXIT_OK if result.passed else EXIT_FAILED


def _print_table(doc: dict, result) -> None:
    """The human-readable report: one row per pose set, then all sets, then the verdict."""
    print(
        f'MuJoCo {doc["mujoco_version"]}, step {doc["timestep_s"]:g} s, gravity '
        f'{doc["gravity_m_s2"]:g} m/s^2, payload {doc["payload_mass_kg"]:g} kg'
    )
    print(
        f'{"set":10s} {"poses":>5s} {"position m":>10s} {"orient. rad":>11s} '
        f'{"residual m":>10s} {"force N":>9s} {"force rel":>9s}'
    )
    for name, fig in [*doc['sets'].items(), ('all', doc)]:
        print(
            f'{name:10s} {fig["poses"]:5d} {_fmt(fig["max_position_error_m"]):>10s} '
            f'{_fmt(fig["max_orientation_error_rad"]):>11s} '
            f'{_fmt(fig["max_constraint_residual"]):>10s} '
            f'{_fmt(fig["max_force_error_n"]):>9s} '
            f'{_fmt(fig["max_force_relative_error"]):>9s}'
        )
    print('within tolerance' if result.passed else 'FAILED: ' + '; '.join(result.failures))
