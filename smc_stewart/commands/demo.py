"""The ``demo`` verb: the thesis platform experiment in lockstep simulation."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from smc_stewart.commands.graph import add_graph_arguments


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'demo',
        help='the thesis platform experiment in simulation, bag and metrics',
        description='Start the graph (in lockstep, or --realtime), run the p_x sigmoids of '
        '0.2 mm, 0.1 mm and 50 um (config/demo.yaml), record a bag of all topics into DIR, '
        'print a results table and write DIR/metrics.json and DIR/tracking.png.',
    )
    p.add_argument('--out', type=Path, default=Path('demo_out'), metavar='DIR')
    p.add_argument(
        '--realtime', action='store_true',
        help='run the scenario in real time (rate_hz on the wall clock) instead of lockstep; '
        'metrics.json then also has the loop\'s on-time figures ("loop")',
    )  # fmt: skip
    add_graph_arguments(p, lockstep_option=False)  # lockstep unless --realtime
    p.set_defaults(backend='sim')
    p.add_argument('--no-plot', action='store_true', help='skip the PNG')
    p.add_argument('--json', action='store_true', help='print metrics.json on stdout')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from smc_stewart.commands.graph import deployment
    from smc_stewart.core.params import ConfigError
    from smc_stewart.experiment import results_table, run_demo

    def log(text: str) -> None:
        print(text, file=sys.stderr)

    composed, intra = deployment(args)
    try:
        result = run_demo(
            args.out,
            params_files=args.params,
            backend=args.backend,
            mode=args.mode,
            composed=composed,
            intra_process=intra,
            ros_args=getattr(args, 'ros_args', []),
            plot=not args.no_plot,
            log=log,
            realtime=args.realtime,
        )
    except ConfigError as exc:
        print(f'demo: {exc}', file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f'\ndemo failed: {exc}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(results_table(result))
        print(f'bag: {result["bag"]}\nmetrics: {args.out / "metrics.json"}')
        if not args.no_plot:
            print(f'plot: {args.out / "tracking.png"}')
    return 0
