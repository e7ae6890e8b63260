"""Write rosbag2 bag directories with MCAP storage, as ``ros2 bag record -s mcap`` does.

Layout of a bag ``OUT/``::

    OUT/metadata.yaml      rosbag2 metadata, version 9 (Jazzy)
    OUT/OUT_0.mcap         profile ros2; schemas ros2msg; channels cdr with
    OUT/OUT_1.mcap ...     offered_qos_profiles + topic_type_hash; a 'rosbag2' metadata record

Durability: chunks are closed and handed to the kernel at least every ``flush_period_s``
(:meth:`BagWriter.maybe_flush`, called on every write and by the recorder's timer), so a
process killed with SIGKILL leaves every message older than that on disk; the kernel keeps
written data when the process dies. :func:`smc_stewart.bag.recover.recover_bag` turns such
an unfinished file into a complete one and writes ``metadata.yaml``.

Files are split by size or by log-time span on request; each file starts with every
schema and channel, so each is readable alone.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, IndexType, Writer

from smc_stewart import __version__
from smc_stewart.bag.errors import BagError
from smc_stewart.bag.metadata import (
    SERIALIZATION_FORMAT,
    FileInfo,
    TopicInfo,
    bag_metadata,
    dump_metadata,
    write_metadata,
)
from smc_stewart.bag.qos import dump_qos_profiles
from smc_stewart.bag.schemas import SCHEMA_ENCODING, message_definition, type_description_hash
from smc_stewart.core.params import require_float, require_int, require_str
from smc_stewart.interfaces import NS_PER_S

__all__ = ['COMPRESSIONS', 'BagWriter', 'McapFileWriter', 'WriterOptions']

PROFILE = 'ros2'
LIBRARY = f'smc_stewart {__version__} (rosbag2-compatible)'
COMPRESSIONS = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
}
MIN_CHUNK_SIZE_BYTES = 1024
_MESSAGE_RECORD_OVERHEAD_BYTES = 31  # opcode, length, channel, sequence, two times


@dataclass(frozen=True)
class WriterOptions:
    """How a bag is written.

    Attributes
    ----------
    compression : str
        MCAP chunk compression: ``zstd``, ``lz4`` or ``none``.
    chunk_size_bytes : int
        A chunk is closed when its uncompressed size passes this.
    flush_period_s : float
        A chunk is closed and written at least this often [s]: the most a SIGKILL loses.
    max_file_size_bytes : int
        Start a new ``.mcap`` when the current one passes this size (0: never).
    max_file_duration_s : float
        Start a new ``.mcap`` when its messages span this long in log time [s] (0: never).
    """

    compression: str = 'zstd'
    chunk_size_bytes: int = 256 * 1024
    flush_period_s: float = 0.5
    max_file_size_bytes: int = 0
    max_file_duration_s: float = 0.0

    def __post_init__(self) -> None:
        params = {
            'bag.compression': self.compression,
            'bag.chunk_size_bytes': self.chunk_size_bytes,
            'bag.flush_period_s': self.flush_period_s,
            'bag.max_file_size_bytes': self.max_file_size_bytes,
            'bag.max_file_duration_s': self.max_file_duration_s,
        }
        _validate(params)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> WriterOptions:
        """From flat parameters ``bag.compression``, ``bag.chunk_size_bytes``, ... (bag.yaml).

        Raises
        ------
        smc_stewart.core.params.ConfigError
            Naming the key and the bad value.
        """
        return cls(**_validate(params))


def _validate(params: Mapping[str, Any]) -> dict[str, Any]:
    return {
        'compression': require_str(params, 'bag.compression', choices=COMPRESSIONS),
        'chunk_size_bytes': require_int(
            params, 'bag.chunk_size_bytes', min_value=MIN_CHUNK_SIZE_BYTES
        ),
        'flush_period_s': require_float(
            params, 'bag.flush_period_s', min_value=0.0, max_value=1.0, min_inclusive=False
        ),
        'max_file_size_bytes': require_int(params, 'bag.max_file_size_bytes', min_value=0),
        'max_file_duration_s': require_float(params, 'bag.max_file_duration_s', min_value=0.0),
    }


def _os_error(path: Path, exc: OSError) -> BagError:
    reason = exc.strerror or str(exc)
    return BagError(f'cannot write bag file {path}: {reason}')


class McapFileWriter:
    """One rosbag2-profile ``.mcap`` file: schemas per type, channels per topic, statistics.

    Built on :class:`mcap.writer.Writer` (chunked, compressed, fully indexed). Used by
    :class:`BagWriter` and by recovery.

    Parameters
    ----------
    path : pathlib.Path
        File to create; an existing file is never overwritten.
    options : WriterOptions
        Compression and chunk size.
    """

    def __init__(self, path: Path, options: WriterOptions) -> None:
        self.path = path
        self._chunk_size_bytes = options.chunk_size_bytes
        try:
            self._stream = open(path, 'xb')  # noqa: SIM115 (closed in finish/abort)
        except FileExistsError as exc:
            raise BagError(f'{path} exists already, not overwriting') from exc
        except OSError as exc:
            raise _os_error(path, exc) from exc
        self._writer = Writer(
            self._stream,
            chunk_size=options.chunk_size_bytes,
            compression=COMPRESSIONS[options.compression],
            index_types=IndexType.ALL,
        )
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.info = FileInfo(path=path.name)
        self._start_ns = self._end_ns = 0
        self._pending_bytes = 0
        self._guard(self._writer.start, PROFILE, LIBRARY)

    def _guard(self, fn: Callable, *args: Any) -> Any:
        try:
            return fn(*args)
        except OSError as exc:
            raise _os_error(self.path, exc) from exc

    @property
    def size_bytes(self) -> int:
        """Bytes in the file so far plus the (uncompressed) size of the open chunk."""
        return self._stream.tell() + self._pending_bytes

    def add_topic(self, topic: TopicInfo, definition: str) -> int:
        """Register schema (once per type) and channel; return the channel id."""
        schema_id = self._schemas.get(topic.type_name)
        if schema_id is None:
            schema_id = self._guard(
                self._writer.register_schema,
                topic.type_name,
                SCHEMA_ENCODING,
                definition.encode(),
            )
            self._schemas[topic.type_name] = schema_id
        metadata = {
            'offered_qos_profiles': dump_qos_profiles(topic.qos_profiles),
            'topic_type_hash': topic.type_description_hash,
        }
        channel_id = self._guard(
            self._writer.register_channel,
            topic.name,
            topic.serialization_format,
            schema_id,
            metadata,
        )
        self._channels[topic.name] = channel_id
        return channel_id

    def write(
        self, channel_id: int, data: bytes, log_time_ns: int, publish_time_ns: int, sequence: int
    ) -> None:
        """Append one CDR message (times in integer ns)."""
        info = self.info
        if info.message_count == 0:
            self._start_ns = self._end_ns = log_time_ns
        else:
            self._start_ns = min(self._start_ns, log_time_ns)
            self._end_ns = max(self._end_ns, log_time_ns)
        info.starting_time_ns = self._start_ns
        info.duration_ns = self._end_ns - self._start_ns
        info.message_count += 1
        self._guard(
            self._writer.add_message,
            channel_id,
            log_time_ns,
            data,
            publish_time_ns,
            sequence & 0xFFFFFFFF,
        )
        self._pending_bytes += len(data) + _MESSAGE_RECORD_OVERHEAD_BYTES
        if self._pending_bytes > self._chunk_size_bytes:
            self._pending_bytes = 0  # the mcap writer has closed the chunk

    def flush(self) -> None:
        """Close the open chunk (if any) and hand everything to the kernel."""
        self._guard(self._writer.flush)
        self._pending_bytes = 0

    def finish(self, serialized_metadata: str) -> None:
        """Write the ``rosbag2`` metadata record, the summary and the footer; close the file."""
        try:
            self._writer.flush()
            self._writer.add_metadata('rosbag2', {'serialized_metadata': serialized_metadata})
            self._writer.finish()
            self._stream.close()
        except OSError as exc:
            self.abort()
            raise _os_error(self.path, exc) from exc

    def abort(self) -> None:
        """Close the file without a summary (what is on disk stays recoverable)."""
        # A full disk may refuse the last buffered bytes; recovery reads the rest.
        with contextlib.suppress(OSError):
            self._stream.close()


class BagWriter:
    """A rosbag2 bag directory being written.

    Lifecycle: :meth:`open`, :meth:`add_topic` per topic, :meth:`write` per message,
    :meth:`close` (writes ``metadata.yaml``). Usable as a context manager.

    Parameters
    ----------
    path : str or os.PathLike
        The bag directory; it must not exist yet (or be empty).
    options : WriterOptions
        Compression, chunking, flush period and splitting.
    clock : callable, optional
        Monotonic seconds for the flush period (default :func:`time.monotonic`); log times
        come from the caller and may be simulated time.

    Examples
    --------
    >>> with BagWriter('/tmp/run1') as bag:                       # doctest: +SKIP
    ...     bag.add_topic('/limbs/state', 'sensor_msgs/msg/JointState', qos_profiles)
    ...     bag.write('/limbs/state', cdr_bytes, log_time_ns, publish_time_ns)
    """

    def __init__(
        self,
        path: str | os.PathLike,
        options: WriterOptions | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        self.options = options or WriterOptions()
        self._clock = clock
        self._custom_data = dict(custom_data or {})
        self._topics: dict[str, TopicInfo] = {}
        self._definitions: dict[str, str] = {}
        self._channel_ids: dict[str, int] = {}
        self._files: list[FileInfo] = []
        self._current: McapFileWriter | None = None
        self._last_flush = 0.0
        self._closed = False

    # -- lifecycle -----------------------------------------------------------------------
    def open(self) -> BagWriter:
        """Create the directory and the first ``.mcap`` file."""
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagError(f'{self.path} exists already and is not an empty directory')
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise BagError(f'cannot create bag directory {self.path}: {exc.strerror}') from exc
        if not os.access(self.path, os.W_OK):
            raise BagError(f'cannot write bag directory {self.path}: permission denied')
        self._start_file()
        return self

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._current is not None

    @property
    def files(self) -> list[FileInfo]:
        """Files written so far (the current one last)."""
        return list(self._files)

    @property
    def topics(self) -> dict[str, TopicInfo]:
        return dict(self._topics)

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self._files)

    def _start_file(self) -> None:
        name = f'{self.path.name}_{len(self._files)}.mcap'
        current = McapFileWriter(self.path / name, self.options)
        self._current = current
        self._files.append(current.info)
        for topic in self._topics.values():
            self._channel_ids[topic.name] = current.add_topic(
                topic, self._definitions[topic.type_name]
            )
        self._last_flush = self._clock()

    def _metadata(self) -> dict[str, Any]:
        return bag_metadata(
            self._files, list(self._topics.values()), custom_data=self._custom_data or None
        )

    def _finish_file(self) -> None:
        current, self._current = self._current, None
        if current is not None:
            current.finish(dump_metadata(self._metadata()))

    def close(self) -> None:
        """Finish the current file and write ``metadata.yaml`` (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._finish_file()
        finally:
            if self._files:
                write_metadata(self.path, self._metadata())

    def abort(self) -> None:
        """Stop without finishing (after a write error); the data on disk stays recoverable."""
        self._closed = True
        current, self._current = self._current, None
        if current is not None:
            current.abort()

    # -- topics and messages ----------------------------------------------------------------
    def has_topic(self, name: str) -> bool:
        return name in self._topics

    def add_topic(
        self,
        name: str,
        type_name: str,
        qos_profiles: Iterable[Mapping[str, Any]] = (),
        *,
        type_hash: str | None = None,
        definition: str | None = None,
    ) -> None:
        """Declare a topic before its first message.

        Parameters
        ----------
        name, type_name : str
            ``/limbs/state``, ``sensor_msgs/msg/JointState``.
        qos_profiles : iterable of dict
            The publishers' offered QoS (:mod:`smc_stewart.bag.qos` dicts).
        type_hash : str, optional
            RIHS01 hash; looked up in the installed type description when omitted.
        definition : str, optional
            ``ros2msg`` text with dependencies; built from the installed ``.msg`` when omitted.

        Raises
        ------
        BagError
            Topic already declared, definition not found, or the file cannot be written.
        """
        if self._current is None:
            raise BagError(f'bag {self.path} is not open')
        if name in self._topics:
            raise BagError(f'topic {name} is already in bag {self.path}')
        if type_name not in self._definitions:
            self._definitions[type_name] = (
                definition if definition is not None else message_definition(type_name)
            )
        topic = TopicInfo(
            name=name,
            type_name=type_name,
            qos_profiles=[dict(p) for p in qos_profiles],
            type_description_hash=(
                type_hash if type_hash is not None else type_description_hash(type_name)
            ),
            serialization_format=SERIALIZATION_FORMAT,
        )
        self._channel_ids[name] = self._current.add_topic(topic, self._definitions[type_name])
        self._topics[name] = topic

    def write(
        self,
        topic: str,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append one serialised (CDR) message.

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        data : bytes
            The CDR bytes as received (``raw=True`` subscription).
        log_time_ns : int
            Receive time [ns] (node clock: simulated under ``use_sim_time``).
        publish_time_ns : int, optional
            Send time [ns] (the middleware's source timestamp); defaults to ``log_time_ns``.
        sequence : int
            Publisher sequence number, if known.
        """
        current = self._current
        if current is None:
            raise BagError(f'bag {self.path} is not open')
        try:
            channel_id = self._channel_ids[topic]
        except KeyError:
            raise BagError(f'topic {topic} was not added to bag {self.path}') from None
        if self._should_split(current, log_time_ns):
            self._split()
            current = self._current
            channel_id = self._channel_ids[topic]
        current.write(
            channel_id,
            data,
            log_time_ns,
            log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence,
        )
        self._topics[topic].message_count += 1
        self.maybe_flush()

    def _should_split(self, current: McapFileWriter, log_time_ns: int) -> bool:
        opts = self.options
        if current.info.message_count == 0:
            return False
        if opts.max_file_size_bytes and current.size_bytes >= opts.max_file_size_bytes:
            return True
        if opts.max_file_duration_s:
            span_ns = log_time_ns - current.info.starting_time_ns
            return span_ns >= opts.max_file_duration_s * NS_PER_S
        return False

    def _split(self) -> None:
        self._finish_file()
        self._start_file()
        write_metadata(self.path, self._metadata())

    def maybe_flush(self) -> bool:
        """Flush if the flush period has passed since the last flush; True if it flushed."""
        if self._current is None:
            return False
        now = self._clock()
        if now - self._last_flush < self.options.flush_period_s:
            return False
        self._current.flush()
        self._last_flush = now
        return True

    def flush(self) -> None:
        """Close the open chunk and hand it to the kernel now."""
        if self._current is not None:
            self._current.flush()
            self._last_flush = self._clock()
