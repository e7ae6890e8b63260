"""How a node process ends (nodes.common.run_nodes): Ctrl-C and SIGTERM stop the spin, exit 0,
and no later signal cuts the shutdown path short (the bridge puts the drives in a safe hold
there)."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
from ros_harness import wait_for

pytestmark = pytest.mark.ros

SCRIPT = str(Path(__file__).parent / 'ros_scripts' / 'slow_shutdown_node.py')


def _wait_for_line(proc, line: str, timeout_s: float = 30.0) -> None:
    seen = wait_for(lambda: line in proc.stdout().splitlines() or not proc.running(), timeout_s)
    assert seen and proc.running(), proc.describe()


@pytest.mark.parametrize('first', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_stop_signal_ends_the_process_with_exit_code_0(ros_processes, first):
    proc = ros_processes.python(SCRIPT, '0', name='node')
    _wait_for_line(proc, 'spinning')
    proc.send(first)
    assert proc.wait(10) == 0, proc.describe()
    assert proc.stdout().splitlines()[-2:] == ['cleanup started', 'cleanup done']
    stderr = proc.stderr()
    assert 'Traceback' not in stderr, proc.describe()
    # The signal shut the context down before the cleanup: its log line still reaches
    # stderr, without rcl's complaint that it could not go to /rosout.
    assert 'cleanup logged' in stderr, proc.describe()
    assert 'Failed to publish log message to rosout' not in stderr, proc.describe()


@pytest.mark.parametrize('second', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_second_signal_during_the_shutdown_does_not_cut_it_short(ros_processes, second):
    # Python's own SIGINT handler raised KeyboardInterrupt inside the shutdown path: the
    # process died there (exit code -2) before its on_shutdown had finished.
    proc = ros_processes.python(SCRIPT, '1.5', name='node')
    _wait_for_line(proc, 'spinning')
    proc.send(signal.SIGINT)
    _wait_for_line(proc, 'cleanup started')
    proc.send(second)
    assert proc.wait(10) == 0, proc.describe()
    assert proc.stdout().splitlines()[-1] == 'cleanup done', proc.describe()
    assert 'Traceback' not in proc.stderr(), proc.describe()


def test_a_teardown_that_hangs_in_the_middleware_ends_the_process_with_its_stacks(ros_processes):
    # Fast DDS can deadlock destroying a participant (nodes.common.bounded_teardown): the
    # process must end by itself, after its on_shutdown, saying where it hung.
    from smc_stewart.nodes.common import TEARDOWN_TIMEOUT_S

    proc = ros_processes.python(SCRIPT, '0', 'hang-teardown', name='node')
    _wait_for_line(proc, 'spinning')
    start = time.monotonic()
    proc.send(signal.SIGINT)
    assert proc.wait(TEARDOWN_TIMEOUT_S + 20) == 1, proc.describe()
    assert time.monotonic() - start >= TEARDOWN_TIMEOUT_S
    assert proc.stdout().splitlines()[-3:] == ['cleanup started', 'cleanup done', 'teardown hangs']
    stderr = proc.stderr()
    assert 'Timeout' in stderr and 'destroy_node' in stderr, proc.describe()


def test_the_graph_ends_when_its_launcher_is_killed(ros_processes):
    # The graph's processes run in sessions of their own (a terminal's Ctrl-C reaches the
    # launcher only): without a parent-death signal a killed launcher left them running.
    import json
    import os

    script = str(Path(__file__).parent / 'ros_scripts' / 'orphaning_launcher.py')
    launcher = ros_processes.python(script, name='launcher')
    assert wait_for(lambda: launcher.stdout().strip() != '', 30.0), launcher.describe()
    pids = list(json.loads(launcher.stdout()).values())

    def alive(pid: int) -> bool:
        try:
            with open(f'/proc/{pid}/stat') as f:
                return f.read().split()[2] != 'Z'
        except FileNotFoundError:
            return False

    assert all(alive(pid) for pid in pids)
    launcher.send(signal.SIGKILL)
    try:
        assert wait_for(lambda: not any(alive(pid) for pid in pids), 10.0), pids
    finally:
        for pid in pids:  # whatever the outcome, nothing of this test stays behind
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
