"""Verb ``design``: closed-loop poles and margins of every limb loop at a loop rate.

``smc-stewart design [--rate HZ] [--params FILE] [--json]`` analyses the configured gains
(``config/limb.yaml`` + overrides) at ``--rate`` (default: ``rate_hz`` of
``config/system.yaml``) with the configured transport delay, see
:mod:`smc_stewart.core.design`. ``--json`` prints exactly one document
``{"rate_hz", "loops": {NAME: {"stable", "poles", "gain_margin_db", "phase_margin_deg"}}}``;
``poles`` are ``[re, im]`` pairs of the discrete closed-loop poles (z-plane, largest modulus
first), margins ``null`` where undefined.

Exit codes: 0 every loop stable, 1 some loop unstable, 2 invalid configuration.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

EXIT_OK = 0
EXIT_UNSTABLE = 1
EXIT_INVALID = 2


def register(subparsers) -> None:
    """Add the ``design`` verb."""
    p = subparsers.add_parser(
        'design',
        help='closed-loop poles and margins of every loop at a rate',
        description='Discrete closed-loop poles and gain/phase margins of the nominal '
        'linearised limb loops (macro, micro, observers, PID, perturbed cases) for the '
        'configured gains, with one sample of transport delay.',
    )
    p.add_argument('--rate', type=float, metavar='HZ', help='loop rate (default: rate_hz)')
    p.add_argument(
        '--params',
        metavar='FILE',
        action='append',
        default=[],
        help='ROS 2 parameter YAML overriding config/limb.yaml (repeatable)',
    )
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.set_defaults(func=run)


def _fmt(x: float | None, unit: str) -> str:
    return 'n/a' if x is None else f'{x:.1f} {unit}'


def run(args: argparse.Namespace) -> int:
    from smc_stewart.core.design import analyse
    from smc_stewart.core.params import ConfigError, load_params, require_float

    try:
        params = load_params(('system', 'limb'), args.params)
        rate_hz = args.rate if args.rate is not None else require_float(params, 'rate_hz')
        report = analyse(params, rate_hz)
    except ConfigError as exc:
        print(f'smc-stewart design: {exc}', file=sys.stderr)
        return EXIT_INVALID
    if args.json:
        print(json.dumps(report.to_json()))
    else:
        print(f'rate {report.rate_hz:g} Hz, transport delay as configured')
        for name, loop in report.loops.items():
            radius = max((math.hypot(*p) for p in loop.poles), default=0.0)
            print(
                f'{name:18s} {"stable" if loop.stable else "UNSTABLE":8s} '
                f'max|pole| {radius:.4f}  gain margin {_fmt(loop.gain_margin_db, "dB"):>9s}  '
                f'phase margin {_fmt(loop.phase_margin_deg, "deg"):>10s}'
            )
        print('all loops stable' if report.stable else 'some loops are UNSTABLE')
    return EXIT_OK if report.stable else EXIT_UNSTABLE
