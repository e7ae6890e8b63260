"""Read rosbag2 MCAP bags: a bag directory (``metadata.yaml`` + ``.mcap`` files) or one ``.mcap``.

Every problem with the input (missing file, not MCAP, truncated, unfinished recording, bad
checksum, undecodable message) is a :class:`BagError` that names the file and, for an
unfinished recording, says how to recover it, never a traceback from deep inside a parser.
"""

from __future__ import annotations

import heapq
import os
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.metadata import METADATA_FILE, TopicInfo, read_metadata
from smc_stewart.bag.qos import parse_qos_profiles

__all__ = ['BagError', 'BagMessage', 'BagReader', 'mcap_files']

MCAP_SUFFIX = '.mcap'
# What the mcap parser, its decompressors and CDR decoding raise on damaged input.
_PARSE_ERRORS: tuple[type[BaseException], ...] = (
    McapError,
    struct.error,
    zlib.error,
    EOFError,
    ValueError,
    KeyError,
    IndexError,
    TypeError,
    RuntimeError,
    MemoryError,
)


def _parse_errors() -> tuple[type[BaseException], ...]:
    extra: list[type[BaseException]] = []
    try:
        import zstandard

        extra.append(zstandard.ZstdError)
    except ImportError:
        pass
    return _PARSE_ERRORS + tuple(extra)


