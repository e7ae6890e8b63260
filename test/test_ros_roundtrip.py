"""A real rclpy publish/subscribe round trip between two processes over DDS."""

import json
import os
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).parent / 'ros_scripts'

pytestmark = pytest.mark.ros


def test_a_node_of_the_session_is_seen_only_from_its_domain(ros_processes, ros_domain):
    """The isolation itself: a started process inherits the session's domain and discovery
    range, and a node in that domain answers pings from it but not from another domain."""
    from ros_harness import DomainLease

    assert ros_domain != 0  # 0 is where stray nodes live
    env = ros_processes.python(
        '-c', 'import json, os; print(json.dumps({k: os.environ.get(k) for k in '
        '("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}))', name='env',
    )  # fmt: skip
    assert env.wait(30) == 0, env.describe()
    assert json.loads(env.stdout()) == {
        'ROS_DOMAIN_ID': str(ros_domain),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
    }
    echo = ros_processes.python(str(SCRIPTS / 'echo_node.py'), name='echo')
    # From the session's domain: answered (so the echo node is up and discoverable).
    ping = ros_processes.python(str(SCRIPTS / 'ping_node.py'), '3', '60', name='ping_same')
    assert ping.wait(90) == 0, ping.describe() + echo.describe()
    # From another domain (one no other session holds): never answered, though it pings
    # for longer than discovery on localhost takes.
    other = DomainLease()
    try:
        assert other.domain_id != ros_domain
        ping = ros_processes.python(
            str(SCRIPTS / 'ping_node.py'), '1', '3', name='ping_other',
            env=dict(os.environ, ROS_DOMAIN_ID=str(other.domain_id)),
        )  # fmt: skip
        assert ping.wait(60) == 1, ping.describe()
    finally:
        other.release()
    result = json.loads(ping.stdout().strip().splitlines()[-1])
    assert result['sent'] > 10 and result['replies'] == []
    assert echo.running(), 'the echo node died during the exchange'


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
