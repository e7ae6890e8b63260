"""The benchmark verbs: the tracking table's rows, and the real-time rate run over DDS."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from smc_stewart.benchmarks import rate
from smc_stewart.benchmarks.tracking import LIMB_CONTROLLERS, piezo_rows, platform_rows
from smc_stewart.core.params import load_params


@pytest.fixture(scope='module')
def params():
    return load_params(['system', 'platform', 'limb'])


def test_piezo_rows_resolve_nanometre_steps(params):
    rows = {r.scenario: r for r in piezo_rows(params)}
    assert set(rows) == {'piezo_sine_1hz', 'piezo_step_5nm', 'piezo_step_1nm'}
    # A 1 nm step with a 1 nm sensor: the settled error stays below the step itself.
    assert rows['piezo_step_1nm'].rms_error_m < 1e-9
    assert rows['piezo_step_5nm'].rms_error_m < 1e-9
    assert rows['piezo_sine_1hz'].rms_error_m < 30e-9


@pytest.mark.slow
def test_platform_rows_cover_every_controller_and_dual_stage_wins(params):
    rows = platform_rows(params)
    assert {(r.scenario, r.controller) for r in rows} == {
        (s, c)
        for s in ('platform_px_0.2mm', 'platform_px_0.1mm', 'platform_px_50um')
        for c in LIMB_CONTROLLERS
    }
    by = {(r.scenario, r.controller): r for r in rows}
    for scenario in ('platform_px_0.2mm', 'platform_px_0.1mm', 'platform_px_50um'):
        pid_single = by[scenario, 'pid_single'].rms_error_m
        dual = by[scenario, 'smc_dob_dual'].rms_error_m
        assert dual < pid_single
        # issue 7: SMC + observer at least 3x better than PID where friction dominates
        assert 3 * by[scenario, 'smc_dob_single'].rms_error_m < pid_single
        # every platform row within 2.5 nm and at least 20x better than the single stage (the
        # defaults since 2026-12-18: macro observer K 400, feed-forward tracker 10 Hz)
        assert dual <= 2.5e-9 and 20 * dual <= by[scenario, 'smc_dob_single'].rms_error_m
    # issue 7: the platform's 50 um move within 10 nm RMS with the dual stage, and at least 20x
    # better than with the single stage (asserted above for every row)
    assert by['platform_px_50um', 'smc_dob_dual'].rms_error_m <= 10e-9
    assert all(math.isfinite(r.rms_error_m) and r.max_error_m >= r.rms_error_m for r in rows)


@pytest.mark.slow
def test_the_fast_moves_preset_trades_the_platform_rows_for_fast_limb_moves(params):
    """config/presets/fast_moves.yaml (the defaults before 2026-12-18: macro observer K 800,
    tracker 15 Hz) rejects a fast move's friction sooner and passes more sensor noise: the
    1.5 mm limb sigmoid about halves (11.3 -> 5.4 nm), the 50 um platform row loses its 20x
    (1.76 -> 2.41 nm). fine_positioning.yaml, kept for the command lines naming it, is the
    defaults."""
    from smc_stewart.benchmarks.tracking import limb_sigmoid, platform_move, platform_row
    from smc_stewart.core.params import config_dir

    presets = config_dir() / 'presets'
    base = ['system', 'platform', 'limb']
    fast = load_params(base, [presets / 'fast_moves.yaml'])
    fine = load_params(base, [presets / 'fine_positioning.yaml'])
    assert fine == params
    assert fast != params

    def limb_1p5mm(p):  # the limb_sigmoid_1.5mm row, dual stage
        return float(limb_sigmoid(p, 1.5e-3, 'smc_dob_dual').rms_error_m[0])

    def platform_50um(p):
        move = platform_move(p, 50e-6)
        return platform_row(p, 'platform_px_50um', move, 'smc_dob_dual').rms_error_m

    assert limb_1p5mm(fast) < 0.6 * limb_1p5mm(params)
    assert platform_50um(fast) > 1.25 * platform_50um(params)


@pytest.mark.ros
@pytest.mark.slow
def test_bench_rate_refuses_a_rate_the_gains_are_not_designed_for(ros_processes, tmp_path):
    proc = ros_processes.python(
        '-m', 'smc_stewart.cli', 'bench', 'rate', '--rate', '200', '--duration', '1',
        '--work-dir', str(tmp_path), name='bench_rate',
    )  # fmt: skip
    # Refused in bench's own process, as the controllers would refuse them, before any start.
    assert proc.wait(300) == 2, proc.describe()
    assert 'bench rate: limb_controller_1: configured gains are unstable at rate_hz = 200' in (
        proc.stderr()
    )
    assert 'smc-stewart design --rate 200 --synthesize' in proc.stderr()  # how to get gains
    assert not (tmp_path / 'logs').exists()  # no process of the graph was started


CONTRACT_KEYS = ('rate_hz', 'ticks', 'on_time_ratio', 'period_jitter_p99_us',
                 'command_latency_p50_us', 'command_latency_p99_us')  # fmt: skip
COUNT_KEYS = ('ticks', 'expected_ticks', 'missed_ticks', 'on_time_ticks', 'late_ticks',
              'held_ticks', 'holds', 're_enables_before_window', 'cores')  # fmt: skip
FIGURE_KEYS = ('rate_hz', 'duration_s', 'window_s', 'on_time_ratio', 'held_ratio',
               'period_jitter_p99_us', 'command_latency_p50_us', 'command_latency_p99_us',
               'host_steal_s')  # fmt: skip
SEPARATE_PROCESSES = {'bridge', 'trajectory'} | {f'limb_controller_{i}' for i in range(1, 7)}


def _check_rate_result(
    result: dict, processes: set[str], rate_hz: float = 1000.0, duration_s: float = 1.0
) -> None:
    """What bench rate reports adds up, on a machine of any speed: the figures are counts of
    the bridge's periods (each a tick on time, a tick late or a missed one) and ratios of
    those counts, never a judgement of the speed."""
    for key in CONTRACT_KEYS + COUNT_KEYS + FIGURE_KEYS:
        assert key in result, key
    for key in COUNT_KEYS:
        assert isinstance(result[key], int), key
    for key in FIGURE_KEYS:
        assert isinstance(result[key], float), key
    assert result['rate_hz'] == rate_hz
    # The window: the monitor spins for the duration asked, then takes the bridge's next
    # report; window_s is the time between the two reports by the bridge's clock.
    assert result['duration_s'] >= duration_s
    assert result['window_s'] > 0.0
    assert result['expected_ticks'] == round(result['window_s'] * rate_hz)
    ticks, missed = result['ticks'], result['missed_ticks']
    assert ticks > 0 and missed >= 0
    assert result['on_time_ticks'] + result['late_ticks'] == ticks  # every tick judged
    # Every period of the window is a tick or a missed one (counted on the timer's grid),
    # however many the machine missed: their sum is the window at the rate, within a period
    # at each end of it, and what a stall of the host between a report's stamp and its
    # counters adds (a few ms were seen; the gap-based count was off by 1.5 %).
    periods = ticks + missed
    tolerance = max(2, round(0.0025 * result['expected_ticks']))
    assert abs(periods - result['expected_ticks']) <= tolerance, (periods, result)
    assert result['on_time_ratio'] == result['on_time_ticks'] / periods  # missed: not on time
    assert 0 <= result['held_ticks'] <= ticks
    assert result['held_ratio'] == result['held_ticks'] / ticks
    assert result['rate_holds'] is rate.holds(result)
    # Units: microsecond percentiles of the window's samples, p50 never above p99.
    assert result['period_jitter_p99_us'] >= 0.0
    assert 0.0 < result['command_latency_p50_us'] <= result['command_latency_p99_us']
    assert set(result['cpu_share']) == processes
    assert all(share >= 0.0 for share in result['cpu_share'].values())
    assert 0.0 <= result['host_steal_s'] < result['cores'] * result['duration_s']


@pytest.mark.ros
@pytest.mark.slow
def test_bench_rate_reports_the_contract_keys_and_what_the_recorder_kept(ros_processes, tmp_path):
    """The default graph (composed) with a recorder in its own process: the bag holds the
    per-tick topics, and its sequence numbers say how many were lost (counted, not asserted
    zero: that is a wall-clock figure of the machine)."""
    proc = ros_processes.python(
        '-m', 'smc_stewart.cli', 'bench', 'rate', '--rate', '1000', '--duration', '3',
        '--record', '--work-dir', str(tmp_path), name='bench_rate',
    )  # fmt: skip
    assert proc.wait(300) == 0, proc.describe()
    result = json.loads(proc.stdout())
    _check_rate_result(result, {'graph', 'recorder'}, duration_s=3.0)
    assert result['composed'] is True and result['intra_process'] is True
    recorder = result['recorder']
    topics = recorder['topics']
    for topic in ('/limbs/state', '/limbs/reference', '/platform/pose', '/limb_1/command'):
        counts = topics[topic]
        assert counts['messages'] > 0, topic
        # A lost message is a gap in the publisher's sequence numbers, counted once.
        assert counts['expected'] == counts['messages'] + counts['dropped'], topic
    # The recording spans the window: one /limbs/state per tick was published within it.
    assert topics['/limbs/state']['expected'] >= result['ticks']
    for key in ('messages', 'expected', 'dropped'):
        assert recorder[key] == sum(counts[key] for counts in topics.values()), key


@pytest.mark.ros
@pytest.mark.slow
def test_bench_rate_runs_separate_processes_too(ros_processes, tmp_path):
    """One process per node with its preset, at the preset's rate (no --rate given)."""
    preset = Path(__file__).parents[1] / 'config' / 'presets' / 'separate_processes.yaml'
    proc = ros_processes.python(
        '-m', 'smc_stewart.cli', 'bench', 'rate', '--params', str(preset), '--duration', '2',
        '--separate', '--work-dir', str(tmp_path), name='bench_rate',
    )  # fmt: skip
    assert proc.wait(300) == 0, proc.describe()
    result = json.loads(proc.stdout())
    _check_rate_result(result, SEPARATE_PROCESSES, rate_hz=500.0, duration_s=2.0)
    assert result['composed'] is False and result['intra_process'] is False


