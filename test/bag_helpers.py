"""Shared helpers of the bag tests: random messages from rosbags' stock Jazzy types.

Messages are built and CDR-serialised with ``rosbags`` (an implementation independent of
ours and of rclpy), so a round trip through our writer and reader checks both ends against
a third party. ``rclpy.serialization.serialize_message`` is not used: it returns a buffer
with trailing padding that the wire (and therefore a recorder) never carries.
"""

from __future__ import annotations

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_typestore

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)

# The common_interfaces types this project publishes (ARCHITECTURE.md section 2) + /clock.
PROJECT_TYPES = (
    'geometry_msgs/msg/PoseStamped',
    'sensor_msgs/msg/JointState',
    'diagnostic_msgs/msg/DiagnosticArray',
    'visualization_msgs/msg/MarkerArray',
    'rosgraph_msgs/msg/Clock',
    'std_msgs/msg/String',
)

QOS_RELIABLE_VOLATILE = {
    'history': 'keep_last',
    'depth': 10,
    'reliability': 'reliable',
    'durability': 'volatile',
    'deadline': {'sec': 9223372036, 'nsec': 854775807},
    'lifespan': {'sec': 9223372036, 'nsec': 854775807},
    'liveliness': 'automatic',
    'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
    'avoid_ros_namespace_conventions': False,
}

_NUMPY = {
    'bool': np.bool_,
    'byte': np.uint8,
    'char': np.uint8,
    'int8': np.int8,
    'uint8': np.uint8,
    'int16': np.int16,
    'uint16': np.uint16,
    'int32': np.int32,
    'uint32': np.uint32,
    'int64': np.int64,
    'uint64': np.uint64,
    'float32': np.float32,
    'float64': np.float64,
}


def _random_base(rng: np.random.Generator, name: str):
    if name == 'string':
        return ''.join(rng.choice(list('abcxyz_0189'), size=int(rng.integers(0, 8))))
    if name == 'bool':
        return bool(rng.integers(0, 2))
    if name.startswith('float'):
        return float(np.asarray(rng.normal(), dtype=_NUMPY[name]))
    low = 0 if name in ('byte', 'char') or name.startswith('uint') else -100
    return int(rng.integers(low, 100, endpoint=True))  # fits every integer type


def _random_value(rng, desc, length_max=4):
    kind, rest = desc
    if kind == Nodetype.BASE:
        return _random_base(rng, rest[0])
    if kind == Nodetype.NAME:
        return random_message(rng, rest)
    inner, count = rest
    n = count if kind == Nodetype.ARRAY else int(rng.integers(0, length_max + 1))
    if inner[0] == Nodetype.BASE and inner[1][0] != 'string':
        dtype = _NUMPY[inner[1][0]]
        return np.array([_random_base(rng, inner[1][0]) for _ in range(n)], dtype=dtype)
    return [_random_value(rng, inner, length_max=2) for _ in range(n)]


def random_message(rng: np.random.Generator, type_name: str):
    """A rosbags message object of ``type_name`` with random field values."""
    _consts, fields = TYPESTORE.fielddefs[type_name]
    cls = TYPESTORE.types[type_name]
    return cls(**{name: _random_value(rng, desc) for name, desc in fields})


def serialize(message) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(message, message.__msgtype__))


def assert_same(expected, decoded, path='msg') -> None:
    """``expected`` (rosbags object) equals ``decoded`` (mcap_ros2 object), field by field."""
    if hasattr(expected, '__msgtype__'):
        for name, _desc in TYPESTORE.fielddefs[expected.__msgtype__][1]:
            if name == 'structure_needs_at_least_one_member':
                continue
            assert_same(getattr(expected, name), getattr(decoded, name), f'{path}.{name}')
    elif isinstance(expected, np.ndarray):
        got = np.asarray(list(decoded), dtype=expected.dtype)
        np.testing.assert_array_equal(got, expected, err_msg=path)
    elif isinstance(expected, list):
        assert len(expected) == len(decoded), path
        for i, (a, b) in enumerate(zip(expected, decoded, strict=True)):
            assert_same(a, b, f'{path}[{i}]')
    elif isinstance(expected, float):
        assert np.float32(expected) == np.float32(decoded) or expected == decoded, path
    else:
        assert expected == decoded, f'{path}: {expected!r} != {decoded!r}'
