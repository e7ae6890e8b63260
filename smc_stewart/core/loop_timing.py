"""Loop-period and latency statistics over a sliding window (for diagnostics and benchmarks).

A fixed-size ring buffer, so the cost and the memory are constant however long a node runs.
"""

from __future__ import annotations

import numpy as np

__all__ = ['SampleWindow', 'PeriodMonitor']


class SampleWindow:
    """The last ``size`` samples of a quantity, with percentiles on demand."""

    def __init__(self, size: int = 4096) -> None:
        if size < 1:
            raise ValueError(f'window size must be >= 1, got {size}')
        self._buf = np.zeros(size)
        self._count = 0

    def add(self, value: float) -> None:
        self._buf[self._count % self._buf.size] = value
        self._count += 1

    @property
    def count(self) -> int:
        """Samples seen since creation (not only those still in the window)."""
        return self._count

    def values(self) -> np.ndarray:
        return self._buf[: min(self._count, self._buf.size)]

    def percentile(self, q: float) -> float:
        vals = self.values()
        return float(np.percentile(vals, q)) if vals.size else float('nan')

    def mean(self) -> float:
        vals = self.values()
        return float(vals.mean()) if vals.size else float('nan')

    def max(self) -> float:
        vals = self.values()
        return float(vals.max()) if vals.size else float('nan')


class PeriodMonitor:
    """Tick periods of a loop against its nominal period.

    A tick later than 1.5 nominal periods after the previous one counts as
    ``missed = round(gap / period) - 1`` missed ticks.
    """

    def __init__(self, period_s: float, size: int = 4096) -> None:
        if not period_s > 0:
            raise ValueError(f'period_s must be > 0, got {period_s}')
        self.period_s = period_s
        self.periods_s = SampleWindow(size)
        self.missed_ticks = 0
        self._last_s: float | None = None

    def tick(self, now_s: float) -> None:
        if self._last_s is not None:
            gap = now_s - self._last_s
            self.periods_s.add(gap)
            if gap > 1.5 * self.period_s:
                self.missed_ticks += int(round(gap / self.period_s)) - 1
        self._last_s = now_s

    def summary(self) -> dict[str, float]:
        vals = self.periods_s.values()
        jitter = np.abs(vals - self.period_s) if vals.size else vals
        return {
            'period_mean_us': float(vals.mean() * 1e6) if vals.size else float('nan'),
            'period_max_us': float(vals.max() * 1e6) if vals.size else float('nan'),
            'period_jitter_p99_us': float(np.percentile(jitter, 99) * 1e6)
            if vals.size
            else float('nan'),
            'missed_ticks': float(self.missed_ticks),
            'ticks': float(self.periods_s.count + (1 if self._last_s is not None else 0)),
        }
