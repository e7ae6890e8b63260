"""``bench rate`` with nodes replaced by a C program that does only their messaging: how much
compiled shells would buy on this machine, and the floors of the design itself.

Usage: ``.venv/bin/python tools/perf/bench_rate_c_probes.py [--rate HZ] [--duration S]
[--all [--lockstep] [--composed [--core [--vectorised] [--params FILE]]]]
[--bridge-work-us US] [--trajectory-work-us US] [--controller-work-us US]``.

Default: the six limb controllers are probes, the bridge and the trajectory the real Python
nodes, and the JSON is ``smc-stewart bench rate``'s. ``--all``: every process of the graph is
a probe (bridge, trajectory, six controllers: the same topics, message sizes, QoS and
process count, no computation unless ``--*-work-us`` burns some CPU per tick); the probe
bridge counts on-time ticks, period jitter and command latency as the Python bridge does and
the JSON is its figures plus every process's CPU share: what the separate-process design
costs on this machine before any of our code runs.

``--all --lockstep``: the same eight probes stepping in lockstep as the graph does under
``use_sim_time`` (the bridge starts tick k + 1 once all six commands for k are in; ``/clock``
reaches the trajectory, which answers with the next references, and the controllers, which
never wait on it); the JSON gives simulated seconds per wall second at 1 kHz.

``--all --composed``: the eight nodes in one probe process and one thread (as
``smc_stewart.nodes.composed``), the trajectory and the controllers served between the
bridge's ticks. ``--core``: the package's real per-tick computation
(``tools/perf/rcl_probe/core_work.py`` in an embedded interpreter: the simulated limbs and the
forward kinematics in the bridge's place, the planner in the trajectory's, each limb's law
in its controller's; ``--vectorised``: the six laws as one controller stepped by the first)
instead of burnt CPU: compiled shells around the numpy core, measured. ``--params``: files
for that computation (the 2 kHz loop needs ``config/presets/rate_2000hz.yaml``'s gains).

``tools/perf/rcl_probe/probe.c`` is built with the system C compiler against the rcl headers and
libraries the ROS 2 wheels install into the venv (``include/``, ``lib/``; rclcpp is not on
PyPI, rcl is); every message is a template encoded by the package's own layouts, with the
stamp overwritten (a controller answers a state with a fixed command, 0 A and 38.2 V,
carrying the state's stamp). The wheels' ``rmw_dds_common`` library links the Python C API,
so the probe links ``libpython`` in any case; only ``composed-core`` initialises it (and only
a build that found ``Python.h`` has that role).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import sysconfig
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from smc_stewart import launcher
from smc_stewart.benchmarks import rate
from smc_stewart.interfaces import N_LIMBS
from smc_stewart.nodes import messages as m

HERE = Path(__file__).resolve().parent
SOURCE = HERE / 'rcl_probe' / 'probe.c'


def build(out_dir: Path) -> Path:
    """Compile the probe against the venv's rcl; returns the executable."""
    prefix = Path(sys.prefix)
    site = Path(sysconfig.get_paths()['purelib'])
    include = [f'-I{d}' for d in sorted((prefix / 'include').iterdir()) if d.is_dir()]
    vendored = sorted(site.glob('ros_*.libs'))  # the wheels' private copies of tinyxml2, ...
    python_h = Path(sysconfig.get_paths()['include']) / 'Python.h'  # composed-core only
    if python_h.exists():
        include += [f'-I{python_h.parent}', '-DWITH_PYTHON']
    py_lib = sysconfig.get_config_var('LIBDIR')
    py_name = sysconfig.get_config_var('LDLIBRARY').removeprefix('lib').split('.so')[0]
    exe = out_dir / 'probe'
    cmd = [
        'cc', '-O2', '-Wno-unused-result', '-o', str(exe), str(SOURCE),
        *include, f'-L{prefix / "lib"}', f'-Wl,-rpath,{prefix / "lib"}', f'-Wl,-rpath,{py_lib}',
        *[f'-Wl,-rpath-link,{d}' for d in vendored], '-Wl,--allow-shlib-undefined',
        '-Wl,--no-as-needed', f'-L{py_lib}', f'-l{py_name}', '-lrcl', '-lrmw', '-lrcutils',
        '-lsensor_msgs__rosidl_typesupport_c', '-lgeometry_msgs__rosidl_typesupport_c',
        '-lrosgraph_msgs__rosidl_typesupport_c', '-lrosidl_runtime_c', '-lm',
    ]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f'building {SOURCE.name} failed:\n{done.stderr[-3000:]}')
    os.environ['LD_LIBRARY_PATH'] = os.pathsep.join(
        [str(prefix / 'lib'), *map(str, vendored), os.environ.get('LD_LIBRARY_PATH', '')]
    )
    # Templates of the graph's per-tick messages, encoded by the package's own layouts.
    for limb in range(1, N_LIMBS + 1):
        (out_dir / f'command_{limb}.bin').write_bytes(
            m.COMMAND_LAYOUTS[limb].encode(0, effort=[0.0, 38.2])
        )
    six, twelve = [0.0] * N_LIMBS, [0.0] * (2 * N_LIMBS)
    (out_dir / 'state.bin').write_bytes(m.STATE_LAYOUT.encode(0, position=twelve, effort=twelve))
    (out_dir / 'reference.bin').write_bytes(
        m.REFERENCE_LAYOUT.encode(0, position=six, velocity=six)
    )
    (out_dir / 'pose.bin').write_bytes(m.POSE_LAYOUT.encode(0, [0.0, 0.0, 0.25], [0, 0, 0, 1]))
    (out_dir / 'clock.bin').write_bytes(m.CLOCK_LAYOUT.encode(0))
    return exe


