"""The bag writer's memory: ours stays the same however long the bag, and with splitting the
whole writer's (the mcap library's index of the open file included) does too.

Measured with tracemalloc after N and after 4N messages; only growth from N to 4N counts, so
the figures are of the writer, not of what it allocates once. The bounds are our contract
(config/bag.yaml: splitting bounds a long recording's memory), not figures of the mcap
library: a library that keeps less passes them all the same.
"""

from __future__ import annotations

import fnmatch
import tracemalloc
from pathlib import Path

from smc_stewart.bag.writer import BagWriter, WriterOptions

N = 10_000  # messages; the bag then grows to 4 N
PAYLOAD = bytes(range(120))  # a JointState-sized message
TOPICS = [f'/limb_{i}/command' for i in range(1, 7)]
SMALL_CHUNKS = {'compression': 'none', 'chunk_size_bytes': 8192}
SPLIT_BYTES = 500_000  # ~3000 messages a file here
OURS = '*/smc_stewart/bag/*'  # allocations made by our bag code (innermost frame)


def _memory_at_n_and_4n(path: Path, options: WriterOptions) -> dict[str, list[int]]:
    """Traced bytes (all, and those allocated in smc_stewart/bag/) after N and 4N messages,
    and the files written."""
    marks: dict[str, list[int]] = {'all': [], 'ours': []}
    with BagWriter(path, options, clock=lambda: 0.0) as bag:
        for topic in TOPICS:
            bag.add_topic(topic, 'sensor_msgs/msg/JointState', [])
        tracemalloc.start()
        try:
            for k in range(4 * N):
                bag.write(TOPICS[k % len(TOPICS)], PAYLOAD, 1_000_000 * (k + 1))
                if k + 1 in (N, 4 * N):
                    snapshot = tracemalloc.take_snapshot()
                    marks['all'].append(sum(t.size for t in snapshot.traces))
                    marks['ours'].append(
                        sum(
                            t.size
                            for t in snapshot.traces
                            if fnmatch.fnmatch(t.traceback[0].filename, OURS)
                        )
                    )
        finally:
            tracemalloc.stop()
        marks['files'] = [len(bag.files)]
    return marks


def test_the_writers_own_memory_does_not_grow_with_the_bag(tmp_path):
    # One file, never split: per message our code keeps nothing (counts and times are
    # replaced, not accumulated); what the mcap library holds for the file is its own.
    marks = _memory_at_n_and_4n(tmp_path / 'one', WriterOptions(**SMALL_CHUNKS))
    assert marks['files'] == [1]
    at_n, at_4n = marks['ours']
    assert at_4n - at_n < 4096, marks  # 3 N = 30 000 more messages: not a byte each


def test_splitting_bounds_the_whole_writers_memory(tmp_path):
    # Split every 0.5 MB: each new file starts empty, and what is kept across files (one
    # FileInfo each, for metadata.yaml) is per file, not per message. From N to 4N the
    # memory of everything the writer holds, the library's index of the open file included,
    # grows by less than a fifth of one file's size; keeping each finished file's index, or
    # several bytes a message, would be more.
    marks = _memory_at_n_and_4n(
        tmp_path / 'split', WriterOptions(**SMALL_CHUNKS, max_file_size_bytes=SPLIT_BYTES)
    )
    assert marks['files'][0] >= 10, marks  # 4 N messages of ~150 bytes: ~12 files
    at_n, at_4n = marks['all']
    assert at_4n - at_n < SPLIT_BYTES // 5, marks
