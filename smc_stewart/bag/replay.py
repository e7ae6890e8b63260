"""Replay timing, free of ROS: when each recorded message is due (used by the player node).

A message logged at ``t_log`` [ns] is due ``(t_log - t_first) / rate`` seconds after
playback starts, where ``t_first`` is the bag start plus the start offset. Looping replays
the same window again, each pass starting when the previous one's last message was due.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from smc_stewart.bag.reader import BagMessage, BagReader
from smc_stewart.core.params import ConfigError, require_float, require_int
from smc_stewart.interfaces import NS_PER_S

__all__ = ['PlaybackOptions', 'playback_schedule']


@dataclass(frozen=True)
class PlaybackOptions:
    """How a bag is replayed.

    Attributes
    ----------
    rate : float
        Time scale (2.0 replays twice as fast).
    loop : bool
        Start again at the end, until stopped.
    topics : tuple of str
        Only these topics (empty: all).
    start_offset_s : float
        Skip the first seconds of the bag [s].
    clock : bool
        Publish ``/clock`` with the bag's log time (for ``use_sim_time`` consumers).
    clock_rate_hz : float
        At most this many ``/clock`` messages per second of bag time [Hz].
    depth : int
        History depth of the replay publishers.
    delay_s : float
        Wait after creating the publishers, before the first message [s].
    wait_for_subscribers : bool
        Before the delay, wait until every replay publisher is matched by a subscriber.
    wait_timeout_s : float
        Give up waiting for subscribers after this long [s] (then play anyway).
    """

    rate: float = 1.0
    loop: bool = False
    topics: tuple[str, ...] = field(default_factory=tuple)
    start_offset_s: float = 0.0
    clock: bool = False
    clock_rate_hz: float = 1000.0
    depth: int = 100
    delay_s: float = 0.5
    wait_for_subscribers: bool = False
    wait_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        if not (self.rate > 0.0) or self.rate == float('inf'):
            raise ConfigError(f"parameter 'rate' = {self.rate!r}: must be > 0 and finite")
        if self.start_offset_s < 0.0:
            raise ConfigError(f"parameter 'start_offset_s' = {self.start_offset_s!r}: must be >= 0")
        if not (self.clock_rate_hz > 0.0):
            raise ConfigError(
                f"parameter 'bag.clock_rate_hz' = {self.clock_rate_hz!r}: must be > 0"
            )
        if self.depth < 1:
            raise ConfigError(f"parameter 'bag.playback_depth' = {self.depth!r}: must be >= 1")
        if self.delay_s < 0.0:
            raise ConfigError(f"parameter 'bag.playback_delay_s' = {self.delay_s!r}: must be >= 0")

    @classmethod
    def from_params(cls, params: Mapping[str, Any], **kwargs: Any) -> PlaybackOptions:
        """``bag.clock_rate_hz``, ``bag.playback_depth``, ``bag.playback_delay_s`` from params;
        ``bag.playback_wait_timeout_s``; ``rate``, ``loop``, ``topics``, ``start_offset_s``,
        ``clock``, ``wait_for_subscribers`` from ``kwargs``."""
        return cls(
            clock_rate_hz=require_float(
                params, 'bag.clock_rate_hz', min_value=0.0, min_inclusive=False
            ),
            depth=require_int(params, 'bag.playback_depth', min_value=1),
            delay_s=require_float(params, 'bag.playback_delay_s', min_value=0.0),
            wait_timeout_s=require_float(params, 'bag.playback_wait_timeout_s', min_value=0.0),
            **kwargs,
        )


def playback_schedule(
    reader: BagReader, options: PlaybackOptions, passes: int | None = None
) -> Iterator[tuple[float, BagMessage]]:
    """``(due_s, message)`` in order; ``due_s`` is seconds after playback start.

    Parameters
    ----------
    reader : BagReader
        The bag.
    options : PlaybackOptions
        Rate, loop, topics and start offset.
    passes : int, optional
        Number of passes when looping (default: endless if ``options.loop``, else one).
    """
    topics: Iterable[str] | None = options.topics or None
    first_ns = reader.start_ns + int(round(options.start_offset_s * NS_PER_S))
    span_s = max(0.0, (reader.end_ns - first_ns) / NS_PER_S / options.rate)
    n_passes = passes if passes is not None else (None if options.loop else 1)
    k = 0
    while n_passes is None or k < n_passes:
        base_s = k * span_s
        any_message = False
        for message in reader.messages(topics=topics, start_ns=first_ns):
            any_message = True
            yield base_s + (message.log_time_ns - first_ns) / NS_PER_S / options.rate, message
        if not any_message:
            return
        k += 1
