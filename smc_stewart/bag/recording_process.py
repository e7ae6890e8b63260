"""A :class:`~smc_stewart.bag.recording.Recording` in a child process, for a recorder that
shares its process (and its one Python thread) with the control loop.

rosbag2's recorder hands each message to a cache that a writer thread empties into the
storage, so the subscription callbacks only copy. In Python a thread would hold the same
interpreter lock as the loop, so here the recording runs in a child process (``python -m
smc_stewart.bag.recording_process``, no ROS): :meth:`RecordingProcess.record` only appends
the message to a batch, and a batch goes to the child through a pipe every
:data:`BATCH_MESSAGES` messages or when :meth:`RecordingProcess.flush_due` finds it older
than half the flush period. The child applies the same log-time and order rules and writes
the same bag as an in-process :class:`Recording` (same files, chunks, metadata).

Errors: opening, adding a topic and closing wait for the child's answer and raise
:class:`~smc_stewart.bag.errors.BagError` as the in-process recording does. A write error in
the child (disk full, directory removed) comes back asynchronously: the next ``record`` or
``flush_due`` raises it. If the parent dies, the child reads the end of its input and closes
the bag (``metadata.yaml`` written), so nothing handed over is lost; it ignores SIGINT and
SIGTERM (a Ctrl-C reaches the whole process group), the parent ends it.

Frames on the pipes: 4-byte little-endian length, then a pickle. Parent to child:
``('open', path, options, deterministic, custom_data)``, ``('topic', name, type_name, qos,
type_hash)``, ``('batch', [(topic, data, receive_ns, publish_ns, sequence), ...])``,
``('close',)``, ``('abort',)``. Child to parent: ``('ok', value)`` and ``('error', text)``
answers, ``('failed', text)`` when a batch could not be written (the recording stopped).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from smc_stewart.bag.errors import BagError
from smc_stewart.bag.recording import Recording
from smc_stewart.bag.schemas import has_leading_stamp
from smc_stewart.bag.writer import WriterOptions

__all__ = ['BATCH_MESSAGES', 'RecordingProcess']

BATCH_MESSAGES = 512  # messages handed to the child at once
PIPE_SIZE_BYTES = 1 << 20  # kernel buffer of the pipe to the child (F_SETPIPE_SZ)
ANSWER_TIMEOUT_S = 30.0  # open / add_topic / close: the child's answer within this
_F_SETPIPE_SZ = 1031
_HEADER = struct.Struct('<I')


def _send(fd: int, frame: tuple) -> None:
    payload = pickle.dumps(frame, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(payload)) + payload)
    while view:
        view = view[os.write(fd, view) :]


def _read_exactly(fd: int, n: int) -> bytes | None:
    parts, left = [], n
    while left:
        part = os.read(fd, left)
        if not part:
            return None
        parts.append(part)
        left -= len(part)
    return b''.join(parts)


def _receive(fd: int) -> tuple | None:
    """The next frame, or None at the end of the stream."""
    header = _read_exactly(fd, _HEADER.size)
    if header is None:
        return None
    payload = _read_exactly(fd, _HEADER.unpack(header)[0])
    return None if payload is None else pickle.loads(payload)


class RecordingProcess:
    """The calls of :class:`~smc_stewart.bag.recording.Recording`, served by a child process
    (module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The bag directory; it must not exist yet (or be empty).
    options : WriterOptions
        Compression, chunking, flush period and splitting.
    deterministic : bool
        Log times from the messages' stamps and a reproducible order (``Recording``).
    custom_data : mapping, optional
        Written into ``metadata.yaml``.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        options: WriterOptions | None = None,
        *,
        deterministic: bool = False,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        self.options = options or WriterOptions()
        self.deterministic = bool(deterministic)
        self._custom_data = dict(custom_data or {})
        self._child: subprocess.Popen | None = None
        self._batch: list[tuple] = []
        self._batch_since = 0.0
        self._stamped: dict[str, bool] = {}
        self._handed = 0
        self._files: list = []
        self._message_count: int | None = None
        self._error: str | None = None
        self._closed = False

    # -- lifecycle -----------------------------------------------------------------------
    def open(self) -> RecordingProcess:
        """Start the child and open the bag there (raises BagError as ``Recording.open``)."""
        self._child = subprocess.Popen(
            [sys.executable, '-m', 'smc_stewart.bag.recording_process'],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            bufsize=0,
            close_fds=True,
        )
        self._to_child = self._child.stdin.fileno()
        self._from_child = self._child.stdout.fileno()
        # (Refused: the default 64 KiB only makes the hand-over wait sooner for a slow disk.)
        with contextlib.suppress(OSError):
            fcntl.fcntl(self._to_child, _F_SETPIPE_SZ, PIPE_SIZE_BYTES)
        try:
            self._call(('open', str(self.path), self.options, self.deterministic,
                        self._custom_data))  # fmt: skip
        except BagError:
            self._closed = True
            self._end_child()
            raise
        return self

    @property
    def files(self) -> list:
        """Files of the bag (known once it is closed)."""
        return list(self._files)

    @property
    def message_count(self) -> int:
        """Messages written (once closed; before, the messages handed to the recording)."""
        return self._handed if self._message_count is None else self._message_count

    def has_topic(self, name: str) -> bool:
        return name in self._stamped

    def needs_receive_time(self, topic: str) -> bool:
        """As ``Recording.needs_receive_time``."""
        return not (self.deterministic and self._stamped.get(topic, False))

    def add_topic(
        self,
        name: str,
        type_name: str,
        qos_profiles: Iterable[Mapping[str, Any]] = (),
        *,
        type_hash: str | None = None,
    ) -> None:
        """As ``Recording.add_topic``; the messages before it are handed over first."""
        stamped = has_leading_stamp(type_name)
        self._hand_over()
        self._call(('topic', name, type_name, [dict(p) for p in qos_profiles], type_hash))
        self._stamped[name] = stamped

    def record(
        self,
        topic: str,
        data: bytes,
        receive_ns: int | None,
        publish_ns: int | None,
        sequence: int = 0,
    ) -> None:
        """As ``Recording.record``: the message joins the batch for the child."""
        if self._error is not None or self._closed:
            self._raise_if_failed()
            raise BagError(f'bag {self.path} is not open')
        if topic not in self._stamped:
            raise BagError(f'topic {topic} was not added to bag {self.path}')
        batch = self._batch
        if not batch:
            self._batch_since = time.monotonic()
        batch.append((topic, data, receive_ns, publish_ns, sequence))
        self._handed += 1
        if len(batch) >= BATCH_MESSAGES:
            self._hand_over()

    def flush_due(self) -> None:
        """Hand the batch over if it waited half the flush period; raise a child's error."""
        self._poll_errors()
        self._raise_if_failed()
        if self._batch and time.monotonic() - self._batch_since >= self.options.flush_period_s / 2:
            self._hand_over()

    def close(self) -> None:
        """Hand over what is left, finish the bag in the child and wait for it (idempotent)."""
        if self._closed or self._child is None:
            return
        try:
            self._hand_over()
            answer = self._call(('close',))
            self._files, self._message_count = answer['files'], answer['message_count']
        finally:
            self._closed = True
            self._end_child()

    def abort(self) -> None:
        """Stop without finishing (after an error); what the child wrote stays recoverable."""
        if self._closed or self._child is None:
            return
        self._closed = True
        self._batch.clear()
        with contextlib.suppress(OSError, ValueError):
            _send(self._to_child, ('abort',))
        self._end_child()

    # -- the pipe ------------------------------------------------------------------------
    def _hand_over(self) -> None:
        if not self._batch:
            return
        batch, self._batch = self._batch, []
        self._poll_errors()
        self._raise_if_failed()
        try:
            _send(self._to_child, ('batch', batch))
        except (OSError, ValueError) as exc:
            self._error = f'the bag writer process is gone ({exc})'
            self._raise_if_failed()

    def _call(self, frame: tuple) -> Any:
        """Send ``frame`` and wait for the child's answer (its value, or BagError)."""
        try:
            _send(self._to_child, frame)
        except (OSError, ValueError) as exc:
            raise BagError(f'the bag writer process is gone ({exc})') from None
        deadline = time.monotonic() + ANSWER_TIMEOUT_S
        while True:
            answer = self._next_answer(max(0.0, deadline - time.monotonic()))
            if answer is None:
                raise BagError(
                    f'the bag writer process for {self.path} did not answer '
                    f'{frame[0]!r} within {ANSWER_TIMEOUT_S:g} s'
                )
            kind, value = answer
            if kind == 'failed':  # an earlier batch could not be written: recording stopped
                self._error = value
                raise BagError(value)
            if kind == 'error':  # this call was refused
                raise BagError(value)
            return value

    def _next_answer(self, timeout_s: float) -> tuple | None:
        ready, _, _ = select.select([self._from_child], [], [], timeout_s)
        if not ready:
            return None
        frame = _receive(self._from_child)
        if frame is None:
            return ('error', f'the bag writer process for {self.path} exited '
                             f'(code {self._child.poll()})')  # fmt: skip
        return frame

    def _poll_errors(self) -> None:
        if self._error is None and self._child is not None and not self._closed:
            answer = self._next_answer(0.0)
            if answer is not None and answer[0] in ('failed', 'error'):
                self._error = answer[1]

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise BagError(self._error)

    def _end_child(self) -> None:
        child = self._child
        with contextlib.suppress(OSError):
            child.stdin.close()
        try:
            child.wait(timeout=ANSWER_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
        child.stdout.close()


def _serve(commands: int, answers: int) -> int:
    """The child: apply the parent's frames to a Recording until ``close``, ``abort`` or the
    end of the input (then the bag is closed)."""
    recording: Recording | None = None
    failed = False
    period_s = 0.25  # flush checks while idle and between batches (half the flush period)
    last_check = time.monotonic()

    def answer(kind: str, value: Any = None) -> None:
        _send(answers, (kind, value))

    def flush_due() -> None:
        nonlocal failed, last_check
        last_check = time.monotonic()
        if recording is not None and not failed:
            try:
                recording.flush_due()
            except BagError as exc:
                failed = True
                recording.abort()
                answer('failed', str(exc))

    while True:
        ready, _, _ = select.select([commands], [], [], period_s)
        if not ready:
            flush_due()
            continue
        frame = _receive(commands)
        if frame is None:  # the parent is gone: keep what it handed over
            if recording is not None and not failed:
                recording.close()
            return 0
        kind = frame[0]
        try:
            if kind == 'batch':
                if not failed:
                    record = recording.record
                    for message in frame[1]:
                        record(*message)
                if time.monotonic() - last_check >= period_s:
                    flush_due()
            elif kind == 'open':
                _, path, options, deterministic, custom_data = frame
                recording = Recording(
                    path, options, deterministic=deterministic, custom_data=custom_data
                ).open()
                period_s = options.flush_period_s / 2.0
                answer('ok')
            elif kind == 'topic':
                _, name, type_name, qos, type_hash = frame
                recording.add_topic(name, type_name, qos, type_hash=type_hash)
                answer('ok')
            elif kind == 'close':
                if recording is not None and not failed:
                    recording.close()
                answer('ok', {
                    'files': recording.files if recording is not None else [],
                    'message_count': recording.message_count if recording is not None else 0,
                })  # fmt: skip
                return 0
            elif kind == 'abort':
                if recording is not None:
                    recording.abort()
                return 0
        except Exception as exc:  # the parent decides; this process only reports
            text = str(exc) if isinstance(exc, BagError) else f'{type(exc).__name__}: {exc}'
            if kind == 'batch':
                failed = True
                recording.abort()
                answer('failed', text)
            else:
                answer('error', text)


def main() -> int:
    # The parent ends this process (close, abort, or the end of the input when it dies), not
    # a Ctrl-C or SIGTERM sent to the whole process group, which would cut the bag short.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return _serve(sys.stdin.fileno(), sys.stdout.fileno())


if __name__ == '__main__':
    sys.exit(main())
