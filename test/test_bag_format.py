"""Bags we write are standard rosbag2 MCAP bags: checked with rosbags, an independent reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_helpers import (
    PROJECT_TYPES,
    QOS_RELIABLE_VOLATILE,
    TYPESTORE,
    assert_same,
    random_message,
    serialize,
)
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader as Rosbag2Reader

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.metadata import read_metadata
from smc_stewart.bag.qos import dump_qos_profiles, parse_qos_profiles
from smc_stewart.bag.reader import BagReader
from smc_stewart.bag.schemas import message_definition, type_description_hash
from smc_stewart.bag.writer import BagWriter, WriterOptions
from smc_stewart.core.params import ConfigError

T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 1_000_000
TRANSIENT = dict(QOS_RELIABLE_VOLATILE, durability='transient_local', depth=5)


def _topic(type_name: str) -> str:
    return '/test/' + type_name.split('/')[-1].lower()


def _write_bag(path: Path, n_per_type: int = 20, options: WriterOptions | None = None):
    """A bag with ``n_per_type`` random messages of every project type; returns the originals."""
    rng = np.random.default_rng(7)
    originals: dict[str, list] = {}
    with BagWriter(path, options) as bag:
        for i, type_name in enumerate(PROJECT_TYPES):
            qos = [TRANSIENT] if i == 0 else [QOS_RELIABLE_VOLATILE, QOS_RELIABLE_VOLATILE]
            bag.add_topic(_topic(type_name), type_name, qos)
        for k in range(n_per_type):
            for i, type_name in enumerate(PROJECT_TYPES):
                msg = random_message(rng, type_name)
                originals.setdefault(_topic(type_name), []).append(msg)
                t = T0_NS + k * PERIOD_NS + i
                bag.write(_topic(type_name), serialize(msg), t, t - 500, sequence=k)
    return originals


@pytest.fixture(scope='module')
def project_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'run'
    originals = _write_bag(path)
    return path, originals


def test_definition_concatenates_dependencies_as_rosbag2_does():
    text = message_definition('geometry_msgs/msg/PoseStamped')
    delimiter = '=' * 80 + '\n'
    sections = text.split(delimiter)
    assert 'std_msgs/Header header' in sections[0]
    names = [s.splitlines()[0] for s in sections[1:]]
    # Depth first, each dependency once, siblings in sorted order (rosbag2's std::set).
    assert names == [
        'MSG: geometry_msgs/Pose',
        'MSG: geometry_msgs/Point',
        'MSG: geometry_msgs/Quaternion',
        'MSG: std_msgs/Header',
        'MSG: builtin_interfaces/Time',
    ]


def test_definition_of_an_unknown_type_is_a_clear_error():
    with pytest.raises(BagError, match='no msg/NoSuchType.msg of package geometry_msgs'):
        message_definition('geometry_msgs/msg/NoSuchType')


def test_a_malformed_type_name_is_rejected():
    with pytest.raises(BagError, match='not a ROS message type name'):
        message_definition('PoseStamped')


def test_type_hash_is_the_jazzy_rihs01_hash():
    # The hash the Jazzy rmw reports for geometry_msgs/msg/PoseStamped.
    assert type_description_hash('geometry_msgs/msg/PoseStamped') == (
        'RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8'
    )


def test_qos_version8_integers_read_as_version9_names():
    v8 = dict(QOS_RELIABLE_VOLATILE, history=1, reliability=2, durability=1, liveliness=1)
    (profile,) = parse_qos_profiles(yaml.safe_dump([v8]))
    assert profile['history'] == 'keep_last'
    assert profile['reliability'] == 'best_effort'
    assert profile['durability'] == 'transient_local'


def test_qos_text_round_trips():
    text = dump_qos_profiles([TRANSIENT, QOS_RELIABLE_VOLATILE])
    assert parse_qos_profiles(text) == [TRANSIENT, QOS_RELIABLE_VOLATILE]
    assert '&' not in text and '*' not in text  # no YAML anchors/aliases


def test_qos_with_an_unknown_policy_is_rejected():
    with pytest.raises(BagError, match="QoS reliability 'sometimes'"):
        parse_qos_profiles([dict(QOS_RELIABLE_VOLATILE, reliability='sometimes')])


def test_qos_missing_a_field_is_rejected():
    broken = dict(QOS_RELIABLE_VOLATILE)
    del broken['deadline']
    with pytest.raises(BagError, match='incomplete or malformed'):
        parse_qos_profiles([broken])


def test_rosbags_deserialises_every_message_against_stock_jazzy_types(project_bag):
    path, originals = project_bag
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        seen: dict[str, list] = {}
        for connection, _t, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            seen.setdefault(connection.topic, []).append(msg)
    assert set(seen) == set(originals)
    for topic, messages in originals.items():
        assert len(seen[topic]) == len(messages)
        for ours, theirs in zip(messages, seen[topic], strict=True):
            assert serialize(ours) == serialize(theirs)


def test_rosbags_reads_the_types_from_the_bag_itself(project_bag):
    path, originals = project_bag
    # No default typestore: rosbags must parse our ros2msg schema text.
    with AnyReader([path]) as reader:
        count = sum(
            1 for c, _t, raw in reader.messages() if reader.deserialize(raw, c.msgtype) is not None
        )
    assert count == sum(len(v) for v in originals.values())


def test_rosbags_rosbag2_reader_sees_metadata_and_offered_qos(project_bag):
    path, originals = project_bag
    with Rosbag2Reader(path) as reader:
        assert reader.message_count == sum(len(v) for v in originals.values())
        by_topic = {c.topic: c for c in reader.connections}
        pose = by_topic['/test/posestamped']
        (qos,) = pose.ext.offered_qos_profiles
        assert qos.durability == QosDurability.TRANSIENT_LOCAL
        assert qos.reliability == QosReliability.RELIABLE
        assert qos.depth == 5
        assert len(by_topic['/test/jointstate'].ext.offered_qos_profiles) == 2
        assert pose.digest.startswith('RIHS01_')
        assert pose.msgcount == len(originals['/test/posestamped'])


def test_metadata_yaml_is_version_9_mcap_with_relative_paths(project_bag):
    path, _ = project_bag
    doc = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert doc['version'] == 9
    assert doc['storage_identifier'] == 'mcap'
    assert doc['relative_file_paths'] == ['run_0.mcap']
    assert doc['starting_time']['nanoseconds_since_epoch'] == T0_NS
    topic = doc['topics_with_message_count'][0]['topic_metadata']
    assert topic['serialization_format'] == 'cdr'
    assert isinstance(topic['offered_qos_profiles'], list)


def test_mcap_has_ros2_profile_channels_with_qos_and_rosbag2_record(project_bag):
    path, _ = project_bag
    with open(path / 'run_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.chunk_count >= 1
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert summary.schemas[channel.schema_id].encoding == 'ros2msg'
            assert parse_qos_profiles(channel.metadata['offered_qos_profiles'])
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
        (record,) = list(reader.iter_metadata())
        assert record.name == 'rosbag2'
        inner = yaml.safe_load(record.metadata['serialized_metadata'])
        assert inner['storage_identifier'] == 'mcap'


def test_every_project_type_round_trips_through_our_reader(project_bag):
    path, originals = project_bag
    reader = BagReader(path)
    got: dict[str, list] = {}
    times = []
    for msg, decoded in reader.decoded_messages():
        got.setdefault(msg.topic, []).append(decoded)
        times.append(msg.log_time_ns)
        assert msg.publish_time_ns == msg.log_time_ns - 500
    assert times == sorted(times)
    for topic, messages in originals.items():
        for original, decoded in zip(messages, got[topic], strict=True):
            assert_same(original, decoded)


def test_split_by_size_makes_several_self_contained_files(tmp_path):
    options = WriterOptions(chunk_size_bytes=4096, max_file_size_bytes=16_384)
    originals = _write_bag(tmp_path / 'split', n_per_type=60, options=options)
    files, topics, _ = read_metadata(tmp_path / 'split')
    assert len(files) > 1
    assert sum(f.message_count for f in files) == sum(len(v) for v in originals.values())
    assert {t.name: t.message_count for t in topics} == {k: len(v) for k, v in originals.items()}
    for f in files:
        one = BagReader(tmp_path / 'split' / f.path)  # each file readable on its own
        assert one.message_count == f.message_count
    with AnyReader([tmp_path / 'split'], default_typestore=TYPESTORE) as reader:
        assert sum(1 for _ in reader.messages()) == files[-1].message_count + sum(
            f.message_count for f in files[:-1]
        )


def test_split_by_duration_starts_a_file_per_span(tmp_path):
    options = WriterOptions(max_file_duration_s=0.01)  # 10 ticks of 1 ms per file
    _write_bag(tmp_path / 'span', n_per_type=35, options=options)
    files, _, _ = read_metadata(tmp_path / 'span')
    assert len(files) == 4
    assert all(f.duration_ns < 10 * PERIOD_NS for f in files)


def test_writer_refuses_an_existing_non_empty_directory(tmp_path):
    (tmp_path / 'old').mkdir()
    (tmp_path / 'old' / 'x').write_text('keep me')
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path / 'old').open()


def test_writer_reports_an_unwritable_directory(tmp_path):
    (tmp_path / 'file').write_text('')
    with pytest.raises(BagError, match='cannot create bag directory'):
        BagWriter(tmp_path / 'file' / 'bag').open()


def test_writing_an_undeclared_topic_is_refused(tmp_path):
    with BagWriter(tmp_path / 'b') as bag, pytest.raises(BagError, match='was not added'):
        bag.write('/nope', b'\x00\x01\x00\x00', 1)


@pytest.mark.parametrize(
    ('key', 'value', 'match'),
    [
        ('bag.compression', 'gzip', 'must be one of'),
        ('bag.chunk_size_bytes', 10, 'must be >= 1024'),
        ('bag.flush_period_s', 2.0, 'must be <= 1.0'),
        ('bag.flush_period_s', 0.0, 'must be > 0.0'),
        ('bag.max_file_size_bytes', -1, 'must be >= 0'),
    ],
)
def test_writer_options_reject_bad_parameters(key, value, match):
    params = {
        'bag.compression': 'zstd',
        'bag.chunk_size_bytes': 65536,
        'bag.flush_period_s': 0.5,
        'bag.max_file_size_bytes': 0,
        'bag.max_file_duration_s': 0.0,
        key: value,
    }
    with pytest.raises(ConfigError, match=f"'{key}'.*{match}"):
        WriterOptions.from_params(params)


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_every_compression_is_readable_by_rosbags(tmp_path, compression):
    path = tmp_path / compression
    _write_bag(path, n_per_type=3, options=WriterOptions(compression=compression))
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        assert sum(1 for _ in reader.messages()) == 3 * len(PROJECT_TYPES)
