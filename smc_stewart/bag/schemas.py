"""Message definitions (``ros2msg`` schema text) and type hashes from the installed ``.msg`` files.

rosbag2 stores, for every message type, the type's ``.msg`` text followed by the text of
every type it depends on, each introduced by a delimiter line of 80 ``=`` and a
``MSG: <package>/<Type>`` line (rosbag2_cpp ``LocalMessageDefinitionSource``). Readers such as
Foxglove, ``mcap_ros2`` and ``rosbags`` parse that concatenation to decode CDR without the
message packages installed. This module builds the same text from the ``share/<pkg>/msg``
directories of the ament prefixes (``$AMENT_PREFIX_PATH``; ``sys.prefix`` when it is unset,
which is where the PyPI ROS wheels install them) and caches it per type.

The RIHS01 type description hash (ROS 2 Iron and later) is read from the ``<Type>.json``
file that rosidl installs next to the ``.msg``.
"""

from __future__ import annotations

import functools
import json
import os
import re
import struct
import sys
from pathlib import Path

from smc_stewart.bag.errors import BagError
from smc_stewart.interfaces import NS_PER_S

__all__ = [
    'SCHEMA_ENCODING',
    'ament_prefixes',
    'has_leading_stamp',
    'leading_stamp_ns',
    'message_definition',
    'normalize_type_name',
    'type_description_hash',
]

SCHEMA_ENCODING = 'ros2msg'
DELIMITER = '=' * 80 + '\n'

# A field type at the start of a line: "foo_msgs/Bar" in "foo_msgs/Bar[] bar" (rosbag2's rule).
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset(
    {'bool', 'byte', 'char', 'float32', 'float64', 'string', 'wstring'}
    | {f'{sign}int{bits}' for sign in ('', 'u') for bits in (8, 16, 32, 64)}
)
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_STAMP_TYPES = frozenset({'std_msgs/Header', 'builtin_interfaces/Time'})
_CDR_HEADER_BYTES = 4  # encapsulation: representation id (2), options (2)
_STAMP_LE = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')
_TYPE_NAME = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')


def ament_prefixes() -> tuple[Path, ...]:
    """Install prefixes to search, in order: ``$AMENT_PREFIX_PATH``, then ``sys.prefix``."""
    env = os.environ.get('AMENT_PREFIX_PATH', '')
    prefixes = [Path(p) for p in env.split(os.pathsep) if p]
    if Path(sys.prefix) not in prefixes:
        prefixes.append(Path(sys.prefix))
    return tuple(prefixes)


def normalize_type_name(type_name: str) -> tuple[str, str, str]:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` into ``(pkg, 'msg', Type)``.

    Raises
    ------
    BagError
        If the name is not a ROS interface name.
    """
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise BagError(f"'{type_name}' is not a ROS message type name (expected pkg/msg/Type)")
    package, namespace, name = match.groups()
    return package, namespace or 'msg', name


@functools.cache
def _find_interface_file(package: str, namespace: str, name: str, suffix: str) -> Path:
    for prefix in ament_prefixes():
        path = prefix / 'share' / package / namespace / f'{name}{suffix}'
        if path.is_file():
            return path
    searched = ', '.join(str(p) for p in ament_prefixes())
    raise BagError(
        f'no {namespace}/{name}{suffix} of package {package} under share/ of {searched} '
        '(is the message package installed and AMENT_PREFIX_PATH set?)'
    )


def _dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text, sorted as rosbag2's ``std::set`` sorts."""
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


@functools.cache
def message_definition(type_name: str) -> str:
    """Full ``ros2msg`` definition of ``type_name`` with dependencies concatenated.

    Parameters
    ----------
    type_name : str
        ``geometry_msgs/msg/PoseStamped`` (or ``geometry_msgs/PoseStamped``).

    Returns
    -------
    str
        The type's ``.msg`` text, then for each dependency (depth first, each once) a line of
        80 ``=``, ``MSG: <pkg>/<Type>`` and its text, exactly as rosbag2 writes it.

    Raises
    ------
    BagError
        If a definition file is missing.
    """
    seen: set[tuple[str, str, str]] = set()

    def expand(package: str, namespace: str, name: str) -> str:
        text = _find_interface_file(package, namespace, name, '.msg').read_text()
        out = text
        for dep in _dependencies(text, package):
            key = normalize_type_name(dep)
            if key in seen:
                continue
            seen.add(key)
            out += '\n' + DELIMITER + f'MSG: {dep}\n' + expand(*key)
        return out

    return expand(*normalize_type_name(type_name))


@functools.cache
def type_description_hash(type_name: str) -> str:
    """RIHS01 type description hash of ``type_name`` (``''`` if the package ships none)."""
    package, namespace, name = normalize_type_name(type_name)
    try:
        path = _find_interface_file(package, namespace, name, '.json')
    except BagError:
        return ''
    try:
        hashes = json.loads(path.read_text())['type_hashes']
    except (OSError, ValueError, KeyError) as exc:
        raise BagError(f'{path}: unreadable type description ({exc})') from exc
    full_name = f'{package}/{namespace}/{name}'
    for entry in hashes:
        if entry.get('type_name') == full_name:
            return str(entry.get('hash_string', ''))
    return ''


@functools.cache
def has_leading_stamp(type_name: str) -> bool:
    """True if the type's first field is a ``std_msgs/Header`` or a ``builtin_interfaces/Time``.

    Then the CDR bytes start (after the 4-byte encapsulation) with ``int32 sec, uint32
    nanosec`` of the stamp (PoseStamped, JointState, DiagnosticArray, rosgraph Clock, ...).
    """
    package, namespace, name = normalize_type_name(type_name)
    text = _find_interface_file(package, namespace, name, '.msg').read_text()
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) > 1 and '=' in parts[1]:
            continue  # a constant: "uint8 OK=0"
        field_type = parts[0]
        full = field_type if '/' in field_type else f'{package}/{field_type}'
        return full in _STAMP_TYPES
    return False


def leading_stamp_ns(data: bytes) -> int:
    """The leading stamp [ns] of a CDR message for which :func:`has_leading_stamp` holds."""
    layout = _STAMP_LE if len(data) > 1 and data[1] & 1 else _STAMP_BE
    try:
        sec, nanosec = layout.unpack_from(data, _CDR_HEADER_BYTES)
    except struct.error as exc:
        raise BagError(f'CDR message of {len(data)} bytes is too short for a stamp') from exc
    return sec * NS_PER_S + nanosec
