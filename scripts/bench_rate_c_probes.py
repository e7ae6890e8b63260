"""``bench rate`` with the six limb controllers replaced by a C program that does only their
messaging: how much a compiled controller shell would buy on this machine.

Usage: ``.venv/bin/python scripts/bench_rate_c_probes.py [--rate HZ] [--duration S]``.

``scripts/rcl_probe/probe.c`` is built with the system C compiler against the rcl headers and
libraries the ROS 2 wheels install into the venv (``include/``, ``lib/``; rclcpp is not on
PyPI, rcl is). Per limb it subscribes ``/limbs/state`` and ``/limbs/reference`` with the
graph's QoS and answers every state on ``/limb_<i>/command`` with a fixed JointState
(0 A, 38.2 V) carrying the state's stamp, as the Python controller does with its law's
outputs; it prints its CPU per state on exit. The bridge and the trajectory are the real
Python nodes; the JSON is ``smc-stewart bench rate``'s. The wheels' ``rmw_dds_common``
library links the Python C API, so the probe links ``libpython`` (never initialised).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import sysconfig
import tempfile
from dataclasses import dataclass
from pathlib import Path

from smc_stewart import launcher
from smc_stewart.benchmarks import rate
from smc_stewart.nodes import messages as m

HERE = Path(__file__).resolve().parent
SOURCE = HERE / 'rcl_probe' / 'probe.c'


def build(out_dir: Path) -> Path:
    """Compile the probe against the venv's rcl; returns the executable."""
    prefix = Path(sys.prefix)
    site = Path(sysconfig.get_paths()['purelib'])
    include = [f'-I{d}' for d in sorted((prefix / 'include').iterdir()) if d.is_dir()]
    vendored = sorted(site.glob('ros_*.libs'))  # the wheels' private copies of tinyxml2, ...
    py_lib = sysconfig.get_config_var('LIBDIR')
    py_name = sysconfig.get_config_var('LDLIBRARY').removeprefix('lib').split('.so')[0]
    exe = out_dir / 'probe'
    cmd = [
        'cc', '-O2', '-Wno-unused-result', '-o', str(exe), str(SOURCE),
        *include, f'-L{prefix / "lib"}', f'-Wl,-rpath,{prefix / "lib"}', f'-Wl,-rpath,{py_lib}',
        *[f'-Wl,-rpath-link,{d}' for d in vendored], '-Wl,--allow-shlib-undefined',
        '-Wl,--no-as-needed', f'-L{py_lib}', f'-l{py_name}', '-lrcl', '-lrmw', '-lrcutils',
        '-lsensor_msgs__rosidl_typesupport_c', '-lrosidl_runtime_c',
    ]  # fmt: skip
    subprocess.run(cmd, check=True, stderr=subprocess.DEVNULL)
    os.environ['LD_LIBRARY_PATH'] = os.pathsep.join(
        [str(prefix / 'lib'), *map(str, vendored), os.environ.get('LD_LIBRARY_PATH', '')]
    )
    for limb in range(1, m.N_LIMBS + 1):
        (out_dir / f'command_{limb}.bin').write_bytes(
            m.COMMAND_LAYOUTS[limb].encode(0, effort=[0.0, 38.2])
        )
    return exe


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--duration', type=float, default=10.0)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix='smc_stewart_c_probes_'))
    exe = build(work)

    @dataclass
    class ProbeSpec(launcher.ProcessSpec):
        def command(self) -> list[str]:
            limb = self.app_args[0]
            return [str(exe), limb, str(work / f'command_{limb}.bin')]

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
        for limb in range(1, m.N_LIMBS + 1)
        for line in (work / 'logs' / f'limb_controller_{limb}.log').read_text().splitlines()
        if 'per state' in line
    ]
    print(json.dumps(result, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
