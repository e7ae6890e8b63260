"""What a recorder does with each message, without ROS: log time, order, and the bag writer.

:class:`Recording` is the recorder node's bag (``nodes/recorder.py``): the node hands it
every message with its receive time, publish time and sequence number, and it decides the
log time and the order:

- ``deterministic`` false (rosbag2's rule): log time = receive time, publish time = the
  middleware's send time, written as they come.
- ``deterministic`` true (lockstep runs): a message that starts with a header (or is a
  ``Clock``) is logged at its stamp, any other at its receive time (simulated under
  ``use_sim_time``); publish time = log time. Messages of one log time are held and written
  together, sorted by (topic, sequence, bytes), once the newest log time seen is
  :data:`DETERMINISTIC_HOLD_NS` past them (or when the bag closes), so two runs of the same
  lockstep graph give the same messages, times and order.

:class:`smc_stewart.bag.recording_process.RecordingProcess` runs one in a child process.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from typing import Any

from smc_stewart.bag.schemas import has_leading_stamp, leading_stamp_ns
from smc_stewart.bag.writer import BagWriter, WriterOptions

__all__ = ['DETERMINISTIC_HOLD_NS', 'Recording']

DETERMINISTIC_HOLD_NS = 50_000_000  # log time an instant stays open for late messages [ns]


class Recording:
    """A bag being recorded (module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The bag directory; it must not exist yet (or be empty).
    options : WriterOptions
        Compression, chunking, flush period and splitting.
    deterministic : bool
        Log times from the messages' stamps and a reproducible order (module docstring).
    custom_data : mapping, optional
        Written into ``metadata.yaml``.

    Raises
    ------
    BagError
        From :meth:`open`, :meth:`add_topic`, :meth:`record`, :meth:`flush_due` and
        :meth:`close` when the bag cannot be written.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        options: WriterOptions | None = None,
        *,
        deterministic: bool = False,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        self.deterministic = bool(deterministic)
        self._writer = BagWriter(path, options, custom_data=custom_data)
        self._stamped: dict[str, bool] = {}
        self._held: dict[int, list[tuple[str, int, bytes]]] = {}
        self._newest_ns = 0

    @property
    def path(self):
        return self._writer.path

    @property
    def options(self) -> WriterOptions:
        return self._writer.options

    @property
    def files(self) -> list:
        return self._writer.files

    @property
    def message_count(self) -> int:
        return self._writer.message_count

    def open(self) -> Recording:
        self._writer.open()
        return self

    def has_topic(self, name: str) -> bool:
        return self._writer.has_topic(name)

    def needs_receive_time(self, topic: str) -> bool:
        """Whether :meth:`record` uses the receive time of ``topic``'s messages (so a caller
        for whom the clock is costly reads it only then)."""
        return not (self.deterministic and self._stamped.get(topic, False))

    def add_topic(
        self,
        name: str,
        type_name: str,
        qos_profiles: Iterable[Mapping[str, Any]] = (),
        *,
        type_hash: str | None = None,
    ) -> None:
        """Declare a topic before its first message (``BagWriter.add_topic``)."""
        self._writer.add_topic(name, type_name, qos_profiles, type_hash=type_hash)
        self._stamped[name] = has_leading_stamp(type_name)

    def record(
        self,
        topic: str,
        data: bytes,
        receive_ns: int | None,
        publish_ns: int | None,
        sequence: int = 0,
    ) -> None:
        """One message as received: its CDR bytes, receive time [ns] (None only where
        :meth:`needs_receive_time` is false), publish time [ns] (None: the receive time) and
        publisher sequence number."""
        if not self.deterministic:
            self._writer.write(topic, data, receive_ns, publish_ns or receive_ns, sequence)
            return
        log_ns = leading_stamp_ns(data) if self._stamped[topic] else receive_ns
        self._held.setdefault(log_ns, []).append((topic, sequence, data))
        if log_ns > self._newest_ns:
            self._newest_ns = log_ns
            self._write_held(log_ns - DETERMINISTIC_HOLD_NS)

    def _write_held(self, before_ns: int | None = None) -> None:
        """Write the held instants older than ``before_ns`` (all when None), in time order."""
        for log_ns in sorted(t for t in self._held if before_ns is None or t < before_ns):
            for topic, sequence, data in sorted(self._held.pop(log_ns)):
                self._writer.write(topic, data, log_ns, log_ns, sequence)

    def flush_due(self) -> None:
        """Periodically (the recorder's flush timer): hand the written chunks to the kernel
        if the flush period has passed. Held instants stay held (writing one early would
        make the order depend on when the timer fired): at most the last
        ``DETERMINISTIC_HOLD_NS`` of log time, until newer messages or :meth:`close`."""
        self._writer.maybe_flush()

    def close(self) -> None:
        """Write what is held, finish the bag and write ``metadata.yaml`` (idempotent)."""
        if self._held:
            self._write_held()
        self._writer.close()

    def abort(self) -> None:
        """Stop without finishing (after a write error); the data on disk stays recoverable."""
        self._held.clear()
        self._writer.abort()
