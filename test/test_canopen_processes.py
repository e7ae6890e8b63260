"""The drive simulator in its own process (udp_multicast, host-local) and the bridge over DDS.

Every process is started through the ``ros_processes`` fixture and stopped by PID. The
multicast frames stay on this host (TTL 0); each test takes its own UDP port, because on
Linux every socket on a port sees every group's frames.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest
from ros_harness import wait_for

from smc_stewart.core.params import load_params
from smc_stewart.hardware import cia402
from smc_stewart.hardware.canopen_backend import CanopenBackend

PROBE = str(Path(__file__).parent / 'ros_scripts' / 'probe.py')
GROUP = '239.74.163.2'


def _port(offset: int) -> int:
    return 20000 + (os.getpid() * 7 + offset) % 20000


def _params_file(tmp_path: Path, port: int, extra: str = '') -> Path:
    path = tmp_path / 'canopen_udp.yaml'
    path.write_text(
        '/**:\n  ros__parameters:\n'
        '    canopen:\n'
        f"      bus: {{interface: udp_multicast, channel: '{GROUP}', udp_port: {port}}}\n"
        '      simulator: {in_process: false}\n'
        '      timeouts: {sdo_s: 2.0, boot_s: 5.0}\n'
        '      sync: {pdo_timeout_s: 2.0}\n'
        '      heartbeat: {consumer_timeout_s: 2.0}\n' + extra
    )
    return path


def _start_simulator(ros_processes, params: Path, *extra: str):
    sim = ros_processes.python(
        '-m', 'smc_stewart.hardware.drive_simulator', '--params', str(params), *extra,
        name='drive_simulator',
    )  # fmt: skip
    assert wait_for(lambda: 'drive simulator on' in sim.stderr(), 60.0), sim.describe()
    return sim


@pytest.mark.slow
def test_simulator_in_another_process_over_udp_multicast(ros_processes, tmp_path):
    port = _port(1)
    params_file = _params_file(tmp_path, port)
    _start_simulator(ros_processes, params_file)
    params = load_params(('system', 'platform', 'limb', 'bridge', 'canopen'), [params_file])
    backend = CanopenBackend(params)
    try:
        for _ in range(5):
            backend.advance()
            backend.read()
            backend.apply(np.full(6, 0.01), np.full(6, 20.0))
        assert backend._state == [cia402.OPERATION_ENABLED] * 6
        for _ in range(50):
            backend.advance()
            macro, tip = backend.read()
            backend.apply(np.full(6, 0.01), np.full(6, 20.0))
        assert backend.check_faults() == ''
        assert np.all(macro > 0.0)  # pushed out by the motor current
        assert np.all(tip > macro)  # and the piezo extended at 20 V
    finally:
        backend.close()


def _probe(ros_processes, *args, timeout=90):
    proc = ros_processes.python(PROBE, *args, name=f'probe_{args[0]}')
    assert proc.wait(timeout) is not None, proc.describe()
    return json.loads(proc.stdout().strip().splitlines()[-1])


@pytest.mark.ros
@pytest.mark.slow
def test_fault_in_one_drive_holds_every_limb_through_the_bridge(ros_processes, tmp_path):
    params = _params_file(
        tmp_path,
        _port(2),
        '    watchdog: {stale_limit_periods: 5}\n'
        '    lockstep: {timeout_s: 0.1}\n'
        '    diagnostics_period_s: 0.2\n',
    )
    control = tmp_path / 'control'
    os.mkfifo(control)
    _start_simulator(ros_processes, params, '--control', str(control))
    launch = ros_processes.python(
        '-m', 'smc_stewart.cli', 'launch', '--lockstep', '--backend', 'canopen',
        '--params', str(params), '--log-dir', str(tmp_path / 'logs'), name='launch',
    )  # fmt: skip
    assert _probe(ros_processes, 'running', '120', timeout=180)['ok'], launch.describe()
    with open(control, 'w') as pipe:
        pipe.write('fault drive_fault 3\n')
    hold = _probe(ros_processes, 'wait-hold', '60')
    assert hold['ok'], hold
    bridge = hold['bridge']
    assert bridge['_level'] == 2  # ERROR
    assert 'drive of limb 3 (node 3): FAULT' in bridge['_message'], bridge['_message']
    assert 'EMCY 0x2310' in bridge['_message']
    effort = np.array(hold['effort']).reshape(6, 2)
    assert np.all(effort[:, 0] == 0.0)  # every limb holds, not only limb 3
    # Recovery is explicit: the drive is reset while held, then /bridge/enable resumes.
    assert wait_for(lambda: _probe(ros_processes, 'enable').get('success'), 90.0, interval_s=1.0)
    assert _probe(ros_processes, 'running', '60')['ok']
