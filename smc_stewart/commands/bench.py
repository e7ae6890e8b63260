"""The ``bench`` verb: ``bench rate`` (real-time loop) and ``bench tracking`` (thesis table)."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path


def register(subparsers) -> None:
    bench = subparsers.add_parser('bench', help='real-time rate and tracking benchmarks')
    sub = bench.add_subparsers(dest='bench', metavar='BENCH', required=True)

    rate = sub.add_parser(
        'rate',
        help='the full graph in real time: on-time ratio, jitter, latency, CPU',
        description='Start the graph in real time and print one JSON object: rate_hz, ticks, '
        'on_time_ratio (ticks whose six commands all arrived in time), period_jitter_p99_us, '
        'command_latency_p50_us, command_latency_p99_us, cpu_share per process.',
    )
    rate.add_argument('--rate', type=float, default=1000.0, metavar='HZ')
    rate.add_argument('--duration', type=float, default=10.0, metavar='S')
    rate.add_argument('--composed', action='store_true', help='all nodes in one process')
    rate.add_argument('--params', action='append', default=[], metavar='FILE')
    rate.add_argument('--work-dir', type=Path, help='logs and the generated parameter file')
    rate.set_defaults(func=run_rate)

    tracking = sub.add_parser(
        'tracking',
        help='the thesis experiments in simulation, one JSON row per scenario and controller',
        description='Piezo, limb and platform scenarios of ARCHITECTURE.md section 4 at '
        'rate_hz with one period of transport delay; prints a JSON array of rows '
        '{scenario, controller, rms_error_m, max_error_m, error_of}. '
        '--params config/presets/plant_errors_plus30.yaml runs the same gains on a plant '
        '30 %% off (no retuning).',
    )
    tracking.add_argument('--params', action='append', default=[], metavar='FILE')
    tracking.add_argument(
        '--group', action='append', choices=('piezo', 'limb', 'platform'),
        help='only these groups (repeatable; default all)',
    )  # fmt: skip
    tracking.set_defaults(func=run_tracking)


def run_rate(args: argparse.Namespace) -> int:
    from smc_stewart.benchmarks.rate import run_rate_benchmark

    work = args.work_dir or Path(tempfile.mkdtemp(prefix='smc_stewart_bench_rate_'))
    print(f'bench rate: {args.rate:g} Hz for {args.duration:g} s, logs in {work}', file=sys.stderr)
    try:
        result = run_rate_benchmark(args.rate, args.duration, args.composed, args.params, work)
    except RuntimeError as exc:
        print(f'bench rate: {exc}', file=sys.stderr)
        return 1
    print(json.dumps(result, indent=2))
    return 0


def run_tracking(args: argparse.Namespace) -> int:
    from smc_stewart.benchmarks.tracking import GROUPS, run
    from smc_stewart.core.params import ConfigError, load_params

    try:
        params = load_params(['system', 'platform', 'limb'], args.params)
    except ConfigError as exc:
        print(f'bench tracking: {exc}', file=sys.stderr)
        return 2
    groups = args.group or list(GROUPS)

    def progress(done: int, total: int, group: str) -> None:
        bar = '#' * int(30 * done / total)
        print(f'  [{bar:<30}] {done}/{total} groups ({group} done)', file=sys.stderr)

    rows = run(params, groups, progress=progress)
    print(json.dumps([row.to_json() for row in rows], indent=2))
    return 0
