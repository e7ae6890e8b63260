"""The fixed-layout CDR codec of the per-tick topics against rclpy's and rosbags' CDR."""

import logging
import struct
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from smc_stewart.nodes import cdr
from smc_stewart.nodes import messages as m

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
any_float = st.floats(width=64)
stamps_ns = st.integers(min_value=-(2**31) * 10**9, max_value=(2**31 - 1) * 10**9 + 999_999_999)


def _joint_state(layout, stamp_ns, position=(), velocity=(), effort=()):
    msg = m.make_joint_state(list(layout.names), layout.frame_id)
    m.ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.position, msg.velocity, msg.effort = list(position), list(velocity), list(effort)
    return msg


def _assert_equal_but_padding(ours: bytes, reference: bytes, layout) -> None:
    """rclpy's serialize_message leaves padding bytes (and slack past the end) unwritten."""
    assert len(reference) >= len(ours)
    padding = {i for begin, end in layout.padding_ranges() for i in range(begin, end)}
    differing = [i for i in range(len(ours)) if ours[i] != reference[i]]
    assert set(differing) <= padding, differing
    assert all(ours[i] == 0 for i in padding)


def _assert_joint_state_bytes(layout, stamp_ns, **fields) -> bytes:
    """Our encoding of a JointState equals rclpy's (but padding) and deserialises to it."""
    msg = _joint_state(layout, stamp_ns, **fields)
    ours = layout.encode(stamp_ns, **fields)
    _assert_equal_but_padding(ours, serialize_message(msg), layout)
    assert deserialize_message(ours, JointState) == msg
    return ours


@given(
    stamp_ns=stamps_ns,
    position=st.lists(finite, min_size=12, max_size=12),
    effort=st.lists(finite, min_size=12, max_size=12),
)
def test_state_bytes_equal_rclpy_serialisation(stamp_ns, position, effort):
    _assert_joint_state_bytes(m.STATE_LAYOUT, stamp_ns, position=position, effort=effort)


@given(
    stamp_ns=stamps_ns,
    position=st.lists(finite, min_size=6, max_size=6),
    velocity=st.lists(finite, min_size=6, max_size=6),
)
def test_reference_bytes_equal_rclpy_serialisation(stamp_ns, position, velocity):
    _assert_joint_state_bytes(m.REFERENCE_LAYOUT, stamp_ns, position=position, velocity=velocity)


@pytest.mark.parametrize('limb', range(1, m.N_LIMBS + 1))
def test_command_bytes_equal_rclpy_serialisation(limb):
    layout = m.COMMAND_LAYOUTS[limb]
    ours = _assert_joint_state_bytes(layout, 123_456_789_012, effort=[0.25, -37.5])
    assert m.command_reader(limb, None)(ours) == (
        123_456_789_012,
        0.25,
        -37.5,
    )


@given(
    stamp_ns=stamps_ns,
    pose=st.lists(finite, min_size=7, max_size=7),
    frame=st.sampled_from(['base', '', 'a', 'abc', 'abcd', 'platform']),
)
def test_pose_bytes_equal_rclpy_serialisation(stamp_ns, pose, frame):
    layout = cdr.PoseStampedLayout(frame)
    msg = PoseStamped()
    msg.header.frame_id = frame
    m.fill_pose(msg, pose[:3], pose[3:], stamp_ns)
    ours = layout.encode(stamp_ns, pose[:3], pose[3:])
    _assert_equal_but_padding(ours, serialize_message(msg), layout)
    sample = layout.decode(ours)
    assert sample.stamp_ns == stamp_ns
    assert sample.position_m.tolist() == pose[:3] and sample.quaternion_xyzw.tolist() == pose[3:]


@given(stamp_ns=stamps_ns)
def test_clock_bytes_equal_rclpy_serialisation(stamp_ns):
    msg = Clock()
    m.ns_to_stamp(stamp_ns, msg.clock)
    ours = m.CLOCK_LAYOUT.encode(stamp_ns)
    assert ours == serialize_message(msg)[: len(ours)]
    assert m.CLOCK_LAYOUT.decode(ours) == stamp_ns


