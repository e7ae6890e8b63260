"""Loop-period and latency statistics over a sliding window (for diagnostics and benchmarks),
and the overload verdict of a real-time loop.

A fixed-size ring buffer, so the cost and the memory are constant however long a node runs.
"""

from __future__ import annotations

import math
import time

import numpy as np

__all__ = ['OVERLOAD_ON_TIME_RATIO', 'OverloadMonitor', 'PeriodMonitor', 'SampleWindow']

# A real-time loop whose ticks had every command on time less often than this over a whole
# window (one second) cannot hold its rate: the watchdog will trip.
OVERLOAD_ON_TIME_RATIO = 0.99
# Below this share of each period spent on CPU, periods missed outright mean the loop was not
# scheduled, not that it is short of CPU (OverloadMonitor).
STALLED_CPU_SHARE = 0.75
JITTER_LIMIT_S = 0.01  # period jitter percentiles are exact (1 us) up to this


class SampleWindow:
    """The last ``size`` samples of a quantity, with percentiles on demand.

    With ``resolution`` (a unit of the samples, e.g. 1e-6 for times in s) the window also
    keeps a histogram of bins of that width up to ``limit``, updated as samples enter and
    leave, so a percentile costs a pass over the bins (``limit / resolution`` of them), not a
    partition of every sample: a report from a loop's 60 000-sample window then never stalls
    the loop. Such a percentile is the upper edge of the bin it falls in (an overestimate of
    at most ``resolution``); samples beyond ``limit`` count in the last bin.
    """

    def __init__(
        self, size: int = 4096, resolution: float | None = None, limit: float | None = None
    ) -> None:
        if size < 1:
            raise ValueError(f'window size must be >= 1, got {size}')
        self._buf = np.zeros(size)
        self._size = size
        self._count = 0
        self._resolution = resolution
        self._bins = None
        if resolution is not None:
            if not (resolution > 0 and limit is not None and limit > resolution):
                raise ValueError(f'histogram: resolution {resolution} and limit {limit}')
            self._inv_resolution = 1.0 / resolution
            self._bins = np.zeros(int(math.ceil(limit / resolution)) + 1, dtype=np.int64)
            self._last_bin = self._bins.size - 1
            self._slot_bin = np.zeros(size, dtype=np.int64)  # the bin of each stored sample

    def add(self, value: float) -> None:
        slot = self._count % self._size
        self._buf[slot] = value
        bins = self._bins
        if bins is not None:
            index = int(value * self._inv_resolution) if value > 0.0 else 0
            if index > self._last_bin:
                index = self._last_bin
            if self._count >= self._size:
                bins[self._slot_bin[slot]] -= 1  # the sample this one replaces leaves
            bins[index] += 1
            self._slot_bin[slot] = index
        self._count += 1

    @property
    def count(self) -> int:
        """Samples seen since creation (not only those still in the window)."""
        return self._count

    def values(self) -> np.ndarray:
        return self._buf[: min(self._count, self._size)]

    def percentile(self, q: float) -> float:
        n = min(self._count, self._size)
        if not n:
            return float('nan')
        if self._bins is None:
            # numpy's linear interpolation between closest ranks, in plain Python: a few
            # hundred samples sort faster than np.percentile's machinery (and its code, run
            # once a second, is not in the caches).
            ordered = sorted(self._buf[:n].tolist())
            position = (n - 1) * q / 100.0
            low = int(position)
            high = min(low + 1, n - 1)
            return ordered[low] + (ordered[high] - ordered[low]) * (position - low)
        rank = max(1, math.ceil(q / 100.0 * n))  # the rank-th smallest sample's bin
        index = int(np.searchsorted(np.cumsum(self._bins), rank))
        return (index + 1) * self._resolution

    def mean(self) -> float:
        vals = self.values()
        return float(vals.mean()) if vals.size else float('nan')

    def max(self) -> float:
        vals = self.values()
        return float(vals.max()) if vals.size else float('nan')


class PeriodMonitor:
    """Tick periods of a loop against its nominal period.

    Missed ticks: given the loop timer's next call at every tick (``next_call_ns``, a point
    of the timer's grid, which a timer skipping the periods it was late for keeps), the grid
    periods skipped since the previous tick, exactly, so ticks plus missed ticks are the
    periods elapsed; without it, a tick later than 1.5 nominal periods after the previous
    one counts as ``missed = round(gap / period) - 1`` (an estimate: a tick late by half a
    period or more moves it by one).
    """

    def __init__(self, period_s: float, size: int = 4096) -> None:
        if not period_s > 0:
            raise ValueError(f'period_s must be > 0, got {period_s}')
        self.period_s = period_s
        self.periods_s = SampleWindow(size)
        # |period - nominal| in 1 us bins up to 10 ms (the p99 without sorting).
        self.jitter_s = SampleWindow(size, resolution=1e-6, limit=JITTER_LIMIT_S)
        self.missed_ticks = 0
        self._last_s: float | None = None
        self._last_next_call_ns: int | None = None

    def tick(self, now_s: float, next_call_ns: int | None = None) -> None:
        """A tick at ``now_s`` (monotonic s); ``next_call_ns``: the loop timer's next call
        after it (same clock, ns), when the loop runs on a timer (class docstring)."""
        if self._last_s is not None:
            gap = now_s - self._last_s
            self.periods_s.add(gap)
            self.jitter_s.add(abs(gap - self.period_s))
            last_next = self._last_next_call_ns
            if next_call_ns is not None and last_next is not None:
                grid_periods = round((next_call_ns - last_next) * 1e-9 / self.period_s)
                self.missed_ticks += max(grid_periods - 1, 0)
            elif gap > 1.5 * self.period_s:
                self.missed_ticks += int(round(gap / self.period_s)) - 1
        self._last_s = now_s
        self._last_next_call_ns = next_call_ns

    def summary(self) -> dict[str, float]:
        periods = self.periods_s
        return {
            'period_mean_us': periods.mean() * 1e6,
            'period_max_us': periods.max() * 1e6,
            'period_jitter_p99_us': self.jitter_s.percentile(99) * 1e6,
            'missed_ticks': float(self.missed_ticks),
            'ticks': float(periods.count + (1 if self._last_s is not None else 0)),
        }


