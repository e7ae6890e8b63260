"""Messages a recording lost, from the publishers' sequence numbers stored with every message.

The recorder stores each message's publication sequence number (the middleware's, counted per
publisher) in the MCAP ``sequence`` field, so a gap between consecutive numbers of one topic
is a message that was published but not recorded. Topics whose messages carry no sequence
number (0: a deterministic lockstep bag, or another recorder) are left out.
"""

from __future__ import annotations

import os
from typing import Any

from smc_stewart.bag.reader import BagReader

__all__ = ['sequence_losses']


def sequence_losses(path: str | os.PathLike) -> dict[str, Any]:
    """Per topic ``{messages, expected, dropped}`` and the totals, from sequence gaps.

    ``expected`` is ``last - first + 1`` of the topic's sequence numbers, so a message lost
    before the first recorded one or after the last is not seen (the recording's span is
    what is judged). The bag does not say which publisher sent a message, so a topic with
    several (``/diagnostics``, ``/rosout``: sequence numbers repeat) cannot be judged: it is
    listed under ``several_publishers`` and left out of the totals. Every per-tick topic of
    the graph has one publisher.
    """
    sequences: dict[str, list[int]] = {}
    for message in BagReader(path).messages():
        sequences.setdefault(message.topic, []).append(message.sequence)
    topics = {}
    several = []
    for topic, seq in sorted(sequences.items()):
        if min(seq) <= 0:
            continue
        if len(set(seq)) < len(seq):
            several.append(topic)
            continue
        expected = max(seq) - min(seq) + 1
        topics[topic] = {'messages': len(seq), 'expected': expected, 'dropped': expected - len(seq)}
    return {
        'topics': topics,
        'several_publishers': several,
        'messages': sum(t['messages'] for t in topics.values()),
        'expected': sum(t['expected'] for t in topics.values()),
        'dropped': sum(t['dropped'] for t in topics.values()),
    }