@given(
    names=st.lists(st.text(st.characters(codec='utf-8', exclude_characters='\x00')), max_size=5),
    frame=st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=9),
    counts=st.tuples(*(st.integers(0, 4),) * 3),
    stamp_ns=stamps_ns,
    data=st.data(),
)
def test_any_joint_state_layout_round_trips_and_matches_rclpy(names, frame, counts, stamp_ns, data):
    layout = cdr.JointStateLayout(names, frame, *counts)
    values = [data.draw(st.lists(any_float, min_size=n, max_size=n)) for n in counts]
    ours = layout.encode(stamp_ns, *values)
    msg = deserialize_message(ours, JointState)
    assert list(msg.name) == names and msg.header.frame_id == frame
    assert m.stamp_to_ns(msg.header.stamp) == stamp_ns
    sample = layout.decode(ours)
    assert sample.stamp_ns == stamp_ns
    for decoded, sent, via_rclpy in zip(
        sample[1:], values, (msg.position, msg.velocity, msg.effort), strict=True
    ):
        # Bit for bit, NaN and infinities included.
        assert np.asarray(sent, '<f8').tobytes() == decoded.tobytes()
        assert np.asarray(via_rclpy, '<f8').tobytes() == decoded.tobytes()
    # rclpy's own bytes decode to the same sample (its padding is left unwritten).
    again = layout.decode(serialize_message(msg)[: layout.size])
    assert again.stamp_ns == stamp_ns
    assert all(a.tobytes() == b.tobytes() for a, b in zip(again[1:], sample[1:], strict=True))


