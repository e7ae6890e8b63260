"""What is in a bag: topics, types, counts, time range and QoS (``smc-stewart info``).

Read from the MCAP summaries (statistics and channels), so a bag of any size is described
without reading its messages.
"""

from __future__ import annotations

import datetime as dt
import os
from typing import Any

from smc_stewart.bag.reader import BagReader
from smc_stewart.interfaces import NS_PER_S

__all__ = ['bag_info', 'format_info']


def bag_info(path: str | os.PathLike) -> dict[str, Any]:
    """The JSON document of ``smc-stewart info --json``.

    Returns
    -------
    dict
        ``path``, ``storage_identifier`` ('mcap'), ``files`` (names), ``size_bytes``,
        ``message_count``, ``start_ns``, ``end_ns``, ``duration_s`` and ``topics``: a mapping
        topic name -> ``{type, count, serialization_format, type_description_hash, qos}``
        where ``qos`` is the list of offered profiles (rosbag2 version 9 dicts).

    Raises
    ------
    smc_stewart.bag.errors.BagError
        If the bag is missing, unfinished or corrupt.
    """
    reader = BagReader(path)
    return {
        'path': str(reader.path),
        'storage_identifier': 'mcap',
        'files': [p.name for p in reader.files],
        'size_bytes': sum(p.stat().st_size for p in reader.files),
        'message_count': reader.message_count,
        'start_ns': reader.start_ns,
        'end_ns': reader.end_ns,
        'duration_s': reader.duration_ns / NS_PER_S,
        'topics': {
            name: {
                'type': topic.type_name,
                'count': topic.message_count,
                'serialization_format': topic.serialization_format,
                'type_description_hash': topic.type_description_hash,
                'qos': topic.qos_profiles,
            }
            for name, topic in sorted(reader.topics.items())
        },
    }


def _stamp(ns: int) -> str:
    seconds = float(ns) / NS_PER_S  # float(ns) first: the digits shown by earlier versions
    when = dt.datetime.fromtimestamp(seconds, tz=dt.UTC)
    return f'{when:%Y-%m-%d %H:%M:%S.%f} UTC ({seconds:.9f} s)'


def _qos_summary(profiles: list[dict[str, Any]]) -> str:
    if not profiles:
        return 'no QoS recorded'
    kinds = sorted({f'{p["reliability"]}/{p["durability"]}' for p in profiles})
    return f'{len(profiles)} publisher(s): {", ".join(kinds)}'


def format_info(info: dict[str, Any]) -> str:
    """Human-readable text like ``ros2 bag info``."""
    mib = info['size_bytes'] / 2**20
    lines = [
        f'Files:             {", ".join(info["files"])}',
        f'Bag size:          {mib:.3f} MiB',
        'Storage id:        mcap',
        f'Duration:          {info["duration_s"]:.9f} s',
        f'Start:             {_stamp(info["start_ns"])}',
        f'End:               {_stamp(info["end_ns"])}',
        f'Messages:          {info["message_count"]}',
        f'Topics:            {len(info["topics"])}',
    ]
    width = max((len(n) for n in info['topics']), default=0)
    for name, topic in info['topics'].items():
        lines.append(
            f'  {name:<{width}}  {topic["type"]:<36} {topic["count"]:>9}  '
            f'{topic["serialization_format"]}  {_qos_summary(topic["qos"])}'
        )
    return '\n'.join(lines)
