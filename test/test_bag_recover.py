"""Unfinished, truncated and corrupt bags: recovery, or a clear error (never a traceback)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_helpers import QOS_RELIABLE_VOLATILE, TYPESTORE, random_message, serialize
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.reader import BagReader
from smc_stewart.bag.recover import recover_bag
from smc_stewart.bag.writer import BagWriter, WriterOptions

T0_NS = 1_700_000_000_000_000_000
JOINT_STATE = 'sensor_msgs/msg/JointState'
N_FLUSHED = 300
N_UNFLUSHED = 7

# Writes N_FLUSHED messages, flushes, writes N_UNFLUSHED more, then dies by SIGKILL.
_KILLED_WRITER = textwrap.dedent(
    """
    import os, signal, sys
    sys.path.insert(0, {test_dir!r})
    import numpy as np
    from bag_helpers import QOS_RELIABLE_VOLATILE, random_message, serialize
    from smc_stewart.bag.writer import BagWriter, WriterOptions
    rng = np.random.default_rng(3)
    bag = BagWriter({path!r}, WriterOptions(flush_period_s=1.0)).open()
    bag.add_topic('/limbs/state', {type_name!r}, [QOS_RELIABLE_VOLATILE])
    for k in range({n_flushed} + {n_unflushed}):
        if k == {n_flushed}:
            bag.flush()
        bag.write('/limbs/state', serialize(random_message(rng, {type_name!r})),
                  {t0} + k * 1_000_000)
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def _killed_bag(path: Path) -> None:
    code = _KILLED_WRITER.format(
        test_dir=str(Path(__file__).parent),
        path=str(path),
        type_name=JOINT_STATE,
        n_flushed=N_FLUSHED,
        n_unflushed=N_UNFLUSHED,
        t0=T0_NS,
    )
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, timeout=60)
    assert done.returncode == -signal.SIGKILL, done.stderr.decode()


def _complete_bag(path: Path, n: int = 400) -> None:
    rng = np.random.default_rng(5)
    with BagWriter(path, WriterOptions(chunk_size_bytes=2048)) as bag:
        bag.add_topic('/limbs/state', JOINT_STATE, [QOS_RELIABLE_VOLATILE])
        for k in range(n):
            msg = serialize(random_message(rng, JOINT_STATE))
            bag.write('/limbs/state', msg, T0_NS + k * 1_000_000)


def test_a_killed_writer_leaves_an_unreadable_bag_with_a_recovery_hint(tmp_path):
    _killed_bag(tmp_path / 'killed')
    assert not (tmp_path / 'killed' / 'metadata.yaml').exists()
    with pytest.raises(BagError, match='smc-stewart bag recover'):
        BagReader(tmp_path / 'killed')


def test_recovery_keeps_every_flushed_message_and_writes_metadata(tmp_path):
    _killed_bag(tmp_path / 'killed')
    report = recover_bag(tmp_path / 'killed')
    assert report.recovered
    assert N_FLUSHED <= report.message_count <= N_FLUSHED + N_UNFLUSHED
    reader = BagReader(tmp_path / 'killed')
    assert reader.message_count == report.message_count
    assert reader.start_ns == T0_NS
    info = yaml.safe_load((tmp_path / 'killed' / 'metadata.yaml').read_text())
    meta = info['rosbag2_bagfile_information']
    assert meta['message_count'] == report.message_count
    assert meta['topics_with_message_count'][0]['message_count'] == report.message_count
    assert meta['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles']
    with AnyReader([tmp_path / 'killed'], default_typestore=TYPESTORE) as ar:
        for connection, _t, raw in ar.messages():
            ar.deserialize(raw, connection.msgtype)
        assert ar.message_count == report.message_count


def test_recovering_a_complete_bag_changes_nothing(tmp_path):
    _complete_bag(tmp_path / 'ok')
    before = (tmp_path / 'ok' / 'ok_0.mcap').read_bytes()
    report = recover_bag(tmp_path / 'ok')
    assert not report.recovered
    assert report.message_count == 400
    assert (tmp_path / 'ok' / 'ok_0.mcap').read_bytes() == before


