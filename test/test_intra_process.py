"""Intra-process delivery between GraphNodes composed in one process (nodes.intra_process).

Each case runs ``ros_scripts/intra_process_probe.py`` in a process of its own (the Fast DDS
participant profile that makes the process ignore its own endpoints must be set before the
process first touches DDS), with delivery on and off side by side: the listeners must get the
same messages in the same order either way, and a subscriber in another process every one.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
from ros_harness import wait_for

pytestmark = pytest.mark.ros

SCRIPTS = Path(__file__).parent / 'ros_scripts'
COUNT = 40
BURST = 20
DEPTH = 10


def _probe(ros_processes, mode: str, *extra: str) -> dict:
    proc = ros_processes.python(
        str(SCRIPTS / 'intra_process_probe.py'), '--intra-process', mode, '--count', str(COUNT),
        *extra, name=f'probe_{mode}',
    )  # fmt: skip
    assert proc.wait(90.0) == 0, proc.describe()
    return json.loads(proc.stdout().strip().splitlines()[-1])


@pytest.mark.parametrize('mode', ['on', 'off'])
def test_local_listeners_get_every_message_in_order_with_the_depth_of_their_queue(
    ros_processes, mode
):
    result = _probe(ros_processes, mode)
    singles = [float(k) for k in range(1, COUNT + 1)]
    # The burst of 20 published in one callback overflows the depth-10 queues: the oldest
    # are dropped, as the middleware's KEEP_LAST queue drops them.
    kept = [float(k) for k in range(COUNT + BURST - DEPTH + 1, COUNT + BURST + 1)]
    assert result['raw'] == singles + kept  # raw bytes
    assert result['obj'] == singles + kept  # message objects
    assert result['shallow'] == [float(k) for k in range(COUNT + BURST - 2, COUNT + BURST + 1)]
    assert result['late'] == ['latched before any listener']  # TRANSIENT_LOCAL late joiner
    if mode == 'on':
        # Handed over in the turn it was published, and nothing went to DDS: no one outside.
        assert result['handled_in_a_later_turn'] == 0
        assert result['sent_to_dds'] == 0
        assert result['dds_subscription_count'] == 0  # local endpoints not matched in DDS
        assert result['dispatched'] >= 2 * (COUNT + DEPTH)
    else:
        assert result['dds_subscription_count'] == 3  # the three listeners, through DDS


def test_a_subscriber_outside_the_process_gets_every_message(ros_processes):
    outside = ros_processes.python(
        str(SCRIPTS / 'collect_subscriber.py'), '/ipc/numbers', name='outside'
    )
    assert wait_for(lambda: 'subscribed' in outside.stdout(), 30.0), outside.describe()
    result = _probe(ros_processes, 'on', '--wait-outside', '20')
    assert result['dds_subscription_count'] == 1, 'the outside subscriber was not matched'
    assert result['sent_to_dds'] == COUNT + BURST  # every message, also of the burst
    outside.send(signal.SIGINT)
    assert outside.wait(20.0) == 0, outside.describe()
    got = json.loads(outside.stdout().strip().splitlines()[-1])['positions']
    assert got == [float(k) for k in range(1, COUNT + BURST + 1)]
    # Locally the listeners still see the depth-10 queue semantics.
    assert result['raw'][-DEPTH:] == [float(k) for k in range(COUNT + BURST - DEPTH + 1, 61)]


@pytest.mark.parametrize('mode', ['on', 'off'])
def test_a_recorder_in_the_process_records_every_message_once(ros_processes, tmp_path, mode):
    """Composed, the recorder takes the messages where they are published (not through a
    depth-limited queue, not twice through DDS); its bag is written by a child process."""
    from smc_stewart.bag.reader import BagReader
    from smc_stewart.nodes import cdr

    bag = tmp_path / 'bag'
    result = _probe(ros_processes, mode, '--record', str(bag))
    if mode == 'on':
        assert result['dds_subscription_count'] == 0  # the recorder is not matched in DDS
    messages = list(BagReader(bag).messages())
    numbers = [m for m in messages if m.topic == '/ipc/numbers']
    layout = cdr.JointStateLayout(['k'], n_position=1)
    positions = [float(layout.decode(m.data).position[0]) for m in numbers]
    assert positions == [float(k) for k in range(1, COUNT + BURST + 1)]  # all, in order, once
    latched = [m for m in messages if m.topic == '/ipc/latched']
    assert len(latched) == 1  # published before the recorder existed: its latched history