def test_bytes_are_readable_by_rosbags():
    typestore = get_typestore(Stores.ROS2_JAZZY)
    data = m.STATE_LAYOUT.encode(5_000_000_001, position=np.arange(12.0), effort=-np.arange(12.0))
    msg = typestore.deserialize_cdr(data, 'sensor_msgs/msg/JointState')
    assert list(msg.name) == m.STATE_JOINTS and msg.header.frame_id == 'base'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 1)
    assert msg.position.tolist() == list(range(12)) and len(msg.velocity) == 0
    pose = typestore.deserialize_cdr(
        m.POSE_LAYOUT.encode(7, [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]),
        'geometry_msgs/msg/PoseStamped',
    )
    assert (pose.pose.position.z, pose.pose.orientation.w) == (3.0, 1.0)
    # And rosbags' own serialisation is what we decode.
    assert m.STATE_LAYOUT.decode(typestore.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


@pytest.mark.ros
def test_wire_bytes_of_an_ordinary_publish_equal_ours(ros_domain):
    """What Fast DDS puts on the wire for a JointState object is byte for byte our encoding."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('test_cdr_wire', context=context)
        received = []
        node.create_subscription(JointState, '/test_cdr/state', received.append, 10, raw=True)
        pub = node.create_publisher(JointState, '/test_cdr/state', 10)
        rng = np.random.default_rng(7)
        position, effort = rng.normal(size=12), rng.normal(size=12)
        msg = _joint_state(m.STATE_LAYOUT, 42_000_000_017, position=position, effort=effort)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while not received and time.monotonic() < deadline:
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.1)
        assert received, 'no message came back'
        assert received[0] == m.STATE_LAYOUT.encode(42_000_000_017, position, effort=effort)
    finally:
        rclpy.try_shutdown(context=context)


# ---- odd inputs: fall back to rclpy or refuse, with a log line, never raise ----------------


class _Log:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(('info', text))

    def warning(self, text):
        self.lines.append(('warning', text))


def _state_reader():
    log = _Log()
    reader = m.state_reader(log)
    return reader, log


def test_state_in_our_layout_is_read_without_rclpy():
    reader, log = _state_reader()
    position = np.arange(12.0)
    stamp_ns, macro, tip, effort = reader(
        m.STATE_LAYOUT.encode(9, position=position, effort=position + 100)
    )
    assert stamp_ns == 9
    assert macro.tolist() == position[0::2].tolist() and tip.tolist() == position[1::2].tolist()
    assert effort.shape == (6, 2) and effort[0].tolist() == [100.0, 101.0]
    assert reader.deserialised == 0 and not log.lines


def test_state_of_another_publisher_is_deserialised_and_read_by_name():
    reader, log = _state_reader()
    names = list(reversed(m.STATE_JOINTS))  # another order, another frame
    msg = m.make_joint_state(names, frame_id='world')
    values = {name: float(i) for i, name in enumerate(names)}
    msg.position = [values[n] for n in names]
    msg.effort = [0.0] * 12
    ns = 1_500_000_000
    m.ns_to_stamp(ns, msg.header.stamp)
    stamp_ns, macro, tip, _ = reader(serialize_message(msg))
    assert stamp_ns == ns
    assert macro.tolist() == [values[f'limb_{i}_macro'] for i in range(1, 7)]
    assert tip.tolist() == [values[f'limb_{i}_tip'] for i in range(1, 7)]
    assert reader.deserialised == 1 and reader.refused == 0
    assert log.lines[0][0] == 'info' and 'not in the layout' in log.lines[0][1]


@pytest.mark.parametrize(
    'data',
    [
        b'',
        b'\x00\x01\x00\x00',
        b'\xff' * 64,
        m.STATE_LAYOUT.encode(1, position=np.zeros(12), effort=np.zeros(12))[:-3],
        b'\x00\x00\x00\x00' + m.STATE_LAYOUT.encode(1, np.zeros(12), effort=np.zeros(12))[4:],
    ],
    ids=['empty', 'header only', 'garbage', 'truncated', 'big endian marker'],
)
def test_unreadable_bytes_are_refused_with_a_log_line(data):
    reader, log = _state_reader()
    assert reader(data) is None
    assert reader.refused == 1
    assert log.lines[-1][0] == 'warning' and m.LIMBS_STATE in log.lines[-1][1]


def test_a_state_lacking_a_joint_is_refused_naming_it():
    reader, log = _state_reader()
    msg = m.make_joint_state(m.STATE_JOINTS[:-1], frame_id='base')
    msg.position = [0.0] * 11
    msg.effort = [0.0] * 12
    assert reader(serialize_message(msg)) is None
    assert 'limb_6_tip' in log.lines[-1][1]


def test_reader_logs_through_an_rclpy_style_logger(caplog):
    reader = m.state_reader(logging.getLogger('test_cdr'))
    with caplog.at_level(logging.INFO):
        for _ in range(3):
            assert reader(b'bad') is None
    assert reader.refused == 3
    assert len([r for r in caplog.records if r.levelno == logging.WARNING]) == 1  # throttled


def test_encode_refuses_wrong_lengths_and_stamps_out_of_range():
    with pytest.raises(ValueError, match='position: expected 12 values'):
        m.STATE_LAYOUT.encode(0, position=np.zeros(11), effort=np.zeros(12))
    with pytest.raises(ValueError, match='effort: expected 12 values'):
        m.STATE_LAYOUT.encode(0, position=np.zeros(12))
    with pytest.raises(ValueError, match='int32 seconds'):
        m.CLOCK_LAYOUT.encode(2**31 * 10**9)
    with pytest.raises(ValueError, match='NUL'):
        cdr.JointStateLayout(['a\x00b'])


def test_nonzero_padding_from_another_sender_still_decodes():
    layout = m.STATE_LAYOUT
    data = bytearray(layout.encode(3, position=np.ones(12), effort=np.ones(12)))
    for begin, end in layout.padding_ranges():
        data[begin:end] = b'\xaa' * (end - begin)
    sample = layout.decode(bytes(data))
    assert sample is not None and sample.stamp_ns == 3 and sample.position.tolist() == [1.0] * 12
    # A changed constant byte (a joint name) is not ours.
    data[30] ^= 0x01
    assert layout.decode(bytes(data)) is None


def test_stamp_layout_is_little_endian_int32_and_uint32():
    data = m.CLOCK_LAYOUT.encode(-1)
    assert data[:4] == cdr.ENCAPSULATION_CDR_LE
    assert struct.unpack('<iI', data[4:]) == (-1, 999_999_999)


def test_diagnostics_are_encoded_as_rclpy_serialises_them():
    """Same message (rclpy reads our bytes back to an equal message), same length, same bytes
    but for the alignment padding, which rclpy's serialiser leaves uninitialised."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.serialization import deserialize_message, serialize_message

    from smc_stewart.nodes import messages as m

    values = {'tick': 12, 'rate_hz': 1000.0, 'pose': [0.1, 0.2, 0.3], 'state': 'holding', 'é': 'ü'}
    reports = [
        m.status_report('bridge', DiagnosticStatus.ERROR, 'SAFE HOLD: operator', values),
        m.status_report('x', DiagnosticStatus.OK, '', {}),
    ]
    array = DiagnosticArray()
    m.ns_to_stamp(1_234_567_890_123, array.header.stamp)
    array.status = [
        m.diagnostic_status('bridge', DiagnosticStatus.ERROR, 'SAFE HOLD: operator', values),
        m.diagnostic_status('x', DiagnosticStatus.OK, '', {}),
    ]
    ours = m.diagnostics_bytes(1_234_567_890_123, reports)
    assert deserialize_message(ours, DiagnosticArray) == array
    assert len(ours) == len(serialize_message(array))
    one = m.status_bytes(reports[0])
    assert deserialize_message(one, DiagnosticStatus) == array.status[0]
    assert len(one) == len(serialize_message(array.status[0]))
