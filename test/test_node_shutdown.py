"""How a node process ends (nodes.common.run_nodes): Ctrl-C and SIGTERM stop the spin, exit 0,
and no later signal cuts the shutdown path short (the bridge puts the drives in a safe hold
there)."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

SCRIPT = str(Path(__file__).parent / 'ros_scripts' / 'slow_shutdown_node.py')


def _wait_for_line(proc, line: str, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while line not in proc.stdout().splitlines():
        assert proc.running(), proc.describe()
        assert time.monotonic() < deadline, proc.describe()
        time.sleep(0.02)


@pytest.mark.parametrize('first', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_stop_signal_ends_the_process_with_exit_code_0(ros_processes, first):
    proc = ros_processes.python(SCRIPT, '0', name='node')
    _wait_for_line(proc, 'spinning')
    proc.send(first)
    assert proc.wait(10) == 0, proc.describe()
    assert proc.stdout().splitlines()[-2:] == ['cleanup started', 'cleanup done']
    assert 'Traceback' not in proc.stderr(), proc.describe()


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
