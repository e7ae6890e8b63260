"""Verb ``design``: closed-loop poles and margins of every limb loop at a loop rate.

``smc-stewart design [--rate HZ] [--params FILE] [--json]`` analyses the configured gains
(``config/limb.yaml`` + overrides) at ``--rate`` (default: ``rate_hz`` of
``config/system.yaml``) with the configured transport delay, see
:mod:`smc_stewart.core.design`. ``--json`` prints exactly one document
``{"rate_hz", "loops": {NAME: {"stable", "poles", "gain_margin_db", "phase_margin_deg"}}}``;
``poles`` are ``[re, im]`` pairs of the discrete closed-loop poles (z-plane, largest modulus
first), margins ``null`` where undefined.

``smc-stewart design --rate HZ --synthesize [--out FILE] [--params FILE ...]`` designs the
gains for ``HZ`` (default: ``rate_hz`` of the parameters) by the rule of
:mod:`smc_stewart.core.gain_synthesis`, from the nominal plant of the parameters, and writes
them as a ROS 2 parameter file (``/**: ros__parameters:``, with ``rate_hz`` and
``plant.substeps``) to ``FILE``, or to stdout without ``--out``. It then analyses the
written file exactly as ``design --params FILE`` (after the same ``--params``) would, and
prints the usual report, or with ``--json`` the same document plus one key,
``"synthesized"``: the file written, ``null`` for stdout. Without ``--out`` stdout carries
only the parameter file (``> FILE`` works) and the report goes to stderr.

Exit codes: 0 every loop stable (with ``--synthesize``: of the written design), 1 some loop
unstable, 2 invalid configuration or usage (e.g. ``--out`` without ``--synthesize``, a file
that cannot be written).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import tempfile
from pathlib import Path

EXIT_OK = 0
EXIT_UNSTABLE = 1
EXIT_INVALID = 2


def register(subparsers) -> None:
    """Add the ``design`` verb."""
    p = subparsers.add_parser(
        'design',
        help='closed-loop poles and margins of every loop at a rate; --synthesize: gains',
        description='Discrete closed-loop poles and gain/phase margins of the nominal '
        'linearised limb loops (macro, micro, observers, PID, perturbed cases) for the '
        'configured gains, with the configured transport delay. --synthesize designs the '
        'gains for the rate instead, writes them as a parameter file and analyses that.',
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
    p.add_argument(
        '--synthesize',
        action='store_true',
        help='design the gains for --rate (core/gain_synthesis.py) and write them as a '
        'parameter file; then analyse that file',
    )
    p.add_argument(
        '--out',
        metavar='FILE',
        help='with --synthesize: the parameter file to write (default: stdout, the report '
        'then goes to stderr)',
    )
    p.set_defaults(func=run)


def _fmt(x: float | None, unit: str) -> str:
    return 'n/a' if x is None else f'{x:.1f} {unit}'


def _print_report(report, stream) -> None:
    print(f'rate {report.rate_hz:g} Hz, transport delay as configured', file=stream)
    for name, loop in report.loops.items():
        radius = max((math.hypot(*p) for p in loop.poles), default=0.0)
        print(
            f'{name:18s} {"stable" if loop.stable else "UNSTABLE":8s} '
            f'max|pole| {radius:.4f}  gain margin {_fmt(loop.gain_margin_db, "dB"):>9s}  '
            f'phase margin {_fmt(loop.phase_margin_deg, "deg"):>10s}',
            file=stream,
        )
    print('all loops stable' if report.stable else 'some loops are UNSTABLE', file=stream)


def _command_line(rate_hz: float, params: list[str], out: str | None) -> str:
    """The command that regenerates the file (for its header)."""
    words = ['smc-stewart', 'design', '--rate', f'{rate_hz:g}', '--synthesize']
    for path in params:
        words += ['--params', path]
    if out is not None:
        words += ['--out', out]
    return shlex.join(words)


def _synthesize(args: argparse.Namespace) -> int:
    from smc_stewart.core.design import analyse
    from smc_stewart.core.gain_synthesis import synthesized_file_text
    from smc_stewart.core.params import ConfigError, load_params, require_float

    out = getattr(args, 'out', None)
    report_stream = sys.stdout if out is not None else sys.stderr
    try:
        params = load_params(('system', 'limb'), args.params)
        rate_hz = args.rate if args.rate is not None else require_float(params, 'rate_hz')
        text = synthesized_file_text(params, rate_hz, _command_line(rate_hz, args.params, out))
    except ConfigError as exc:
        print(f'smc-stewart design: {exc}', file=sys.stderr)
        return EXIT_INVALID
    try:
        if out is not None:
            Path(out).write_text(text)
            written = out
        else:
            sys.stdout.write(text)
            sys.stdout.flush()
            with tempfile.NamedTemporaryFile('w', suffix='.yaml', delete=False) as tmp:
                tmp.write(text)
            written = tmp.name
    except OSError as exc:
        print(f'smc-stewart design: cannot write {out}: {exc.strerror}', file=sys.stderr)
        return EXIT_INVALID
    # Analyse what was written, as `design --params ... --params FILE` would.
    try:
        check = load_params(('system', 'limb'), [*args.params, written])
        report = analyse(check, require_float(check, 'rate_hz'))
    except ConfigError as exc:
        print(f'smc-stewart design: the written design: {exc}', file=sys.stderr)
        return EXIT_INVALID
    finally:
        if out is None:
            Path(written).unlink(missing_ok=True)
    if args.json:
        print(json.dumps({**report.to_json(), 'synthesized': out}), file=report_stream)
    else:
        where = out if out is not None else 'stdout'
        print(f'synthesized gains for {rate_hz:g} Hz written to {where}', file=report_stream)
        _print_report(report, report_stream)
    return EXIT_OK if report.stable else EXIT_UNSTABLE


def run(args: argparse.Namespace) -> int:
    from smc_stewart.core.design import analyse
    from smc_stewart.core.params import ConfigError, load_params, require_float

    if getattr(args, 'synthesize', False):
        return _synthesize(args)
    if getattr(args, 'out', None) is not None:
        print('smc-stewart design: --out needs --synthesize', file=sys.stderr)
        return EXIT_INVALID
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
        _print_report(report, sys.stdout)
    return EXIT_OK if report.stable else EXIT_UNSTABLE
