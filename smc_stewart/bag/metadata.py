"""``metadata.yaml`` of a rosbag2 bag directory (format version 9, ROS 2 Jazzy).

The same document, without its top-level ``rosbag2_bagfile_information`` key, is stored in
each ``.mcap`` file as the ``rosbag2`` metadata record (key ``serialized_metadata``), as
rosbag2's MCAP storage plugin does, so a lone ``.mcap`` still describes its bag.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.qos import YamlDumper, parse_qos_profiles

__all__ = [
    'METADATA_FILE',
    'METADATA_VERSION',
    'FileInfo',
    'TopicInfo',
    'bag_metadata',
    'read_metadata',
    'write_metadata',
]

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9  # rosbag2 on Jazzy: QoS policies as enum names
STORAGE_IDENTIFIER = 'mcap'
SERIALIZATION_FORMAT = 'cdr'
TOP_KEY = 'rosbag2_bagfile_information'


@dataclass
class TopicInfo:
    """One recorded topic: what ``ros2 bag info`` lists."""

    name: str
    type_name: str
    qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ''
    serialization_format: str = SERIALIZATION_FORMAT
    message_count: int = 0


@dataclass
class FileInfo:
    """One storage file of a bag (path relative to the bag directory); times in ns."""

    path: str
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0


def _time_range(files: list[FileInfo]) -> tuple[int, int]:
    used = [f for f in files if f.message_count]
    if not used:
        return 0, 0
    start = min(f.starting_time_ns for f in used)
    end = max(f.starting_time_ns + f.duration_ns for f in used)
    return start, end - start


def bag_metadata(
    files: list[FileInfo],
    topics: list[TopicInfo],
    *,
    ros_distro: str | None = None,
    custom_data: dict[str, str] | None = None,
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (without the top-level key)."""
    start, duration = _time_range(files)
    return {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.message_count for f in files),
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.type_name,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': t.qos_profiles,
                    'type_description_hash': t.type_description_hash,
                },
                'message_count': t.message_count,
            }
            for t in topics
        ],
        'compression_format': '',  # MCAP compresses chunks inside the storage file
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [
            {
                'path': f.path,
                'starting_time': {'nanoseconds_since_epoch': f.starting_time_ns},
                'duration': {'nanoseconds': f.duration_ns},
                'message_count': f.message_count,
            }
            for f in files
        ],
        'custom_data': custom_data or None,
        'ros_distro': ros_distro or os.environ.get('ROS_DISTRO', 'jazzy'),
    }


def dump_metadata(info: dict[str, Any]) -> str:
    """YAML text of the mapping returned by :func:`bag_metadata` (no top-level key)."""
    return yaml.dump(info, Dumper=YamlDumper, default_flow_style=False, sort_keys=False)


def write_metadata(bag_dir: str | os.PathLike, info: dict[str, Any]) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (temporary file, then rename)."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_suffix('.yaml.tmp')
    text = yaml.dump({TOP_KEY: info}, Dumper=YamlDumper, default_flow_style=False, sort_keys=False)
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError as exc:
        raise BagError(f'cannot write {path}: {exc.strerror}') from exc
    return path


def read_metadata(bag_dir: str | os.PathLike) -> tuple[list[FileInfo], list[TopicInfo], dict]:
    """Parse ``metadata.yaml``: (files, topics, the raw mapping).

    Raises
    ------
    BagError
        If the file is missing, not YAML, of an unsupported version or storage, or lacks keys.
    """
    path = Path(bag_dir) / METADATA_FILE
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise BagError(f'cannot read {path}: {exc.strerror}') from exc
    except yaml.YAMLError as exc:
        raise BagError(f'{path} is not valid YAML: {exc}') from exc
    if not isinstance(doc, dict) or not isinstance(doc.get(TOP_KEY), dict):
        raise BagError(f'{path}: no {TOP_KEY} mapping (not a rosbag2 metadata file)')
    info = doc[TOP_KEY]
    try:
        version = int(info['version'])
        if version > METADATA_VERSION:
            raise BagError(f'{path}: metadata version {version} is newer than {METADATA_VERSION}')
        storage = info['storage_identifier']
        if storage != STORAGE_IDENTIFIER:
            raise BagError(f"{path}: storage '{storage}' is not supported (only mcap)")
        topics = [
            TopicInfo(
                name=entry['topic_metadata']['name'],
                type_name=entry['topic_metadata']['type'],
                qos_profiles=parse_qos_profiles(
                    entry['topic_metadata'].get('offered_qos_profiles')
                ),
                type_description_hash=entry['topic_metadata'].get('type_description_hash', ''),
                serialization_format=entry['topic_metadata']['serialization_format'],
                message_count=int(entry['message_count']),
            )
            for entry in info['topics_with_message_count'] or []
        ]
        files = [
            FileInfo(
                path=entry['path'],
                starting_time_ns=int(entry['starting_time']['nanoseconds_since_epoch']),
                duration_ns=int(entry['duration']['nanoseconds']),
                message_count=int(entry['message_count']),
            )
            for entry in info.get('files') or []
        ]
        if not files:
            files = [FileInfo(path=p) for p in info['relative_file_paths']]
    except (KeyError, TypeError, ValueError) as exc:
        raise BagError(f'{path}: missing or malformed field {exc}') from exc
    return files, topics, info