def test_soak_growth_is_judged_on_medians_of_the_first_and_last_quarters():
    import os

    from smc_stewart.benchmarks.soak import growth, rss_bytes

    assert growth([100, 100, 100, 100, 104, 104, 104, 104]) == pytest.approx(0.04)
    # one sample taken during a flush does not decide it
    assert growth([100, 100, 100, 300, 100, 100, 100, 100]) == pytest.approx(0.0)
    with pytest.raises(ValueError, match='at least 4'):
        growth([1, 2, 3])
    assert rss_bytes(os.getpid()) > 10_000_000  # this interpreter with numpy loaded
    assert rss_bytes(2**22 + 12345) is None  # no such process


@pytest.mark.ros
@pytest.mark.slow
def test_bench_soak_samples_every_process_and_the_recorder(ros_processes, tmp_path):
    proc = ros_processes.python(
        '-m', 'smc_stewart.cli', 'bench', 'soak', '--minutes', '0.25', '--warmup', '5',
        '--sample-period', '1', '--work-dir', str(tmp_path), name='bench_soak',
    )  # fmt: skip
    assert proc.wait(300) == 0, proc.describe()
    result = json.loads(proc.stdout())
    assert result == json.loads((tmp_path / 'soak.json').read_text())
    assert set(result['processes']) == {'graph', 'recorder'}  # the default: composed
    # The loop's timing, judged per minute (here one window of 15 s after the warm-up).
    assert len(result['minutes_on_time']) == 1
    window = result['minutes_on_time'][0]
    assert 10_000 < window['periods'] < 20_000  # ~15 s at 1 kHz
    assert 0.0 <= window['on_time_ratio'] <= 1.0
    assert 0.0 <= window['host_steal_s'] < 2 * 15.0  # at most every core's whole window
    assert result['on_time_every_minute'] == window['on_time_ratio']
    for name, figures in result['processes'].items():
        assert figures['samples'] >= 10, name
        assert 20 < figures['rss_after_warmup_mb'] < 2000, name
        assert math.isfinite(figures['growth']), name
        series = result['rss_mb_series'][name]
        assert len(series) >= figures['samples'] and series[0][0] < 5.0 <= series[-1][0], name
        after = [mb for t, mb in series if t >= 5.0]
        assert after[0] == pytest.approx(figures['rss_after_warmup_mb'], abs=1e-3), name
    assert isinstance(result['flat'], bool)
    assert result['bag']['messages'] > 1000 and result['bag']['bytes'] > 0
    failed = {name: code for name, code in result['exit_codes'].items() if code != 0}
    assert not failed, {
        name: (code, (tmp_path / 'logs' / f'{name}.log').read_text(errors='replace')[-3000:])
        for name, code in failed.items()
    }


