"""The ``bench`` verb: ``bench rate`` (real-time loop), ``bench tracking`` (thesis table) and
``bench soak`` (memory over a long real-time run)."""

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
        'command_latency_p50_us, command_latency_p99_us, held_ratio (ticks that ran with '
        'the limbs held), cpu_share per process.',
    )
    rate.add_argument(
        '--rate', type=float, default=None, metavar='HZ',
        help="loop rate (default: rate_hz of the --params files, else config/system.yaml's)",
    )  # fmt: skip
    rate.add_argument('--duration', type=float, default=10.0, metavar='S')
    _deployment_arguments(rate)
    rate.add_argument(
        '--intra-process', choices=('on', 'off', 'both'), default=None,
        help='composed: hand messages between the nodes directly (on, default), through DDS '
        '(off), or both, alternately in one run (JSON: {"on": {...}, "off": {...}})',
    )  # fmt: skip
    rate.add_argument(
        '--record', action='store_true',
        help='also record every topic with `smc-stewart record` in its own process and '
        'count what the bag lost (JSON key "recorder")',
    )  # fmt: skip
    rate.add_argument(
        '--sweep', action='store_true',
        help='find the highest rate that holds on_time_ratio >= 0.999 with nothing held, '
        'each rate with gains synthesized for it (JSON: rows and highest_rate_hz)',
    )  # fmt: skip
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
    tracking.add_argument(
        '--plot-dir', type=Path, metavar='DIR',
        help='also write DIR/tracking_<group>.png: every row\'s error over time',
    )  # fmt: skip
    tracking.set_defaults(func=run_tracking)

    soak = sub.add_parser(
        'soak',
        help='the graph and the recorder in real time for minutes: memory of every process',
        description='Start the graph (and the recorder) in real time, sample every '
        "process's resident memory, and print one JSON object: per process the RSS after "
        'the warm-up, at the end, the maximum and the growth (median of the last quarter '
        'of samples over the first, after the warm-up; flat = every growth < 5 %), and the '
        'bag written. Also written to WORK_DIR/soak.json.',
    )
    soak.add_argument('--minutes', type=float, default=10.0, metavar='M')
    soak.add_argument(
        '--rate', type=float, default=None, metavar='HZ',
        help="loop rate (default: rate_hz of the --params files, else config/system.yaml's)",
    )  # fmt: skip
    _deployment_arguments(soak)
    soak.add_argument('--no-record', action='store_true', help='without the recorder')
    soak.add_argument('--warmup', type=float, default=60.0, metavar='S',
                      help='seconds before the growth is judged (default 60)')  # fmt: skip
    soak.add_argument('--sample-period', type=float, default=10.0, metavar='S')
    soak.add_argument('--params', action='append', default=[], metavar='FILE')
    soak.add_argument('--work-dir', type=Path, help='bag, logs and soak.json')
    soak.set_defaults(func=run_soak)


def _deployment_arguments(parser) -> None:
    kind = parser.add_mutually_exclusive_group()
    kind.add_argument('--separate', action='store_true', help='one process per node')
    kind.add_argument(
        '--composed', action='store_true', help='all nodes in one process (the default)'
    )


def _resolve_rate(args: argparse.Namespace, verb: str) -> bool:
    """``args.rate`` from the parameter files when not given (a preset brings its rate with
    its gains); False, with the reason printed, if a file cannot be read."""
    if args.rate is not None:
        return True
    from smc_stewart.core.params import ConfigError, load_params

    try:
        args.rate = float(load_params(('system',), args.params)['rate_hz'])
    except (ConfigError, KeyError, TypeError, ValueError) as exc:
        print(f'{verb}: {exc}', file=sys.stderr)
        return False
    return True


