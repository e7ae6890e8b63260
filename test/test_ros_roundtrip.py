"""A real rclpy publish/subscribe round trip between two processes over DDS."""

import json
import os
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).parent / 'ros_scripts'

pytestmark = pytest.mark.ros


def test_session_is_isolated(ros_domain):
    assert os.environ['ROS_DOMAIN_ID'] == str(ros_domain)
    assert ros_domain != 0
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_ping_is_echoed_by_another_process(ros_processes):
    echo = ros_processes.python(str(SCRIPTS / 'echo_node.py'), name='echo')
    ping = ros_processes.python(str(SCRIPTS / 'ping_node.py'), '10', '30', name='ping')
    rc = ping.wait(60)
    assert rc == 0, ping.describe() + echo.describe()
    result = json.loads(ping.stdout().strip().splitlines()[-1])
    assert len(result['replies']) >= 10
    assert all(reply.startswith('echo:') for reply in result['replies'])
    # The echoed payloads are ones we sent: the data really crossed the process boundary.
    assert {int(r.split(':')[1]) for r in result['replies']} <= set(range(result['sent']))
    assert echo.running(), 'the echo node died during the exchange'


def test_managed_processes_are_stopped_by_pid(ros_processes):
    echo = ros_processes.python(str(SCRIPTS / 'echo_node.py'), name='echo')
    assert echo.running()
    rc = echo.stop()
    assert not echo.running()
    assert rc is not None
    with pytest.raises(ProcessLookupError):
        os.kill(echo.pid, 0)
