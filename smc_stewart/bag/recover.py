"""Recover a bag whose recorder died (SIGKILL, power loss, full disk) before closing it.

An unfinished ``.mcap`` has every chunk the recorder flushed (at least once per
``bag.flush_period_s``) but no summary, no footer and usually a partial last record; the
bag directory has no (or a stale) ``metadata.yaml``. Recovery reads each unfinished file
record by record up to the first incomplete or corrupt one (chunk CRCs are checked), writes
the salvaged schemas, channels and messages into a complete, indexed ``.mcap`` that replaces
the unfinished one, and writes ``metadata.yaml`` for the whole bag from the files' contents.
Complete files are left untouched.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.metadata import (
    FileInfo,
    TopicInfo,
    bag_metadata,
    dump_metadata,
    write_metadata,
)
from smc_stewart.bag.qos import parse_qos_profiles
from smc_stewart.bag.reader import PARSE_ERRORS, _read_summary, mcap_files
from smc_stewart.bag.writer import McapFileWriter, WriterOptions

__all__ = ['FileRecovery', 'RecoveryReport', 'recover_bag']

_LOG = logging.getLogger(__name__)


@dataclass
class FileRecovery:
    """What happened to one storage file."""

    path: str
    status: str  # 'complete' (untouched) or 'recovered'
    message_count: int
    lost_bytes: int = 0
    reason: str = ''


@dataclass
class RecoveryReport:
    """Result of :func:`recover_bag`."""

    bag_dir: Path
    files: list[FileRecovery] = field(default_factory=list)

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)

    @property
    def recovered(self) -> bool:
        """True if any file needed recovery."""
        return any(f.status == 'recovered' for f in self.files)


def _topic_from_channel(channel: Channel, schema: Schema | None) -> TopicInfo:
    return TopicInfo(
        name=channel.topic,
        type_name=schema.name if schema else '',
        qos_profiles=parse_qos_profiles(channel.metadata.get('offered_qos_profiles')),
        type_description_hash=channel.metadata.get('topic_type_hash', ''),
        serialization_format=channel.message_encoding,
    )


def _salvage(path: Path, options: WriterOptions) -> tuple[FileRecovery, FileInfo, dict]:
    """Copy the readable prefix of ``path`` into a complete file that replaces it."""
    size = path.stat().st_size
    tmp = path.with_name(path.name + '.recovering')
    if tmp.exists():
        tmp.unlink()
    out = McapFileWriter(tmp, options)
    schemas: dict[int, Schema] = {}
    channel_map: dict[int, int] = {}
    channel_topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    topics: dict[str, TopicInfo] = {}
    good_offset = 0
    reason = ''
    with open(path, 'rb') as stream:
        reader = StreamReader(stream, validate_crcs=True, record_size_limit=size)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    schema = schemas.get(record.schema_id)
                    topic = _topic_from_channel(record, schema)
                    definition = schema.data.decode() if schema else ''
                    channel_map[record.id] = out.add_topic(topic, definition)
                    channel_topics[record.id] = topic.name
                    topics[topic.name] = topic
                    counts.setdefault(topic.name, 0)
                elif isinstance(record, Message) and record.channel_id in channel_map:
                    counts[channel_topics[record.channel_id]] += 1
                    out.write(
                        channel_map[record.channel_id],
                        record.data,
                        record.log_time,
                        record.publish_time,
                        record.sequence,
                    )
                good_offset = stream.tell()
        except PARSE_ERRORS as exc:
            reason = f'{type(exc).__name__}: {exc}'
    counted = [replace(t, message_count=counts[t.name]) for t in topics.values()]
    out.finish(dump_metadata(bag_metadata([out.info], counted)))
    os.replace(tmp, path)
    info = FileInfo(
        path=path.name,
        starting_time_ns=out.info.starting_time_ns,
        duration_ns=out.info.duration_ns,
        message_count=out.info.message_count,
    )
    result = FileRecovery(
        path=path.name,
        status='recovered',
        message_count=info.message_count,
        lost_bytes=max(0, size - good_offset),
        reason=reason or 'no summary',
    )
    return result, info, {t: (topics[t], counts.get(t, 0)) for t in topics}


def recover_bag(path: str | os.PathLike, options: WriterOptions | None = None) -> RecoveryReport:
    """Make an unfinished bag readable and (re)write its ``metadata.yaml``.

    Parameters
    ----------
    path : str or os.PathLike
        The bag directory.
    options : WriterOptions, optional
        Compression and chunk size for the rewritten files.

    Returns
    -------
    RecoveryReport
        Per file: complete or recovered, messages kept, bytes lost at the end.

    Raises
    ------
    BagError
        If ``path`` is not a directory with ``.mcap`` files, or a file cannot be rewritten.
    """
    bag_dir = Path(path)
    if not bag_dir.is_dir():
        raise BagError(f'{bag_dir} is not a bag directory')
    paths = mcap_files(bag_dir)
    if not paths:
        raise BagError(f'{bag_dir} has no .mcap files to recover')
    options = options or WriterOptions()
    report = RecoveryReport(bag_dir=bag_dir)
    files: list[FileInfo] = []
    topics: dict[str, TopicInfo] = {}
    for file_path in paths:
        try:
            summary = _read_summary(file_path)
        except BagError as exc:
            _LOG.info('recovering %s: %s', file_path, exc)
            try:
                result, info, per_topic = _salvage(file_path, options)
            except OSError as err:
                raise BagError(f'cannot rewrite {file_path}: {err.strerror}') from err
        else:
            info = FileInfo(
                path=file_path.name,
                starting_time_ns=summary.start_ns if summary.message_count else 0,
                duration_ns=summary.end_ns - summary.start_ns if summary.message_count else 0,
                message_count=summary.message_count,
            )
            result = FileRecovery(file_path.name, 'complete', summary.message_count)
            per_topic = {
                channel.topic: (
                    _topic_from_channel(channel, summary.schemas.get(channel.schema_id)),
                    summary.channel_counts.get(channel_id, 0),
                )
                for channel_id, channel in summary.channels.items()
            }
        report.files.append(result)
        files.append(info)
        for name, (topic, count) in per_topic.items():
            merged = topics.setdefault(name, topic)
            merged.message_count += count
    write_metadata(bag_dir, bag_metadata(files, list(topics.values())))
    return report
