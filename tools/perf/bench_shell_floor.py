"""What the rclpy shells cost with a free core: the real graph, its computation replaced.

Usage: ``.venv/bin/python tools/perf/bench_shell_floor.py [--rate HZ] [--duration S]
[--composed] [--lockstep] [--params FILE] [--pairs N]``.

Runs ``smc-stewart bench rate`` (real time) or ``smc-stewart demo`` (``--lockstep``) ``N``
times each way, alternating: the graph as it is ("core"), and the same graph with
``tools/perf/shell_floor/sitecustomize.py`` in every process ("floor": the simulated limbs,
the kinematics, the planner and the laws return their first result; the executor, DDS, the
CDR decode / encode and the nodes' own logic run as they are). The floor is what a compiled
core inside the rclpy shells could at best reach; the C probes
(``tools/perf/bench_rate_c_probes.py --all``) give the same with compiled shells. Prints one
JSON object: each run's figures (``on_time_ratio``, ``ticks``, ``held_ratio``, CPU shares;
lockstep: simulated s per wall s) and the medians per way.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
FLOOR_PATH = HERE / 'shell_floor'
REAL_TIME_KEYS = ('ticks', 'expected_ticks', 'on_time_ratio', 'held_ratio',
                  'period_jitter_p99_us', 'command_latency_p50_us', 'cpu_share')  # fmt: skip


def _env(floor: bool) -> dict:
    env = dict(os.environ)
    env.pop('SMC_SHELL_FLOOR', None)
    if floor:
        env['SMC_SHELL_FLOOR'] = '1'
        env['PYTHONPATH'] = os.pathsep.join(
            p for p in (str(FLOOR_PATH), env.get('PYTHONPATH', '')) if p
        )
    return env


def run_once(args, floor: bool, work: Path) -> dict:
    cli = [sys.executable, '-m', 'smc_stewart.cli']
    params = [a for f in args.params for a in ('--params', f)]
    if args.lockstep:
        cmd = cli + ['demo', '--out', str(work), '--no-plot'] + params
        if args.composed:
            cmd.append('--composed')
    else:
        cmd = cli + ['bench', 'rate', '--rate', str(args.rate), '--duration', str(args.duration),
                     '--work-dir', str(work)] + params  # fmt: skip
        if args.composed:
            cmd.append('--composed')
    proc = subprocess.run(cmd, env=_env(floor), capture_output=True, text=True, timeout=900)
    if proc.returncode != 0:
        raise RuntimeError(f'{" ".join(cmd)} exited {proc.returncode}:\n{proc.stderr[-2000:]}')
    if args.lockstep:
        metrics = json.loads((work / 'metrics.json').read_text())
        return {'simulated_s_per_wall_s': metrics['simulated_s_per_wall_s'],
                'run_wall_time_s': metrics['run_wall_time_s']}  # fmt: skip
    result = json.loads(proc.stdout)
    return {k: result[k] for k in REAL_TIME_KEYS if k in result}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--rate', type=float, default=1000.0)
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--composed', action='store_true')
    ap.add_argument('--lockstep', action='store_true', help='smc-stewart demo (1 kHz, lockstep)')
    ap.add_argument('--params', action='append', default=[])
    ap.add_argument('--pairs', type=int, default=2)
    args = ap.parse_args(argv)
    if args.lockstep and args.rate != 1000.0:
        ap.error('--lockstep runs the demo at its configured 1 kHz; --rate does not apply')
    if args.pairs < 1:
        ap.error('--pairs must be at least 1')
    runs = {'core': [], 'floor': []}
    with tempfile.TemporaryDirectory(prefix='shell_floor_') as tmp:
        for i in range(args.pairs):
            for way in ('core', 'floor'):
                work = Path(tmp) / f'{way}_{i}'
                runs[way].append(run_once(args, way == 'floor', work))
                print(f'{way} {i + 1}/{args.pairs}: {runs[way][-1]}', file=sys.stderr, flush=True)
    key = 'simulated_s_per_wall_s' if args.lockstep else 'on_time_ratio'
    summary = {
        'rate_hz': args.rate,
        'composed': args.composed,
        'lockstep': args.lockstep,
        'params': args.params,
        'runs': runs,
        f'median_{key}': {way: statistics.median(r[key] for r in rs) for way, rs in runs.items()},
    }
    if not args.lockstep:
        summary['median_held_ratio'] = {
            way: statistics.median(r['held_ratio'] for r in rs) for way, rs in runs.items()
        }
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
