"""Per-topic CSV export of a bag (``smc-stewart export BAG --csv DIR``).

One file per topic, named after the topic (``/limbs/state`` -> ``limbs__state.csv``). The
first columns are ``log_time_ns`` and ``publish_time_ns``; then every field of the
message, flattened with dots (``header.stamp.sec``, ``pose.position.x``). Arrays of numbers
or strings get one column per element (``position[0]``, ...; a message with fewer elements
leaves the cell empty); arrays of messages (``DiagnosticArray.status``) are written as one
JSON cell. Floats are written with ``repr`` so no digit is lost (nm-scale errors survive).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.reader import BagReader

__all__ = ['csv_name', 'export_csv', 'flatten_message']

_TIME_COLUMNS = ('log_time_ns', 'publish_time_ns')


def csv_name(topic: str) -> str:
    """File name for a topic: ``/limbs/state`` -> ``limbs__state.csv``."""
    return topic.strip('/').replace('/', '__') + '.csv'


def _is_message(value: Any) -> bool:
    return hasattr(value, '__slots__') and hasattr(value, '_type')


def _to_plain(value: Any) -> Any:
    if _is_message(value):
        return {name: _to_plain(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, (list, tuple)):
        return [_to_plain(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value


def flatten_message(message: Any, prefix: str = '') -> dict[str, Any]:
    """Flat ``{column: value}`` of a decoded message (see the module docstring)."""
    flat: dict[str, Any] = {}
    for name in message.__slots__:
        value = getattr(message, name)
        key = f'{prefix}{name}'
        if _is_message(value):
            flat.update(flatten_message(value, key + '.'))
        elif isinstance(value, (list, tuple, bytes, bytearray)):
            items = list(value)
            if any(_is_message(v) for v in items):
                flat[key] = json.dumps(_to_plain(items))
            else:
                for i, item in enumerate(items):
                    flat[f'{key}[{i}]'] = item
        else:
            flat[key] = value
    return flat


def _cell(value: Any) -> Any:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, bool):
        return int(value)
    return value


def export_csv(
    bag: str | os.PathLike, out_dir: str | os.PathLike, topics: Iterable[str] | None = None
) -> dict[str, Path]:
    """Write one CSV per topic; return topic -> file path.

    Parameters
    ----------
    bag : str or os.PathLike
        Bag directory or ``.mcap`` file.
    out_dir : str or os.PathLike
        Created if missing.
    topics : iterable of str, optional
        Only these topics (default: all).

    Raises
    ------
    BagError
        Unreadable bag, unknown topic, or unwritable output directory.
    """
    reader = BagReader(bag)
    wanted = sorted(reader.topics) if topics is None else list(topics)
    unknown = [t for t in wanted if t not in reader.topics]
    if unknown:
        raise BagError(f'topic(s) {unknown} not in bag {bag}; it has {sorted(reader.topics)}')
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BagError(f'cannot create {out}: {exc.strerror}') from exc
    # Two passes keep memory flat: the header needs the union of columns (arrays vary).
    columns: dict[str, dict[str, None]] = {t: {} for t in wanted}
    for msg, decoded in reader.decoded_messages(wanted):
        columns[msg.topic].update(dict.fromkeys(flatten_message(decoded)))
    paths = {t: out / csv_name(t) for t in wanted}
    handles = {}
    try:
        writers = {}
        for topic, path in paths.items():
            handles[topic] = open(path, 'w', newline='')  # noqa: SIM115 (closed below)
            writer = csv.writer(handles[topic])
            writer.writerow([*_TIME_COLUMNS, *columns[topic]])
            writers[topic] = writer
        for msg, decoded in reader.decoded_messages(wanted):
            flat = flatten_message(decoded)
            writers[msg.topic].writerow(
                [
                    msg.log_time_ns,
                    msg.publish_time_ns,
                    *(_cell(flat.get(c, '')) for c in columns[msg.topic]),
                ]
            )
    except OSError as exc:
        raise BagError(f'cannot write CSV in {out}: {exc.strerror}') from exc
    finally:
        for handle in handles.values():
            handle.close()
    return paths
