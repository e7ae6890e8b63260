"""Endurance benchmark: the full graph plus the recorder in real time, memory and timing sampled.

The loop's timing is judged minute by minute from the bridge's counters on ``/diagnostics``:
``minutes_on_time`` lists each minute's on-time ratio (periods whose tick had every command
in time, missed periods counting as late) and its held ratio; ``on_time_every_minute`` is the
worst of them.

Every process's resident set (``VmRSS`` of ``/proc/<pid>/status``) is sampled every
``sample_period_s``. Growth is judged after a warm-up (imports, DDS discovery, the first
bag chunks and the recorder's write buffers all settle in the first minute): the figure per
process is ``(median of the last quarter of samples) / (median of the first quarter after
the warm-up) - 1``, medians so a single sample taken during a garbage collection or a chunk
flush does not decide it. The recorder must stay bounded whatever the run length: its
chunks are written out as they fill, never held, and the index of the file being written
(held until the file is closed) is bounded by ``bag.max_file_size_bytes``. ``rss_mb_series``
keeps every sample, warm-up included, to show the shape (a plateau, or a slope).
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import yaml

FLAT_GROWTH = 0.05  # the limit: < 5 % growth after warm-up


def rss_bytes(pid: int) -> int | None:
    """Resident set size of a process (bytes), None if it has gone."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) * 1024
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def growth(samples: Sequence[float]) -> float:
    """Relative growth from the first to the last quarter of ``samples`` (medians)."""
    if len(samples) < 4:
        raise ValueError(f'need at least 4 samples after the warm-up, got {len(samples)}')
    quarter = len(samples) // 4
    first = statistics.median(samples[:quarter])
    last = statistics.median(samples[-quarter:])
    return last / first - 1.0


def run_soak_benchmark(
    minutes: float,
    rate_hz: float,
    composed: bool,
    params_files: Sequence[str],
    work_dir: Path,
    warmup_s: float = 60.0,
    sample_period_s: float = 10.0,
    record: bool = True,
    startup_timeout_s: float = 120.0,
    progress: Callable[[float, float], None] | None = None,
) -> dict:
    """Run the real-time graph for ``minutes`` (after ``warmup_s``); the figures as a dict."""
    from smc_stewart.benchmarks.rate import GraphMonitor, steal_s, window_counts
    from smc_stewart.launcher import GraphProcesses, graph_specs, recorder_spec

    work_dir.mkdir(parents=True, exist_ok=True)
    override = work_dir / 'bench_soak.yaml'
    override.write_text(yaml.safe_dump({'/**': {'ros__parameters': {'rate_hz': float(rate_hz)}}}))
    files = [*map(str, params_files), str(override)]
    bag_dir = work_dir / 'bag'
    specs = graph_specs(files, composed=composed)
    if record:
        specs.insert(0, recorder_spec(files, bag_dir))
    graph = GraphProcesses(specs, log_dir=work_dir / 'logs')
    samples: dict[str, list[tuple[float, int]]] = {spec.name: [] for spec in specs}
    total_s = warmup_s + 60.0 * minutes
    # At each minute's end: the bridge's report and the host's steal counter (rate.steal_s).
    minute_marks: list[tuple[dict[str, str], float]] = []
    monitor = GraphMonitor('smc_stewart_bench_soak')
    try:
        graph.start()
        t0 = time.monotonic()
        next_sample = t0
        next_minute = t0 + warmup_s
        while (now := time.monotonic()) - t0 < total_s:
            exited = graph.exited()
            if exited:
                raise RuntimeError(
                    f'process(es) exited during the soak: {exited} (logs in {work_dir / "logs"})'
                )
            if now >= next_sample:
                for name, pid in graph.pids().items():
                    rss = rss_bytes(pid)
                    if rss is not None:
                        samples[name].append((now - t0, rss))
                next_sample += sample_period_s
                if progress is not None:
                    progress(now - t0, total_s)
            if now >= next_minute:
                minute_marks.append((monitor.fresh(), steal_s()))
                next_minute += 60.0
            monitor.spin_for(min(0.5, max(0.0, min(next_sample, next_minute) - time.monotonic())))
        minute_marks.append((monitor.fresh(), steal_s()))
    finally:
        monitor.close()
        codes = graph.stop()
    processes = {}
    rss_series = {}
    for name, series in samples.items():
        rss_series[name] = [[round(t, 1), round(rss / 1e6, 3)] for t, rss in series]
        after = [rss for t, rss in series if t >= warmup_s]
        processes[name] = {
            'rss_after_warmup_mb': after[0] / 1e6 if after else None,
            'rss_end_mb': after[-1] / 1e6 if after else None,
            'rss_max_mb': max(after) / 1e6 if after else None,
            'growth': growth(after) if len(after) >= 4 else None,
            'samples': len(after),
        }
    pairs = list(zip(minute_marks[:-1], minute_marks[1:], strict=True))
    windows = [window_counts(start, end) for (start, _), (end, _) in pairs]
    minutes_on_time = [
        {
            'on_time_ratio': w['on_time_ratio'],
            'held_ratio': w['held'] / w['ticks'] if w['ticks'] else 0.0,
            'periods': w['periods'],
            'host_steal_s': steal_end - steal_start,  # CPU the hypervisor took that minute
        }
        for w, ((_, steal_start), (_, steal_end)) in zip(windows, pairs, strict=True)
    ]
    result = {
        'minutes': minutes,
        'minutes_on_time': minutes_on_time,
        'on_time_every_minute': min((w['on_time_ratio'] for w in windows), default=0.0),
        'rate_hz': float(rate_hz),
        'composed': composed,
        'warmup_s': warmup_s,
        'sample_period_s': sample_period_s,
        'processes': processes,
        'flat': all(
            p['growth'] is not None and p['growth'] < FLAT_GROWTH for p in processes.values()
        ),  # fmt: skip
        'exit_codes': codes,
        'rss_mb_series': rss_series,  # [seconds since start, MB] per process, warm-up included
    }
    if record:
        files_on_disk = sorted(bag_dir.glob('*.mcap'))
        result['bag'] = {
            'path': str(bag_dir),
            'bytes': sum(f.stat().st_size for f in files_on_disk),
            'files': len(files_on_disk),
            'messages': _bag_message_count(bag_dir),
        }
    (work_dir / 'soak.json').write_text(json.dumps(result, indent=2) + '\n')
    return result


def _bag_message_count(bag_dir: Path) -> int | None:
    """``message_count`` of the bag's ``metadata.yaml`` (None when the recorder wrote none)."""
    try:
        info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())
        return int(info['rosbag2_bagfile_information']['message_count'])
    except (OSError, KeyError, TypeError, ValueError):
        return None
