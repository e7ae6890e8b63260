"""The bag writer's memory: what it keeps per file is dropped when it starts the next file."""

from __future__ import annotations

import tracemalloc

from smc_stewart.bag.writer import BagWriter, WriterOptions

MESSAGES = 60_000
PAYLOAD = bytes(range(120))  # a JointState-sized message
TOPICS = [f'/limb_{i}/command' for i in range(1, 7)]


def _retained_bytes(path, options: WriterOptions) -> tuple[list[int], int]:
    """Traced memory after every tenth of the messages, and the number of files written."""
    marks = []
    with BagWriter(path, options, clock=lambda: 0.0) as bag:
        for topic in TOPICS:
            bag.add_topic(topic, 'sensor_msgs/msg/JointState', [])
        tracemalloc.start()
        try:
            for k in range(MESSAGES):
                bag.write(TOPICS[k % len(TOPICS)], PAYLOAD, 1_000_000 * (k + 1))
                if (k + 1) % (MESSAGES // 10) == 0:
                    marks.append(tracemalloc.get_traced_memory()[0])
        finally:
            tracemalloc.stop()
        files = len(bag._files)
    return marks, files


def test_an_unsplit_file_keeps_its_index_and_splitting_drops_it(tmp_path):
    small_chunks = {'compression': 'none', 'chunk_size_bytes': 8192}
    # One file: the MCAP summary (one chunk index per chunk, with an offset per channel) is
    # held until the file is closed, so memory grows with the file.
    unsplit, files = _retained_bytes(tmp_path / 'one', WriterOptions(**small_chunks))
    assert files == 1
    unsplit_growth = unsplit[-1] - unsplit[0]
    assert unsplit_growth > 500_000  # ~10 bytes a message here
    # Split every ~0.5 MB: each new file starts with an empty index; what is kept across
    # files (the list of finished files for metadata.yaml) is a few hundred bytes each.
    split, files = _retained_bytes(
        tmp_path / 'split', WriterOptions(**small_chunks, max_file_size_bytes=500_000)
    )
    assert files >= 10
    assert max(split) - split[0] < 0.1 * unsplit_growth
