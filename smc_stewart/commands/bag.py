"""Bag verbs: ``record``, ``play``, ``info``, ``plot``, ``export`` and ``bag recover``.

``record`` and ``play`` run the recorder / player node in this process. Every bag error
(missing, unfinished, corrupt, unwritable) is one line on stderr and exit code 1.
"""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ['register']

EXIT_BAG_ERROR = 1


def _bag_errors(fn):
    """Run a verb; turn BagError / ConfigError into one stderr line and exit code 1."""

    def run(args: argparse.Namespace) -> int:
        from smc_stewart.bag.errors import BagError
        from smc_stewart.core.params import ConfigError

        try:
            return fn(args)
        except (BagError, ConfigError) as exc:
            print(f'smc-stewart {args.verb}: {exc}', file=sys.stderr)
            return EXIT_BAG_ERROR

    return run


def _record(args: argparse.Namespace) -> int:
    from smc_stewart.nodes.recorder import run_recorder

    extra = {}
    if args.compression is not None:
        extra['bag.compression'] = args.compression
    if args.max_file_size is not None:
        extra['bag.max_file_size_bytes'] = args.max_file_size
    if args.max_file_duration is not None:
        extra['bag.max_file_duration_s'] = args.max_file_duration
    if args.deterministic:
        extra['bag.deterministic'] = True
    return run_recorder(
        args.out_dir,
        args.topics,
        ros_args=args.ros_args,
        params_files=args.params or (),
        use_sim_time=args.use_sim_time,
        duration_s=args.duration,
        extra=extra,
    )


def _play(args: argparse.Namespace) -> int:
    from smc_stewart.nodes.player import run_player

    return run_player(
        args.bag,
        rate=args.rate,
        loop=args.loop,
        topics=args.topics or (),
        start_offset_s=args.start_offset,
        clock=args.clock,
        delay_s=args.delay,
        wait_for_subscribers=args.wait_for_subscribers,
        ros_args=args.ros_args,
        params_files=args.params or (),
    )


def _info(args: argparse.Namespace) -> int:
    from smc_stewart.bag.info import bag_info, format_info

    info = bag_info(args.bag)
    if args.json:
        print(json.dumps(info))
    else:
        print(format_info(info))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from smc_stewart.bag.plot import plot_bag

    out = plot_bag(args.bag, args.out_png, args.topic or ())
    print(f'wrote {out}', file=sys.stderr)
    return 0


def _export(args: argparse.Namespace) -> int:
    from smc_stewart.bag.export import export_csv

    paths = export_csv(args.bag, args.csv, args.topics or None)
    for topic, path in paths.items():
        print(f'{topic} -> {path}', file=sys.stderr)
    return 0


def _recover(args: argparse.Namespace) -> int:
    from smc_stewart.bag.recover import recover_bag

    report = recover_bag(args.bag)
    for f in report.files:
        detail = f', {f.lost_bytes} bytes lost at the end ({f.reason})' if f.lost_bytes else ''
        print(f'{f.path}: {f.status}, {f.message_count} messages{detail}', file=sys.stderr)
    if args.json:
        print(
            json.dumps(
                {
                    'bag': str(report.bag_dir),
                    'recovered': report.recovered,
                    'message_count': report.message_count,
                    'files': [vars(f) for f in report.files],
                }
            )
        )
    return 0


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f'{text} is not > 0')
    return value