def run_rate(args: argparse.Namespace) -> int:
    from smc_stewart.benchmarks.rate import run_rate_benchmark, run_rate_sweep

    composed = not args.separate
    if not _resolve_rate(args, 'bench rate'):
        return 2
    if args.intra_process is not None and not composed:
        print('bench rate: --intra-process applies to the composed graph', file=sys.stderr)
        return 2
    if args.sweep and (args.intra_process == 'both' or args.record):
        print('bench rate: --sweep runs one deployment, without --record', file=sys.stderr)
        return 2
    work = args.work_dir or Path(tempfile.mkdtemp(prefix='smc_stewart_bench_rate_'))
    kind = 'composed' if composed else 'separate processes'
    try:
        if args.sweep:
            print(f'bench rate --sweep ({kind}): {args.duration:g} s per rate, logs in {work}',
                  file=sys.stderr)  # fmt: skip

            def progress(row: dict) -> None:
                verdict = 'holds' if row['rate_holds'] else 'fails'
                if row['host_stalled']:
                    verdict += f' (host steal {row["host_steal_s"]:.2f} s in the window)'
                print(f'  {row["rate_hz"]:g} Hz: on time {row["on_time_ratio"]:.4f}, held '
                      f'{row["held_ratio"]:.3f} -> {verdict}', file=sys.stderr)  # fmt: skip

            result = run_rate_sweep(composed, args.params, work, args.duration, progress=progress)
        elif args.intra_process == 'both':
            print(f'bench rate: {args.rate:g} Hz for {args.duration:g} s, intra-process on and '
                  f'off alternately, logs in {work}', file=sys.stderr)  # fmt: skip
            result = {
                mode: run_rate_benchmark(
                    args.rate,
                    args.duration,
                    True,
                    args.params,
                    work / f'intra_{mode}',
                    intra_process=mode == 'on',
                    record=args.record,
                )  # fmt: skip
                for mode in ('on', 'off')
            }
        else:
            print(f'bench rate: {args.rate:g} Hz for {args.duration:g} s ({kind}), logs in '
                  f'{work}', file=sys.stderr)  # fmt: skip
            intra = None if args.intra_process is None else args.intra_process == 'on'
            result = run_rate_benchmark(
                args.rate, args.duration, composed, args.params, work,
                intra_process=intra, record=args.record,
            )  # fmt: skip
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

    traces: dict | None = {} if args.plot_dir else None
    rows = run(params, groups, progress=progress, traces=traces)
    print(json.dumps([row.to_json() for row in rows], indent=2))
    if traces is not None:
        from smc_stewart.benchmarks.tracking_plot import plot_traces

        try:
            written = plot_traces(traces, args.plot_dir)
        except OSError as exc:
            print(f'bench tracking: cannot write the plots: {exc}', file=sys.stderr)
            return 1
        for path in written:
            print(f'plot: {path}', file=sys.stderr)
    return 0


def run_soak(args: argparse.Namespace) -> int:
    from smc_stewart.benchmarks.soak import run_soak_benchmark

    if not _resolve_rate(args, 'bench soak'):
        return 2
    for name in ('minutes', 'rate', 'warmup', 'sample_period'):
        value = getattr(args, name)
        if not value > 0:
            print(f'bench soak: --{name.replace("_", "-")} must be positive, got {value:g}',
                  file=sys.stderr)  # fmt: skip
            return 2
    work = args.work_dir or Path(tempfile.mkdtemp(prefix='smc_stewart_bench_soak_'))
    print(
        f'bench soak: {args.minutes:g} min at {args.rate:g} Hz after {args.warmup:g} s of '
        f'warm-up, bag and logs in {work}',
        file=sys.stderr,
    )

    def progress(elapsed_s: float, total_s: float) -> None:
        bar = '#' * int(30 * min(elapsed_s / total_s, 1.0))
        print(f'  [{bar:<30}] {elapsed_s:6.0f} / {total_s:.0f} s', file=sys.stderr)

    try:
        result = run_soak_benchmark(
            args.minutes, args.rate, not args.separate, args.params, work,
            warmup_s=args.warmup, sample_period_s=args.sample_period,
            record=not args.no_record, progress=progress,
        )  # fmt: skip
    except RuntimeError as exc:
        print(f'bench soak: {exc}', file=sys.stderr)
        return 1
    print(json.dumps(result, indent=2))
    return 0