# How run_all_probes runs the graph: eight processes in real time or in lockstep, or one
# process with CPU burnt (composed) or the package's computation (composed-core), in real
# time or in lockstep.
GRAPHS = (
    'separate', 'lockstep', 'composed', 'composed-core', 'composed-lockstep',
    'composed-core-lockstep',
)  # fmt: skip


def run_all_probes(
    exe: Path, work: Path, graph: str, rate_hz: float, duration_s: float,
    work_us: dict[str, float],
) -> dict:  # fmt: skip
    """Every node of the graph a probe; the probe bridge's figures and the CPU shares.

    ``graph``: one of :data:`GRAPHS` (``lockstep``: stepped as under ``use_sim_time``,
    ``rate_hz`` unused, stamps are 1 ms ticks). ``work_us``: CPU burnt per tick by the
    ``bridge``, the ``trajectory`` and each ``controller`` (a compiled node's computation,
    emulated; unused by ``composed-core``).
    """
    if graph not in GRAPHS:
        raise ValueError(f'graph must be one of {GRAPHS}, got {graph!r}')
    composed = graph.startswith('composed')
    warmup_s = 3.0  # discovery and the first samples
    state, pose, ref = (str(work / f) for f in ('state.bin', 'pose.bin', 'reference.bin'))
    if graph.startswith('composed-core'):
        os.environ['PYTHONPATH'] = os.pathsep.join(
            [str(HERE / 'rcl_probe'), *sys.path[1:], os.environ.get('PYTHONPATH', '')]
        )  # the embedded interpreter finds core_work.py and the venv's packages
        timing = [] if graph.endswith('lockstep') else [f'{rate_hz:g}']
        argv = {'bridge': [graph, *timing, f'{warmup_s:g}', f'{duration_s:g}', str(work)]}
    elif graph.startswith('composed'):
        timing = [] if graph.endswith('lockstep') else [f'{rate_hz:g}']
        argv = {
            'bridge': [graph, *timing, f'{warmup_s:g}', f'{duration_s:g}', str(work)]
            + [f'{work_us[role]:g}' for role in ('bridge', 'trajectory', 'controller')]
        }
    elif graph == 'lockstep':
        argv = {
            'bridge': ['bridge-lockstep', f'{warmup_s:g}', f'{duration_s:g}', state, pose]
            + [str(work / 'clock.bin'), f'{work_us["bridge"]:g}'],
            'trajectory': ['trajectory-lockstep', ref, pose, f'{work_us["trajectory"]:g}'],
        }
    else:
        argv = {
            'bridge': ['bridge', f'{rate_hz:g}', f'{warmup_s:g}', f'{duration_s:g}', state, pose]
            + [f'{work_us["bridge"]:g}'],
            'trajectory': ['trajectory', f'{rate_hz:g}', ref, pose, f'{work_us["trajectory"]:g}'],
        }
    for limb in range(1, N_LIMBS + 1 if not composed else 1):
        argv[f'limb_controller_{limb}'] = [
            'controller-lockstep' if graph == 'lockstep' else 'controller', str(limb),
            str(work / f'command_{limb}.bin'), f'{work_us["controller"]:g}',
        ]  # fmt: skip

    @dataclass
    class Probe(launcher.ProcessSpec):
        def command(self) -> list[str]:
            return [str(exe), *self.app_args]

    processes = launcher.GraphProcesses(
        [Probe(name, 'probe', [], args) for name, args in argv.items()], log_dir=work / 'logs'
    )
    processes.start()
    try:
        time.sleep(warmup_s)
        cpu0 = {name: rate._cpu_s(pid) for name, pid in processes.pids().items()}
        t0 = time.monotonic()
        processes.procs['bridge'].wait(duration_s + 60.0)  # it exits after its window
        wall = time.monotonic() - t0
        cpu1 = {name: rate._cpu_s(pid) for name, pid in processes.pids().items()}
    finally:
        processes.stop()
    log = (work / 'logs' / 'bridge.log').read_text().splitlines()
    figures = [line for line in log if line.startswith('{')]
    if not figures:
        tail = '\n'.join(log[-15:])
        raise RuntimeError(f'the probe bridge reported no figures; its log ends:\n{tail}')
    result = {}
    for line in figures:  # the bridge's figures, then (composed-core) the core's report
        result.update(json.loads(line))
    result['cpu_share'] = {
        name: round((cpu1[name] - cpu0[name]) / wall, 3) for name in cpu1 if name != 'bridge'
    }
    result['cpu_share']['graph' if composed else 'bridge'] = result.pop('bridge_cpu_share')
    result['graph'] = graph
    result['composed'] = composed
    core = graph.startswith('composed-core')
    result['computation'] = 'core_work.py' if core else 'burnt'
    result['work_us'] = None if core else work_us
    result['cores'] = os.cpu_count()
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument(
        '--all', action='store_true', help='every process a probe (the messaging floor)'
    )
    parser.add_argument(
        '--lockstep', action='store_true', help='with --all: step in lockstep (simulated time)'
    )
    parser.add_argument(
        '--composed', action='store_true', help='with --all: the eight nodes in one process'
    )
    parser.add_argument(
        '--core', action='store_true',
        help="with --all --composed: the package's real computation instead of burnt CPU",
    )  # fmt: skip
    parser.add_argument(
        '--params', action='append', default=[], metavar='FILE',
        help='with --core: parameter files for the computation (e.g. the 2 kHz preset)',
    )  # fmt: skip
    parser.add_argument(
        '--vectorised', action='store_true',
        help='with --core: the six laws stepped as one vectorised controller',
    )  # fmt: skip
    roles = ('bridge', 'trajectory', 'controller')
    for role in roles:
        parser.add_argument(
            f'--{role}-work-us', type=float, default=0.0, metavar='US',
            help=f'with --all: CPU the {role} probe burns per tick (emulated computation)',
        )  # fmt: skip
    args = parser.parse_args()
    work_us = {role: getattr(args, f'{role}_work_us') for role in roles}
    if (args.lockstep or args.composed or any(work_us.values())) and not args.all:
        parser.error('--lockstep, --composed and --*-work-us need --all')
    if args.core and not (args.all and args.composed):
        parser.error('--core needs --all --composed')
    if args.core and any(work_us.values()):
        parser.error('--core runs the computation itself: no --*-work-us with it')
    if (args.params or args.vectorised) and not args.core:
        parser.error('--params and --vectorised need --core')
    os.environ['SMC_PROBE_PARAMS'] = os.pathsep.join(str(Path(f).resolve()) for f in args.params)
    os.environ['SMC_PROBE_VECTORISED'] = '1' if args.vectorised else '0'
    work = Path(tempfile.mkdtemp(prefix='smc_stewart_c_probes_'))
    exe = build(work)
    if args.all:
        graph = ('composed-core' if args.core else 'composed') if args.composed else ''
        if args.lockstep:
            graph = f'{graph}-lockstep' if graph else 'lockstep'
        graph = graph or 'separate'
        result = run_all_probes(exe, work, graph, args.rate, args.duration, work_us)
        if args.core:
            result.update(core_params=args.params, core_laws_vectorised=args.vectorised)
        print(json.dumps(result, indent=1))
        return 0

    @dataclass
    class ProbeSpec(launcher.ProcessSpec):
        def command(self) -> list[str]:
            limb = self.app_args[0]
            return [str(exe), 'controller', limb, str(work / f'command_{limb}.bin')]

    def specs(*a, **k):
        return [
            ProbeSpec(s.name, 'probe', [], [s.name.rsplit('_', 1)[1]])
            if s.name.startswith('limb_controller_')
            else s
            for s in launcher.graph_specs(*a, **k)
        ]

    result = rate.run_rate_benchmark(args.rate, args.duration, False, [], work, specs=specs)
    result['probe_cpu_per_state'] = [
        line.strip()
        for limb in range(1, N_LIMBS + 1)
        for line in (work / 'logs' / f'limb_controller_{limb}.log').read_text().splitlines()
        if 'per state' in line
    ]
    print(json.dumps(result, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
