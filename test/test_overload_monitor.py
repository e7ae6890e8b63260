"""OverloadMonitor: one clear ERROR when a real-time loop cannot hold its rate, naming the
measured on-time ratio and the CPU per tick, and telling a loop short of CPU from one that was
not scheduled."""

from __future__ import annotations

import time

import pytest

from smc_stewart.core import loop_timing
from smc_stewart.core.loop_timing import OVERLOAD_ON_TIME_RATIO, OverloadMonitor


class _FakeClocks:
    """process_time / monotonic advanced by the test: CPU per tick as the test says."""

    def __init__(self, monkeypatch, cpu_per_tick_s: float, period_s: float) -> None:
        self.cpu_s = 0.0
        self.wall_s = 100.0
        self.cpu_per_tick_s = cpu_per_tick_s
        self.period_s = period_s
        monkeypatch.setattr(time, 'process_time', lambda: self.cpu_s)
        monkeypatch.setattr(time, 'monotonic', lambda: self.wall_s)

    def advance(self, periods: int = 1) -> None:
        self.cpu_s += self.cpu_per_tick_s
        self.wall_s += self.period_s * periods


def _window(monitor, clocks, late_every: int = 0, missed_every: int = 0, missed: int = 0):
    """Feed one window of periods (a tick with missed periods counts 1 + missed); the
    sentences the monitor returned."""
    said, periods, i = [], 0, 0
    while periods < monitor.window_ticks:
        i += 1
        skip = missed if missed_every and i % missed_every == 0 else 0
        on_time = not (late_every and i % late_every == 0)
        clocks.advance(1 + skip)
        periods += 1 + skip
        text = monitor.tick(on_time, skip)
        if text:
            said.append(text)
    return said


def test_a_loop_that_holds_says_nothing(monkeypatch):
    clocks = _FakeClocks(monkeypatch, 300e-6, 1e-3)
    monitor = OverloadMonitor(1000.0)
    assert _window(monitor, clocks, late_every=500) == []
    assert monitor.last_on_time_ratio == pytest.approx(0.998)
    assert monitor.overloaded_windows == 0


def test_a_loop_short_of_cpu_is_told_to_lower_the_rate_or_compose(monkeypatch):
    clocks = _FakeClocks(monkeypatch, 950e-6, 1e-3)
    monitor = OverloadMonitor(1000.0)
    [text] = _window(monitor, clocks, late_every=20)  # 5 % late
    assert 'cannot hold 1000 Hz' in text and '0.950 of the last 1000 ticks' in text
    assert 'us of CPU per 1000 us period (0.95 of a core)' in text
    assert 'design --rate HZ --synthesize' in text and 'compose the graph' in text
    assert monitor.overloaded_windows == 1


def test_composed_the_hint_to_compose_is_left_out(monkeypatch):
    clocks = _FakeClocks(monkeypatch, 950e-6, 1e-3)
    [text] = _window(OverloadMonitor(1000.0, composed=True), clocks, late_every=20)
    assert 'Lower rate_hz' in text and 'compose the graph' not in text


def test_periods_missed_at_low_cpu_are_a_loop_that_was_not_scheduled(monkeypatch):
    clocks = _FakeClocks(monkeypatch, 300e-6, 1e-3)
    monitor = OverloadMonitor(1000.0, composed=True)
    [text] = _window(monitor, clocks, missed_every=50, missed=2)  # 2 of every 52 missed
    assert 'late periods were missed outright' in text
    assert 'SMC_STEWART_REALTIME_PRIORITY' in text and 'Lower rate_hz' not in text


def test_it_says_so_once_until_a_window_holds_again(monkeypatch):
    clocks = _FakeClocks(monkeypatch, 950e-6, 1e-3)
    monitor = OverloadMonitor(1000.0)
    assert len(_window(monitor, clocks, late_every=10)) == 1
    assert _window(monitor, clocks, late_every=10) == []  # still overloaded: said already
    assert _window(monitor, clocks) == []  # held
    assert len(_window(monitor, clocks, late_every=10)) == 1
    assert monitor.overloaded_windows == 3


def test_the_threshold_is_the_documented_one():
    assert OVERLOAD_ON_TIME_RATIO == 0.99
    assert 0.0 < loop_timing.STALLED_CPU_SHARE < 1.0