@pytest.mark.parametrize('fraction', [0.3, 0.6, 0.95])
def test_a_truncated_file_is_refused_then_recovered_to_its_readable_prefix(tmp_path, fraction):
    _complete_bag(tmp_path / 'cut')
    mcap = tmp_path / 'cut' / 'cut_0.mcap'
    size = mcap.stat().st_size
    with open(mcap, 'r+b') as f:
        f.truncate(int(size * fraction))
    with pytest.raises(BagError, match=r'cut_0\.mcap .*(truncated|summary)'):
        BagReader(tmp_path / 'cut')
    report = recover_bag(tmp_path / 'cut')
    assert 0 < report.message_count <= 400
    if fraction < 0.9:
        assert report.message_count < 400  # the cut went through the data
    reader = BagReader(tmp_path / 'cut')
    times = [m.log_time_ns for m in reader.messages()]
    # The prefix: the first messages, in order, with nothing invented.
    assert times == [T0_NS + k * 1_000_000 for k in range(len(times))]


def test_a_corrupt_chunk_is_a_clear_error_when_reached(tmp_path):
    _complete_bag(tmp_path / 'bad')
    mcap = tmp_path / 'bad' / 'bad_0.mcap'
    with open(mcap, 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    target = chunks[len(chunks) // 2]
    data = bytearray(mcap.read_bytes())
    # Overwrite the middle of one chunk's compressed payload.
    middle = target.chunk_start_offset + target.chunk_length // 2
    data[middle : middle + 32] = bytes(32)
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match=r'bad_0\.mcap'):
        reader = BagReader(tmp_path / 'bad')
        for _ in reader.messages():
            pass


@pytest.mark.parametrize(
    ('content', 'match'),
    [
        (b'', 'is empty'),
        (b'not an mcap file at all, just text' * 10, 'truncated or corrupt'),
    ],
)
def test_a_file_that_is_not_mcap_is_a_clear_error(tmp_path, content, match):
    path = tmp_path / 'x.mcap'
    path.write_bytes(content)
    with pytest.raises(BagError, match=match):
        BagReader(path)


def test_a_malformed_metadata_yaml_is_a_clear_error(tmp_path):
    _complete_bag(tmp_path / 'meta')
    (tmp_path / 'meta' / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}')
    with pytest.raises(BagError, match='missing or malformed field'):
        BagReader(tmp_path / 'meta')


def test_cli_on_a_corrupt_bag_prints_one_line_not_a_traceback(tmp_path):
    _complete_bag(tmp_path / 'cli')
    mcap = tmp_path / 'cli' / 'cli_0.mcap'
    with open(mcap, 'r+b') as f:
        f.truncate(mcap.stat().st_size // 2)
    done = subprocess.run(
        [sys.executable, '-m', 'smc_stewart.cli', 'info', str(tmp_path / 'cli')],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 1
    assert 'Traceback' not in done.stderr
    assert 'bag recover' in done.stderr
    fixed = subprocess.run(
        [sys.executable, '-m', 'smc_stewart.cli', 'bag', 'recover', str(tmp_path / 'cli')],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert fixed.returncode == 0, fixed.stderr
    assert 'recovered' in fixed.stderr


def test_a_write_error_mid_recording_is_a_bag_error_naming_the_file(tmp_path):
    # A real EFBIG from the kernel (file size limit) stands in for a full disk.
    code = textwrap.dedent(
        f"""
        import resource, signal, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from bag_helpers import QOS_RELIABLE_VOLATILE
        from smc_stewart.bag.errors import BagError
        from smc_stewart.bag.writer import BagWriter, WriterOptions
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        bag = BagWriter({str(tmp_path / 'full')!r}, WriterOptions(chunk_size_bytes=1024)).open()
        bag.add_topic('/s', 'std_msgs/msg/String', [QOS_RELIABLE_VOLATILE])
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
        try:
            for k in range(100_000):
                bag.write('/s', b'\\x00\\x01\\x00\\x00' + bytes(400), k)
        except BagError as exc:
            print(exc)
            sys.exit(3)
        """
    )
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 3, done.stderr
    assert 'cannot write bag file' in done.stdout
    assert 'full_0.mcap' in done.stdout


def test_recover_refuses_a_directory_without_mcap_files(tmp_path):
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='no .mcap files'):
        recover_bag(tmp_path / 'empty')


def test_reader_reports_a_missing_storage_file(tmp_path):
    _complete_bag(tmp_path / 'gone')
    shutil.move(tmp_path / 'gone' / 'gone_0.mcap', tmp_path / 'elsewhere.mcap')
    with pytest.raises(BagError, match='storage file gone_0.mcap is missing'):
        BagReader(tmp_path / 'gone')
    assert os.path.exists(tmp_path / 'elsewhere.mcap')
