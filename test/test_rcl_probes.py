"""tools/perf/bench_rate_c_probes.py --all: the graph as C messaging probes (eight processes or
one, in real time or in lockstep, with CPU burnt or the package's computation embedded).

The probes are a measurement tool (the floor tables of docs/performance_history.md), not part
of the package; this checks that they still build against the wheels' rcl, close the loop
over DDS each way, and that what they count adds up. Opt-in (``make perf-check``: it needs a C
compiler). No assertion on speed: every check holds on a machine of any speed (the window is
whole periods of the probe bridge's timer grid, each a tick or a missed one; the core's
lockstep calls are reproduced in Python).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from smc_stewart.interfaces import N_LIMBS

PERF = Path(__file__).resolve().parents[1] / 'tools' / 'perf'
SCRIPT = PERF / 'bench_rate_c_probes.py'
WINDOW_S = 1.0  # --duration

pytestmark = [
    pytest.mark.perf,
    pytest.mark.skipif(shutil.which('cc') is None, reason='no C compiler (cc)'),
]
needs_python_h = pytest.mark.skipif(
    not (Path(sysconfig.get_paths()['include']) / 'Python.h').exists(), reason='no Python.h'
)


def _run(ros_domain, *args: str) -> dict:
    done = subprocess.run(
        [sys.executable, str(SCRIPT), '--all', '--duration', f'{WINDOW_S:g}', *args],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


def _check_real_time_counts(result: dict, rate_hz: float) -> None:
    """What the probe bridge counts adds up, at any speed of the machine."""
    assert result['rate_hz'] == rate_hz
    assert result['expected_ticks'] == int(WINDOW_S * rate_hz)
    # Every period of the window is a tick or a missed one, however late the ticks ran.
    assert result['ticks'] + result['missed_ticks'] == result['expected_ticks']
    # Every tick is judged: on time (all six answered the previous state) or late.
    assert result['on_time_ticks'] + result['late_ticks'] == result['ticks']
    assert result['on_time_ratio'] == round(result['on_time_ticks'] / result['ticks'], 4)
    # The commands carry the stamps of states the bridge sent: the loop closed, through all
    # six controllers, and no command names a state the bridge never published.
    assert result['commands_matched'] > 0
    assert result['commands_unmatched'] == 0


@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_real_time_probes_close_the_loop_and_count_every_period(ros_domain, composed):
    result = _run(
        ros_domain, '--rate', '200', '--controller-work-us', '5', *(['--composed'] * composed)
    )
    assert result['composed'] is composed
    assert result['graph'] == ('composed' if composed else 'separate')
    _check_real_time_counts(result, 200.0)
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
    # Simulated time is 1 ms a tick: the speed figure is the tick count over the window.
    ticks, window_s = result['ticks'], result['window_s']
    assert result['simulated_s_per_wall_s_at_1khz'] == pytest.approx(
        ticks * 1e-3 / window_s, abs=1e-3, rel=1e-2
    )


@needs_python_h
def test_composed_probe_runs_the_package_core(ros_domain):
    # At the rate the default gains are designed for (the laws run on real data here).
    result = _run(ros_domain, '--rate', '1000', '--composed', '--core', '--vectorised')
    assert result['computation'] == 'core_work.py' and result['core_laws_vectorised'] is True
    _check_real_time_counts(result, 1000.0)
    core = result['core']
    assert core['vectorised'] is True
    # The core's bridge ran once per probe tick in the window (and before and after it): the
    # setup's tick, the warm-up's and the window's.
    assert core['calls']['bridge'] >= result['ticks'] + 1
    assert core['plant_tick'] == core['calls']['bridge'] - 1


def _reproduce(calls: int, vectorised: bool) -> dict:
    """The core of a lockstep probe run, in this process: a fresh Graph (its setup ticks the
    bridge once), then ``calls - 1`` ticks of bridge, trajectory, six controllers."""
    sys.path.insert(0, str(PERF / 'rcl_probe'))
    old = {k: os.environ.get(k) for k in ('SMC_PROBE_PARAMS', 'SMC_PROBE_VECTORISED')}
    os.environ['SMC_PROBE_PARAMS'] = ''
    os.environ['SMC_PROBE_VECTORISED'] = '1' if vectorised else '0'
    try:
        import core_work

        graph = core_work.Graph(1000.0)
        for _ in range(calls - 1):
            graph.bridge()
            graph.trajectory()
            for index in range(N_LIMBS):
                graph.controller(index)
        return graph.summary()
    finally:
        sys.path.remove(str(PERF / 'rcl_probe'))
        for key, value in old.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@needs_python_h
@pytest.mark.parametrize('vectorised', [False, True], ids=['per_limb', 'vectorised'])
def test_the_lockstep_core_probe_computes_what_the_python_core_does(ros_domain, vectorised):
    """In lockstep the embedded core is called in the graph's order every tick (bridge,
    trajectory, then each controller): the same calls in Python leave the same state, bit
    for bit, whatever the number of ticks the machine managed."""
    result = _run(ros_domain, '--lockstep', '--composed', '--core', *['--vectorised'] * vectorised)
    assert result['graph'] == 'composed-core-lockstep'
    core = result['core']
    calls = core['calls']
    # One bridge call at setup, then one per stepped tick (and per stalled attempt).
    assert calls['bridge'] == 1 + result['ticks'] + result['stalls']
    assert calls['trajectory'] == calls['bridge'] - 1
    assert calls['controller'] == N_LIMBS * calls['trajectory']
    reference = _reproduce(calls['bridge'], vectorised)
    assert core == reference
    assert any(current != 0.0 for current in core['applied_current_a'])  # the laws acted
