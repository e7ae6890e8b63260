"""The ``bench`` verb: ``bench rate`` (real-time loop), ``bench tracking`` (thesis table),
``bench soak`` (memory over a long real-time run), ``bench kinematics``, ``bench recorder``,
``bench canopen`` (bus load), and ``bench report`` (all of them, docs/results.md and the
README's headline table from their JSON)."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any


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

    kinematics = sub.add_parser(
        'kinematics',
        help='IK/FK accuracy, FK iterations and the cost of one call (CPU time)',
        description='Print one JSON object: round_trip (IK then FK of random poses: worst '
        'errors and iterations), tracking (FK iterations seeded by the previous sample at '
        'rate_hz), ik_batch (seconds for a batch) and per_call_cpu_us. Timings are medians of '
        '--repeats runs of CPU time.',
    )
    kinematics.add_argument('--poses', type=int, default=10_000, help='round-trip poses')
    kinematics.add_argument('--repeats', type=int, default=5, help='timing runs (median)')
    kinematics.add_argument('--seed', type=int, default=2026, help='RNG seed')
    kinematics.add_argument('--ik-batch', type=int, default=100_000, metavar='N',
                            help='poses of the IK batch')  # fmt: skip
    kinematics.add_argument('--tracking-ticks', type=int, default=10_000, metavar='N',
                            help='samples of the tracking chain')  # fmt: skip
    kinematics.add_argument('--calls', type=int, default=2_000, metavar='N',
                            help='calls per timing run of the per-call costs')  # fmt: skip
    kinematics.add_argument('--params', action='append', default=[], metavar='FILE')
    kinematics.set_defaults(func=run_kinematics)

    recorder = sub.add_parser(
        'recorder',
        help="`smc-stewart record` under the graph's load: messages/s, MB/s, CPU, losses",
        description="One process publishes the graph's topics at --rate, `smc-stewart record` "
        'records them in another; print one JSON object: messages_per_s, payload_mb_per_s, '
        'file_mb_per_s, recorder_cpu_share, publisher_cpu_share, published_per_s, '
        'recorded_ratio, expected, dropped (from the sequence numbers).',
    )
    recorder.add_argument('--duration', type=float, default=10.0, metavar='S',
                          help='measuring window (default 10)')  # fmt: skip
    recorder.add_argument('--rate', type=float, default=1000.0, metavar='HZ',
                          help='publish rate (default 1000)')  # fmt: skip
    recorder.add_argument('--compression', default='zstd', choices=('zstd', 'lz4', 'none'))
    recorder.add_argument('--domain', type=int, metavar='ID',
                          help='ROS_DOMAIN_ID (default: the environment\'s)')  # fmt: skip
    recorder.add_argument('--work-dir', type=Path, help='bag and logs (an empty directory)')
    recorder.set_defaults(func=run_recorder)

    canopen = sub.add_parser(
        'canopen',
        help='CANopen bus load of the configured PDO layout (computed, not measured)',
        description='Print one JSON object: rate_hz and, per layout (classic CAN, CAN FD '
        '1/8 Mbit/s, CAN FD with one I/O module per limb), frames_per_cycle, cycle_time_us '
        '(worst case), utilisation_at_rate and max_rate_hz (within canopen.bus.max_utilisation).',
    )
    canopen.add_argument('--params', action='append', default=[], metavar='FILE')
    canopen.set_defaults(func=run_canopen)

    report = sub.add_parser(
        'report',
        help='run the benchmarks and write docs/results.md (and the README table) from their JSON',
        description='Run the benchmarks (parts: canopen, tracking, kinematics, recorder, rate, '
        'sweep), each writing DIR/<part>.json stamped with the date, commit and machine, then '
        'render docs/results.md from every part JSON in DIR (tracking plots beside it). The '
        'JSON is committed beside results.md: --from-json renders from it without measuring. '
        'Prints the files it wrote.',
    )
    report.add_argument('--out', type=Path, metavar='FILE',
                        help='the markdown to write (default docs/results.md)')  # fmt: skip
    source = report.add_mutually_exclusive_group()
    source.add_argument('--json', type=Path, metavar='DIR', dest='json_dir',
                        help='where each part writes its JSON (default docs/results)')  # fmt: skip
    source.add_argument('--from-json', type=Path, metavar='DIR',
                        help='run nothing: render from the part JSON in DIR')  # fmt: skip
    report.add_argument(
        '--only', action='extend', type=_part_names, metavar='NAMES',
        help='comma-separated parts to run (the others are rendered from the JSON already in '
        'DIR); with --from-json, the parts to render',
    )  # fmt: skip
    report.add_argument(
        '--quick', action='store_true',
        help='a small subset in well under a minute, for tests (no sweep, 1 s runs, few '
        'poses); needs --out and --json: its figures are not the results',
    )  # fmt: skip
    report.add_argument(
        '--readme', type=Path, metavar='FILE',
        help='also replace the headline table between <!-- results:begin --> and '
        '<!-- results:end --> in FILE (nothing outside them changes)',
    )  # fmt: skip
    report.set_defaults(func=run_report)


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
    from smc_stewart.core.params import ConfigError, configured_rate_hz

    try:
        args.rate = configured_rate_hz(args.params)
    except (ConfigError, KeyError, TypeError, ValueError) as exc:
        print(f'{verb}: {exc}', file=sys.stderr)
        return False
    return True


def run_rate(args: argparse.Namespace) -> int:
    from smc_stewart.benchmarks.rate import run_rate_benchmark, run_rate_sweep
    from smc_stewart.core.params import ConfigError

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
    except ConfigError as exc:  # a parameter the graph would refuse: nothing started
        print(f'bench rate: {exc}', file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f'bench rate: {exc}', file=sys.stderr)
        return 1
    print(json.dumps(result, indent=2))
    return 0


def _print_result(
    verb: str, compute: Callable[[], Any], failures: Mapping[type | tuple[type, ...], int]
) -> int:
    """Run ``compute`` and print its result as JSON (exit 0), or the error of one of
    ``failures`` (exception kinds -> exit code) as ``bench VERB: reason`` on stderr."""
    kinds = tuple(k for key in failures for k in (key if isinstance(key, tuple) else (key,)))
    try:
        result = compute()
    except kinds as exc:
        print(f'bench {verb}: {exc}', file=sys.stderr)
        return next(code for key, code in failures.items() if isinstance(exc, key))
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
    from smc_stewart.core.params import ConfigError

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

    return _print_result('soak', lambda: run_soak_benchmark(
        args.minutes, args.rate, not args.separate, args.params, work,
        warmup_s=args.warmup, sample_period_s=args.sample_period,
        record=not args.no_record, progress=progress,
    ), {ConfigError: 2, RuntimeError: 1})  # fmt: skip


def run_kinematics(args: argparse.Namespace) -> int:
    from smc_stewart.benchmarks.kinematics import run_kinematics_benchmark
    from smc_stewart.core.params import ConfigError

    return _print_result('kinematics', lambda: run_kinematics_benchmark(
        args.poses, args.repeats, args.seed, args.ik_batch, args.tracking_ticks, args.calls,
        args.params, progress=lambda stage: print(f'{stage} ...', file=sys.stderr),
    ), {(ConfigError, ValueError): 2})  # fmt: skip


def run_recorder(args: argparse.Namespace) -> int:
    import subprocess

    from smc_stewart.benchmarks.recorder import run_recorder_benchmark

    if not (args.duration > 0 and args.rate > 0):
        print('bench recorder: --duration and --rate must be positive', file=sys.stderr)
        return 2
    return _print_result('recorder', lambda: run_recorder_benchmark(
        args.duration, args.rate, args.compression, args.work_dir, args.domain,
        progress=lambda text: print(f'bench recorder: {text}', file=sys.stderr),
    ), {(RuntimeError, subprocess.SubprocessError): 1})  # fmt: skip


def run_canopen(args: argparse.Namespace) -> int:
    from smc_stewart.benchmarks.bus_load import bus_load_table
    from smc_stewart.core.params import ConfigError

    return _print_result('canopen', lambda: bus_load_table(args.params), {ConfigError: 2})


def _part_names(text: str) -> list[str]:
    from smc_stewart.benchmarks.report import PARTS

    names = [name.strip() for name in text.split(',') if name.strip()]
    unknown = [name for name in names if name not in PARTS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f'unknown part(s) {", ".join(unknown) or repr(text)}: choose from {", ".join(PARTS)}'
        )
    return names


def _report_command(args: argparse.Namespace, out: Path, json_dir: Path) -> str:
    """The command line of this report, options in a fixed order."""
    from smc_stewart.benchmarks.report import DEFAULT_JSON_DIR, DEFAULT_OUT

    words = ['smc-stewart', 'bench', 'report']
    if out != DEFAULT_OUT:
        words += ['--out', str(out)]
    if args.from_json is not None:
        words += ['--from-json', str(json_dir)]
    elif json_dir != DEFAULT_JSON_DIR:
        words += ['--json', str(json_dir)]
    if args.only:
        words += ['--only', ','.join(args.only)]
    if args.quick:
        words.append('--quick')
    if args.readme is not None:
        words += ['--readme', str(args.readme)]
    return shlex.join(words)


def run_report(args: argparse.Namespace) -> int:
    import subprocess

    from smc_stewart.benchmarks import report as rp
    from smc_stewart.benchmarks.report_markdown import MarkerError, check_markers
    from smc_stewart.benchmarks.tracking import GROUPS
    from smc_stewart.core.params import ConfigError

    def fail(text: str) -> int:
        print(f'bench report: {text}', file=sys.stderr)
        return 2

    if args.quick and args.from_json is not None:
        return fail('--quick runs benchmarks, --from-json runs none: give one of them')
    if args.quick and (args.out is None or args.json_dir is None):
        return fail('--quick figures are not the results: give --out and --json outside docs/ '
                    '(e.g. --out /tmp/report/results.md --json /tmp/report)')  # fmt: skip
    out = args.out or rp.DEFAULT_OUT
    json_dir = args.from_json or args.json_dir or rp.DEFAULT_JSON_DIR
    if args.readme is not None:
        try:
            check_markers(args.readme.read_text(), str(args.readme))
        except (OSError, MarkerError) as exc:
            return fail(str(exc))
    if args.from_json is not None and not json_dir.is_dir():
        return fail(f'--from-json {json_dir}: no such directory')
    command = _report_command(args, out, json_dir)
    outputs = [out, json_dir, out.parent / rp.PLATFORM_FIGURE]
    outputs += [out.parent / f'tracking_{g}.png' for g in GROUPS]
    outputs += [args.readme] if args.readme is not None else []
    failed = []
    if args.from_json is None:
        names = args.only or list(rp.QUICK_PARTS if args.quick else rp.PARTS)
        ctx = rp.make_context(args.quick, out.parent,
                              lambda text: print(text, file=sys.stderr))  # fmt: skip
        print(f'bench report: parts {", ".join(names)}; logs in {ctx.work_dir}', file=sys.stderr)
        for name in [n for n in rp.PARTS if n in names]:
            again = _report_command(
                argparse.Namespace(**{**vars(args), 'only': [name], 'readme': None}), out, json_dir
            )
            print(f'[{name}] running', file=sys.stderr)
            try:
                envelope = rp.run_part(name, ctx, outputs, again)
            except (ConfigError, RuntimeError, OSError, ValueError,
                    subprocess.SubprocessError) as exc:  # fmt: skip
                print(f'[{name}] failed: {exc}', file=sys.stderr)
                failed.append(name)
                continue
            path = json_dir / f'{name}.json'
            rp.write_json(path, envelope)
            print(f'[{name}] done in {envelope["stamp"]["took_s"]:.1f} s', file=sys.stderr)
            print(path)
    try:
        names = (args.only or rp.PARTS) if args.from_json is not None else rp.PARTS
        parts = rp.load_parts(json_dir, names)
    except rp.ReportError as exc:
        return fail(str(exc))
    if not parts:
        return fail(f'no part JSON in {json_dir} ({", ".join(f"{n}.json" for n in rp.PARTS)})')
    rp.write_results(out, rp.render(parts, out, json_dir, command, outputs))
    print(out)
    if args.readme is not None:
        try:
            rp.write_readme(args.readme, parts, out, command)
        except (OSError, MarkerError) as exc:  # changed since the check at the start
            return fail(str(exc))
        print(args.readme)
    if failed:
        print(f'bench report: failed: {", ".join(failed)} (their JSON, if any, is older)',
              file=sys.stderr)  # fmt: skip
        return 1
    return 0