def _non_negative_float(text: str) -> float:
    value = float(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f'{text} is negative')
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the bag verbs to the ``smc-stewart`` parser."""
    rec = subparsers.add_parser(
        'record',
        help='record topics to a rosbag2 MCAP bag directory',
        description='Record topics (default: all, including ones that appear later) into a '
        'rosbag2 bag directory: metadata.yaml + .mcap. Ctrl-C or SIGTERM closes the bag. '
        'Log time is the wall clock; for a lockstep graph (launch --lockstep, simulated time '
        'on /clock) add --use-sim-time, or the bag is timed by the wall clock, not by the '
        "graph's simulated time.",
    )
    rec.add_argument('out_dir', metavar='OUT_DIR', help='bag directory to create')
    rec.add_argument('topics', nargs='*', metavar='TOPIC', help='topics (default: all)')
    rec.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default=None)
    rec.add_argument(
        '--max-file-size',
        type=int,
        default=None,
        metavar='BYTES',
        help='split files by size (default bag.max_file_size_bytes, 128 MiB; 0: never); '
        "the open file's index is held in memory, so splitting bounds a long run's memory",
    )
    rec.add_argument(
        '--max-file-duration',
        type=_non_negative_float,
        default=None,
        metavar='S',
        help='split files by log-time span [s]',
    )
    rec.add_argument(
        '--duration', type=_positive_float, default=None, metavar='S', help='stop after S s'
    )
    rec.add_argument(
        '--use-sim-time',
        action='store_true',
        help='log time from /clock: needed with a lockstep graph (launch --lockstep)',
    )
    rec.add_argument(
        '--deterministic',
        action='store_true',
        help='reproducible content: publish time = receive time, stable order per instant',
    )
    rec.add_argument('--params', action='append', metavar='FILE', help='ROS 2 parameter file')
    rec.set_defaults(func=_bag_errors(_record))

    play = subparsers.add_parser(
        'play',
        help='replay a bag with its original timing and QoS',
        description='Republish a bag with its original timing and QoS.',
    )
    play.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    play.add_argument('--rate', type=_positive_float, default=1.0, metavar='R')
    play.add_argument('--loop', action='store_true')
    play.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics')
    play.add_argument(
        '--start-offset',
        type=_non_negative_float,
        default=0.0,
        metavar='S',
        help='skip the first S seconds',
    )
    play.add_argument('--clock', action='store_true', help='publish /clock with the bag time')
    play.add_argument(
        '--delay',
        type=_non_negative_float,
        default=None,
        metavar='S',
        help='wait S s before the first message (default bag.playback_delay_s)',
    )
    play.add_argument(
        '--wait-for-subscribers',
        action='store_true',
        help='first wait until every topic has a subscriber (bag.playback_wait_timeout_s)',
    )
    play.add_argument('--params', action='append', metavar='FILE', help='ROS 2 parameter file')
    play.set_defaults(func=_bag_errors(_play))

    info = subparsers.add_parser(
        'info', help='topics, types, counts and duration of a bag', description=bag_info_doc()
    )
    info.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    info.add_argument('--json', action='store_true', help='one JSON object on stdout')
    info.set_defaults(func=_bag_errors(_info))

    plot = subparsers.add_parser(
        'plot',
        help='reference vs measured pose and tracking errors of a bag',
        description='Plot platform pose reference vs measured and limb tracking errors.',
    )
    plot.add_argument('bag', metavar='BAG')
    plot.add_argument('out_png', metavar='OUT.png')
    plot.add_argument(
        '--topic', action='append', metavar='TOPIC', help="extra panel with a topic's fields"
    )
    plot.set_defaults(func=_bag_errors(_plot))

    export = subparsers.add_parser(
        'export', help='per-topic CSV export of a bag', description='One CSV file per topic.'
    )
    export.add_argument('bag', metavar='BAG')
    export.add_argument('--csv', required=True, metavar='DIR', help='output directory')
    export.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics')
    export.set_defaults(func=_bag_errors(_export))

    bag = subparsers.add_parser('bag', help='bag maintenance (recover)')
    bag_sub = bag.add_subparsers(dest='bag_verb', metavar='SUBVERB', required=True)
    recover = bag_sub.add_parser(
        'recover',
        help='make a bag whose recorder was killed readable',
        description='Rewrite unfinished .mcap files from what is on disk and write metadata.yaml.',
    )
    recover.add_argument('bag', metavar='BAG', help='bag directory')
    recover.add_argument('--json', action='store_true', help='one JSON object on stdout')
    recover.set_defaults(func=_bag_errors(_recover))


def bag_info_doc() -> str:
    return (
        'Topics, types, message counts, duration, start/end and offered QoS of a bag. '
        '--json prints one object: path, storage_identifier, files, size_bytes, '
        'message_count, start_ns, end_ns, duration_s, topics {name: {type, count, '
        'serialization_format, type_description_hash, qos}}.'
    )