class OverloadMonitor:
    """Judges, once per window of ticks (one second), whether a real-time loop holds its rate.

    Fed every tick with whether the commands of the previous sample all came in time and how
    many periods were missed (timer late by whole periods). When the on-time share of a window
    (missed periods counting as late) falls below :data:`OVERLOAD_ON_TIME_RATIO`, :meth:`tick`
    returns one ERROR sentence naming the measured ratio and this process's CPU per tick; it
    says so again only after a window that held. The process CPU comes from
    ``time.process_time()`` (every thread of the process).

    The sentence tells two causes apart. Most of the late periods missed outright while the
    process used less than :data:`STALLED_CPU_SHARE` of a period per tick: the loop did not
    run when it was due (another process at a higher priority, or the hypervisor, had the
    CPU), and a lower rate would not help. Otherwise the loop is short of CPU: lower the rate
    or, for one process per node, compose the graph.

    Parameters
    ----------
    rate_hz : float
    window_ticks : int, optional
        Ticks per verdict (default: one second of them).
    composed : bool, optional
        The graph runs in one process (the hint to compose it is then left out).
    """

    def __init__(
        self, rate_hz: float, window_ticks: int | None = None, composed: bool = False
    ) -> None:
        self.rate_hz = float(rate_hz)
        self.window_ticks = int(window_ticks or max(1, round(rate_hz)))
        self.composed = composed
        self._on_time = 0
        self._missed = 0
        self._ticks = 0
        self._cpu_start_s = 0.0
        self._wall_start_s = 0.0
        self._reported = False
        self.overloaded_windows = 0
        self.last_on_time_ratio = float('nan')
        self.last_cpu_per_tick_us = float('nan')

    def tick(self, on_time: bool, missed_periods: int = 0) -> str:
        """Account one tick; the ERROR sentence when a window ends overloaded, else ''."""
        if not self._wall_start_s:  # the first window starts at the first tick fed
            self._cpu_start_s, self._wall_start_s = time.process_time(), time.monotonic()
        self._ticks += 1 + missed_periods
        self._missed += missed_periods
        self._on_time += bool(on_time)
        if self._ticks < self.window_ticks:
            return ''
        cpu_s = time.process_time()
        wall_s = time.monotonic()
        ratio = self._on_time / self._ticks
        late, missed = self._ticks - self._on_time, self._missed
        cpu_per_tick = (cpu_s - self._cpu_start_s) / self._ticks
        cpu_share = (cpu_s - self._cpu_start_s) / max(wall_s - self._wall_start_s, 1e-9)
        self.last_on_time_ratio = ratio
        self.last_cpu_per_tick_us = cpu_per_tick * 1e6
        self._on_time = self._ticks = self._missed = 0
        self._cpu_start_s, self._wall_start_s = cpu_s, wall_s
        if ratio >= OVERLOAD_ON_TIME_RATIO:
            self._reported = False
            return ''
        self.overloaded_windows += 1
        if self._reported:
            return ''
        self._reported = True
        head = (
            f'the loop cannot hold {self.rate_hz:g} Hz here: only {ratio:.3f} of the last '
            f'{self.window_ticks} ticks had every command on time (needed: '
            f'{OVERLOAD_ON_TIME_RATIO:g}); this process used {cpu_per_tick * 1e6:.0f} us of CPU '
            f'per {1e6 / self.rate_hz:.0f} us period ({cpu_share:.2f} of a core). '
        )
        if 2 * missed >= late and cpu_per_tick * self.rate_hz < STALLED_CPU_SHARE:
            return head + (
                f'{missed} of the {late} late periods were missed outright: the loop was not '
                'running when it was due (another process at a higher priority, or the '
                'hypervisor, had the CPU); check that the graph runs at real-time priority '
                '(SMC_STEWART_REALTIME_PRIORITY) and what else this machine runs'
            )
        hint = ''
        if not self.composed:
            hint = ' or compose the graph in one process (`smc-stewart launch`)'
        return head + (
            'Lower rate_hz (`smc-stewart bench rate --sweep` finds the rate that holds; '
            f'`smc-stewart design --rate HZ --synthesize` gives its gains){hint}'
        )

    def summary(self) -> dict[str, float]:
        """For ``/diagnostics``: the last window's on-time ratio and CPU per tick."""
        return {
            'window_on_time_ratio': self.last_on_time_ratio,
            'cpu_per_tick_us': self.last_cpu_per_tick_us,
            'overloaded_windows': float(self.overloaded_windows),
        }
