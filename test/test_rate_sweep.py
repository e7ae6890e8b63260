"""``bench rate --sweep``: the search for the highest rate that holds, on a simulated machine
(each run's verdict from a model of the machine instead of a real graph; the real runs are in
test_bench.py)."""

from __future__ import annotations

import pytest

from smc_stewart.benchmarks import rate as bench_rate


def _machine(monkeypatch, tmp_path, limit_hz: float, stalls: dict[float, int] | None = None):
    """The graph holds every rate up to ``limit_hz``; the first ``stalls[rate]`` runs of a
    rate happen while the host takes 10 % of the CPU, and fail. The rates run, in order."""
    stalls = dict(stalls or {})
    runs: list[float] = []

    def fake_run(rate_hz, duration_s, composed, params_files, work_dir, **_):
        runs.append(rate_hz)
        stalled = stalls.get(rate_hz, 0) > 0
        if stalled:
            stalls[rate_hz] -= 1
        ok = rate_hz <= limit_hz and not stalled
        result = {
            'rate_hz': rate_hz,
            'duration_s': duration_s,
            'cores': 2,
            'on_time_ratio': 1.0 if ok else 0.95,
            'held_ratio': 0.0,
            'host_steal_s': 0.1 * 2 * duration_s if stalled else 0.0,
        }
        result['rate_holds'] = bench_rate.holds(result)
        return result

    monkeypatch.setattr(bench_rate, 'run_rate_benchmark', fake_run)
    monkeypatch.setattr(bench_rate, 'write_synthesized', lambda path, *a: path)
    return runs


def test_the_sweep_climbs_the_ladder_then_bisects(monkeypatch, tmp_path):
    runs = _machine(monkeypatch, tmp_path, limit_hz=530.0)
    result = bench_rate.run_rate_sweep(False, [], tmp_path, duration_s=15.0)
    assert runs == [100, 200, 300, 400, 500, 750, 1000, 620, 560, 530]
    assert result['highest_rate_hz'] == 530.0
    assert not any(row['host_stalled'] for row in result['rows'])


def test_a_window_the_host_stalled_is_run_again(monkeypatch, tmp_path):
    runs = _machine(monkeypatch, tmp_path, limit_hz=530.0, stalls={200.0: 1, 300.0: 2})
    result = bench_rate.run_rate_sweep(False, [], tmp_path, duration_s=15.0)
    assert runs[:6] == [100, 200, 200, 300, 300, 300]  # retried until a clean window
    assert result['highest_rate_hz'] == 530.0
    stalled = [row['rate_hz'] for row in result['rows'] if row['host_stalled']]
    assert stalled == [200, 300, 300]


def test_a_rate_the_host_stalls_every_time_fails_after_the_retries(monkeypatch, tmp_path):
    runs = _machine(monkeypatch, tmp_path, limit_hz=530.0, stalls={200.0: 99, 300.0: 99})
    result = bench_rate.run_rate_sweep(False, [], tmp_path, duration_s=15.0)
    assert runs.count(200) == runs.count(300) == 1 + bench_rate.STALLED_RETRIES
    # 200 Hz failed as measured: the bisection then stays below it (150, 180, 190 hold).
    assert result['highest_rate_hz'] == 190.0
    assert runs[-3:] == [150, 180, 190]


@pytest.mark.parametrize(
    ('steal_s', 'stalled'), [(0.0, False), (0.29, False), (0.31, True), (4.5, True)]
)
def test_a_stalled_window_is_one_where_the_host_took_over_1_percent(steal_s, stalled):
    result = {'duration_s': 15.0, 'cores': 2, 'host_steal_s': steal_s}
    assert bench_rate.host_stalled(result) is stalled