def test_bench_soak_refuses_a_non_positive_duration(capsys):
    from smc_stewart.cli import main

    assert main(['bench', 'soak', '--minutes', '0']) == 2
    assert '--minutes must be positive' in capsys.readouterr().err


def test_tracking_plots_show_every_row_of_a_group(params, tmp_path):
    from smc_stewart.benchmarks.tracking import run
    from smc_stewart.benchmarks.tracking_plot import plot_traces, windowed_rms

    traces: dict = {}
    rows = run(params, ('piezo',), traces=traces)
    assert {(r.scenario, r.controller) for r in rows} == {
        (s, c) for s, by in traces['piezo'].items() for c in by
    }
    step = traces['piezo']['piezo_step_1nm']['smc_dob']
    row = next(r for r in rows if r.scenario == 'piezo_step_1nm')
    # the trace is the row's scored error: the same RMS
    assert np.sqrt(np.mean(step.error_m**2)) == pytest.approx(row.rms_error_m, rel=1e-12)
    (path,) = plot_traces(traces, tmp_path / 'plots')
    assert path.name == 'tracking_piezo.png' and path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    t, rms = windowed_rms(np.arange(100) * 1e-3, np.r_[np.ones(60), -2 * np.ones(40)])
    assert rms == pytest.approx([1.0, 1.0, 1.0, 2.0, 2.0]) and t[0] == pytest.approx(0.0095)


def test_bench_rate_says_when_the_controllers_never_stepped_for_stale_samples():
    from smc_stewart.benchmarks.rate import _stale_reason

    limbs = {
        'limb_controller_2': {'steps': '0', 'stale_samples_dropped': '1500'},
        'limb_controller_1': {'steps': '12', 'stale_samples_dropped': '40'},  # it did step
        'limb_controller_3': {'steps': '0', 'stale_samples_dropped': '0'},  # nothing came
    }
    reason = _stale_reason(limbs, 2000.0)
    assert reason == (
        ': limb_controller_2 (1500 dropped) never stepped, every state sample reaching them '
        'older than stale_sample_periods: the graph cannot keep up with 2000 Hz here'
    )
    assert _stale_reason({'limb_controller_1': limbs['limb_controller_1']}, 2000.0) == ''