PARSE_ERRORS = _parse_errors()


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: CDR bytes and integer-ns times."""

    topic: str
    type_name: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int
    sequence: int


def mcap_files(bag_dir: Path) -> list[Path]:
    """``.mcap`` files of a bag directory in split order (``<name>_0``, ``<name>_1``, ...)."""

    def key(path: Path) -> tuple[int, str]:
        stem = path.stem.rsplit('_', 1)
        index = int(stem[1]) if len(stem) == 2 and stem[1].isdigit() else -1
        return index, path.name

    return sorted((p for p in bag_dir.glob(f'*{MCAP_SUFFIX}') if p.is_file()), key=key)


def _unfinished_hint(path: Path) -> str:
    bag = path.parent if path.suffix == MCAP_SUFFIX else path
    return f'run `smc-stewart bag recover {bag}` to make what is on disk readable'


@dataclass
class _FileSummary:
    path: Path
    channels: dict[int, Any]
    schemas: dict[int, Any]
    channel_counts: dict[int, int]
    message_count: int
    start_ns: int
    end_ns: int


def _read_summary(path: Path) -> _FileSummary:
    try:
        with open(path, 'rb') as stream:
            size = os.fstat(stream.fileno()).st_size
            if size == 0:
                raise BagError(f'{path} is empty; {_unfinished_hint(path)}')
            reader = make_reader(stream)
            header = reader.get_header()
            if header.profile != 'ros2':
                raise BagError(f"{path}: MCAP profile '{header.profile}' is not ros2")
            summary = reader.get_summary()
    except OSError as exc:
        raise BagError(f'cannot read {path}: {exc.strerror}') from exc
    except PARSE_ERRORS as exc:
        raise BagError(
            f'{path} is truncated or corrupt ({type(exc).__name__}: {exc}); '
            + _unfinished_hint(path)
        ) from exc
    if summary is None or summary.statistics is None:
        raise BagError(f'{path} has no summary (recording not closed); ' + _unfinished_hint(path))
    stats = summary.statistics
    return _FileSummary(
        path=path,
        channels=dict(summary.channels),
        schemas=dict(summary.schemas),
        channel_counts=dict(stats.channel_message_counts),
        message_count=stats.message_count,
        start_ns=stats.message_start_time,
        end_ns=stats.message_end_time,
    )


class BagReader:
    """A bag opened for reading; the summary of every file is read at construction.

    Parameters
    ----------
    path : str or os.PathLike
        A bag directory or a single ``.mcap`` file.

    Attributes
    ----------
    topics : dict of str to TopicInfo
        Per topic: type, message count, offered QoS, type hash.
    message_count : int
    start_ns, end_ns : int
        Log time of the first and last message [ns] (0 for an empty bag).

    Raises
    ------
    BagError
        Missing path, unfinished or corrupt file, malformed ``metadata.yaml``.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.metadata: dict[str, Any] | None = None
        if self.path.is_dir():
            if (self.path / METADATA_FILE).is_file():
                files, _topics, self.metadata = read_metadata(self.path)
                paths = [self.path / Path(f.path).name for f in files]
                missing = [p for p in paths if not p.is_file()]
                if missing:
                    raise BagError(f'{self.path}: storage file {missing[0].name} is missing')
            else:
                paths = mcap_files(self.path)
                if not paths:
                    raise BagError(f'{self.path} is not a bag: no {METADATA_FILE}, no .mcap')
                raise BagError(
                    f'{self.path} has no {METADATA_FILE} (recording not closed); '
                    + _unfinished_hint(self.path)
                )
        elif self.path.is_file():
            paths = [self.path]
        else:
            raise BagError(f'{self.path} does not exist')
        self._files = [_read_summary(p) for p in paths]
        self.topics = self._collect_topics()
        self.message_count = sum(f.message_count for f in self._files)
        used = [f for f in self._files if f.message_count]
        self.start_ns = min((f.start_ns for f in used), default=0)
        self.end_ns = max((f.end_ns for f in used), default=0)

    @property
    def files(self) -> list[Path]:
        return [f.path for f in self._files]

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns

    def _collect_topics(self) -> dict[str, TopicInfo]:
        topics: dict[str, TopicInfo] = {}
        for summary in self._files:
            for channel_id, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                info = topics.get(channel.topic)
                if info is None:
                    info = TopicInfo(
                        name=channel.topic,
                        type_name=schema.name if schema else '',
                        qos_profiles=parse_qos_profiles(
                            channel.metadata.get('offered_qos_profiles')
                        ),
                        type_description_hash=channel.metadata.get('topic_type_hash', ''),
                        serialization_format=channel.message_encoding,
                    )
                    topics[channel.topic] = info
                info.message_count += summary.channel_counts.get(channel_id, 0)
        return topics

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Messages in log-time order across all files.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics (default: all).
        start_ns, end_ns : int, optional
            Log-time window [ns], start inclusive, end exclusive.

        Raises
        ------
        BagError
            If a chunk is corrupt (raised when iteration reaches it).
        """
        wanted = None if topics is None else set(topics)
        with ExitStack() as stack:
            streams = []
            for summary in self._files:
                stream = stack.enter_context(open(summary.path, 'rb'))
                streams.append(self._iter_file(summary, stream, wanted, start_ns, end_ns))
            yield from heapq.merge(*streams, key=lambda m: m.log_time_ns)

    def _iter_file(self, summary, stream, wanted, start_ns, end_ns) -> Iterator[BagMessage]:
        try:
            reader = make_reader(stream, validate_crcs=True)
            for schema, channel, message in reader.iter_messages(
                topics=None if wanted is None else sorted(wanted),
                log_time_order=True,
                starting_at=start_ns,
                ending_before=end_ns,
            ):
                yield BagMessage(
                    topic=channel.topic,
                    type_name=schema.name if schema else '',
                    data=bytes(message.data),
                    log_time_ns=message.log_time,
                    publish_time_ns=message.publish_time,
                    sequence=message.sequence,
                )
        except OSError as exc:
            raise BagError(f'cannot read {summary.path}: {exc.strerror}') from exc
        except PARSE_ERRORS as exc:
            raise BagError(
                f'{summary.path} has corrupt data ({type(exc).__name__}: {exc}); the '
                'messages before it were read, the damaged chunk cannot be'
            ) from exc

    def decoded_messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[BagMessage, Any]]:
        """Like :meth:`messages`, with each message decoded from its schema (``mcap_ros2``).

        The decoded objects have the message's fields as attributes; no message package is
        needed, only the definitions stored in the bag.
        """
        decoders: dict[str, Callable[[bytes], Any]] = {}
        definitions = self._definitions()
        for msg in self.messages(topics, start_ns, end_ns):
            decode = decoders.get(msg.type_name)
            if decode is None:
                decode = _make_decoder(msg.type_name, definitions.get(msg.type_name, ''))
                decoders[msg.type_name] = decode
            try:
                yield msg, decode(msg.data)
            except PARSE_ERRORS as exc:
                raise BagError(
                    f'message on {msg.topic} at {msg.log_time_ns} ns does not decode as '
                    f'{msg.type_name}: {exc}'
                ) from exc

    def _definitions(self) -> dict[str, str]:
        out: dict[str, str] = {}
        for summary in self._files:
            for schema in summary.schemas.values():
                out.setdefault(schema.name, schema.data.decode())
        return out


def _make_decoder(type_name: str, definition: str) -> Callable[[bytes], Any]:
    from mcap_ros2._dynamic import generate_dynamic

    try:
        decoders = generate_dynamic(type_name, definition)
    except PARSE_ERRORS as exc:
        raise BagError(f'schema of {type_name} in the bag cannot be parsed: {exc}') from exc
    try:
        return decoders[type_name]
    except KeyError:
        raise BagError(f'schema of {type_name} in the bag does not define it') from None
