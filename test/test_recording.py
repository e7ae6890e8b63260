"""A recording's log times and order (bag/recording.py), in this process and in a child
process (bag/recording_process.py): the same bag either way; errors reach the caller."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest
from bag_helpers import QOS_RELIABLE_VOLATILE, random_message, serialize

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.reader import BagReader
from smc_stewart.bag.recording import DETERMINISTIC_HOLD_NS, Recording
from smc_stewart.bag.recording_process import BATCH_MESSAGES, RecordingProcess
from smc_stewart.bag.writer import WriterOptions

TOPICS = (('/a', 'sensor_msgs/msg/JointState'), ('/b', 'geometry_msgs/msg/PoseStamped'),
          ('/flag', 'std_msgs/msg/Bool'))  # fmt: skip
KINDS = {'here': Recording, 'child': RecordingProcess}


def _messages(n_instants: int, seed: int = 2) -> list[tuple[str, bytes, int]]:
    """(topic, CDR bytes, sequence): stamped messages at k ms and an unstamped one."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(1, n_instants + 1):
        for topic, type_name in TOPICS[:2]:
            msg = random_message(rng, type_name)
            msg.header.stamp.sec, msg.header.stamp.nanosec = 0, k * 1_000_000
            out.append((topic, serialize(msg), k))
    return out


def _open(kind: str, path, **kwargs):
    recording = KINDS[kind](path, WriterOptions(**kwargs.pop('options', {})), **kwargs).open()
    for topic, type_name in TOPICS:
        recording.add_topic(topic, type_name, [QOS_RELIABLE_VOLATILE])
    return recording


def _read(path) -> list[tuple]:
    return [(m.topic, m.log_time_ns, m.publish_time_ns, m.data)
            for m in BagReader(path).messages()]  # fmt: skip


@pytest.mark.parametrize('kind', sorted(KINDS))
def test_deterministic_mode_writes_the_same_bag_whatever_the_arrival_order(tmp_path, kind):
    batch = _messages(40)
    results = []
    for run, order in enumerate((batch, batch[::-1])):
        recording = _open(kind, tmp_path / f'run{run}', deterministic=True)
        assert not recording.needs_receive_time('/a') and recording.needs_receive_time('/flag')
        for i, (topic, data, k) in enumerate(order):
            # Receive and publish times differ per run and per message: they must not matter.
            recording.record(topic, data, None, 10**9 * run + i, k)
        recording.record('/flag', b'\x00\x01\x00\x00\x01\x00\x00\x00', 7_000_000, None, 1)
        recording.close()
        results.append(_read(tmp_path / f'run{run}'))
    assert results[0] == results[1]
    stamped = [t for topic, t, _, _ in results[0] if topic != '/flag']
    assert stamped == sorted(k * 1_000_000 for *_, k in batch)
    flags = [(t, log, publish) for t, log, publish, _ in results[0] if t == '/flag']
    assert flags == [('/flag', 7_000_000, 7_000_000)]  # logged at its receive time
    assert all(log == publish for _, log, publish, _ in results[0])


def test_the_child_process_writes_the_same_bag_as_this_process(tmp_path):
    """Deterministic and not, more messages than one batch, several files."""
    batch = _messages(3 * BATCH_MESSAGES // 2)
    options = {'chunk_size_bytes': 4096, 'max_file_size_bytes': 65536}
    for deterministic in (True, False):
        bags = {}
        for kind in sorted(KINDS):
            path = tmp_path / f'{kind}_{deterministic}'
            recording = _open(kind, path, deterministic=deterministic, options=options)
            for i, (topic, data, k) in enumerate(batch):
                recording.record(topic, data, 1_000_000 * i + 5, 1_000_000 * i, k)
            recording.close()
            assert recording.message_count == len(batch)
            assert len(recording.files) > 1
            bags[kind] = _read(path)
            names = sorted(p.name for p in path.iterdir())
            assert names == sorted(f.path for f in recording.files) + ['metadata.yaml']
        assert bags['child'] == bags['here']
        assert len(bags['here']) == len(batch)


def test_rosbag2_rule_without_determinism(tmp_path):
    recording = _open('child', tmp_path / 'bag')
    topic, data, k = _messages(1)[0]
    recording.record(topic, data, 2_000, 1_500, k)
    recording.record(topic, data, 3_000, None, k + 1)
    recording.close()
    assert [(t, log, pub) for t, log, pub, _ in _read(tmp_path / 'bag')] == [
        ('/a', 2_000, 1_500), ('/a', 3_000, 3_000)]  # fmt: skip


def test_messages_of_one_instant_are_held_until_the_newest_is_far_enough_past(tmp_path):
    recording = _open('here', tmp_path / 'bag', deterministic=True)
    batch = _messages(100)
    for topic, data, k in batch:
        recording.record(topic, data, None, None, k)
    recording.flush_due()  # writes nothing held: the order must not depend on the timer
    held_ms = DETERMINISTIC_HOLD_NS // 1_000_000
    assert recording.message_count == 2 * (100 - held_ms - 1)  # instants before 50 ms
    recording.close()
    assert len(_read(tmp_path / 'bag')) == 200


def test_the_child_reports_errors_to_the_caller(tmp_path):
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'other').write_text('x')
    with pytest.raises(BagError, match='exists already and is not an empty directory'):
        RecordingProcess(tmp_path / 'full').open()
    recording = _open('child', tmp_path / 'bag')
    with pytest.raises(BagError, match='topic /a is already in bag'):
        recording.add_topic('/a', 'sensor_msgs/msg/JointState', [QOS_RELIABLE_VOLATILE])
    with pytest.raises(BagError, match='topic /c was not added'):
        recording.record('/c', b'', 1, 1, 1)
    recording.close()


def test_a_write_error_in_the_child_comes_back_at_the_next_call(tmp_path):
    """The bag directory removed while recording: the next file cannot be opened."""
    import shutil

    path = tmp_path / 'bag'
    recording = _open('child', path, options={'chunk_size_bytes': 1024,
                                              'max_file_size_bytes': 4096})  # fmt: skip
    shutil.rmtree(path)
    with pytest.raises(BagError):
        deadline = time.monotonic() + 20.0
        k = 0
        while time.monotonic() < deadline:
            for topic, data, seq in _messages(BATCH_MESSAGES):
                k += 1
                recording.record(topic, data, k, k, seq)
            recording.flush_due()
            time.sleep(0.05)
    recording.abort()


def test_the_child_keeps_the_bag_when_its_parent_goes_or_the_terminal_interrupts(tmp_path):
    recording = _open('child', tmp_path / 'bag')
    batch = _messages(50)
    for i, (topic, data, k) in enumerate(batch):
        recording.record(topic, data, i, i, k)
    recording._hand_over()
    child = recording._child
    os.kill(child.pid, signal.SIGINT)  # a Ctrl-C reaches the whole process group
    os.kill(child.pid, signal.SIGTERM)
    time.sleep(0.2)
    assert child.poll() is None
    os.close(recording._to_child)  # the parent dies: the end of the child's input
    assert child.wait(timeout=30) == 0
    assert len(_read(tmp_path / 'bag')) == len(batch)  # closed: metadata.yaml and summary
