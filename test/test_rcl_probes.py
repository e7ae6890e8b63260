"""scripts/bench_rate_c_probes.py --all: the graph as C messaging probes (eight processes or
one, in real time or in lockstep, with CPU burnt or the package's computation embedded).

The probes are a measurement tool (the floor tables of docs/performance_history.md), not part
of the package; this checks that they still build against the wheels' rcl and close the loop
over DDS each way.
No assertion on speed: only that the commands came back to the probe bridge.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / 'scripts' / 'bench_rate_c_probes.py'

pytestmark = pytest.mark.skipif(shutil.which('cc') is None, reason='no C compiler (cc)')


def _run(ros_domain, *args: str) -> dict:
    done = subprocess.run(
        [sys.executable, str(SCRIPT), '--all', '--duration', '1', *args],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_real_time_probes_close_the_loop(ros_domain, composed):
    result = _run(
        ros_domain, '--rate', '200', '--controller-work-us', '5', *(['--composed'] * composed)
    )
    assert result['composed'] is composed
    assert 0 < result['ticks'] <= result['expected_ticks'] + 1
    assert 0.0 < result['on_time_ratio'] <= 1.0  # the six probe controllers answered
    assert result['command_latency_p50_us'] > 0.0
    processes = {'bridge', 'trajectory', *(f'limb_controller_{i}' for i in range(1, 7))}
    assert set(result['cpu_share']) == ({'graph'} if composed else processes)
    assert result['work_us'] == {'bridge': 0.0, 'trajectory': 0.0, 'controller': 5.0}


@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_lockstep_probes_step_the_graph(ros_domain, composed):
    result = _run(ros_domain, '--lockstep', *(['--composed'] * composed))
    assert result['lockstep'] is True
    assert result['graph'] == ('composed-lockstep' if composed else 'lockstep')
    # A lockstep tick needs all six commands, each needing its reference from the
    # trajectory's answer to /clock: any tick at all proves the chain is closed.
    assert result['ticks'] > 0
    assert result['simulated_s_per_wall_s_at_1khz'] > 0.0


@pytest.mark.skipif(
    not (Path(sysconfig.get_paths()['include']) / 'Python.h').exists(), reason='no Python.h'
)
def test_composed_probe_runs_the_package_core(ros_domain):
    # At the rate the default gains are designed for (the laws run on real data here).
    result = _run(ros_domain, '--rate', '1000', '--composed', '--core', '--vectorised')
    assert result['computation'] == 'core_work.py' and result['core_laws_vectorised'] is True
    assert 0 < result['ticks'] <= result['expected_ticks'] + 1
    assert 0.0 < result['on_time_ratio'] <= 1.0
