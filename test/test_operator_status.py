"""`smc-stewart status`'s screen from /diagnostics reports (commands/operator.py), no ROS."""

from __future__ import annotations

from smc_stewart.commands.operator import graph_reported, status_screen


def _bridge(mode='real time', **values):
    v = {
        'state': 'running', 'mode': mode, 'rate_hz': '1000', 'tick': '60000', 'backend': 'sim',
        'ticks_commands_on_time': '59990', 'ticks_commands_late': '10', 'ticks_held': '0',
        'window_on_time_ratio': '0.9995', 'period_jitter_p99_us': '41',
        'command_latency_p99_us': '380', 'cpu_per_tick_us': '402',
        'command_age_periods': '[1, 1, 1, 1, 1, 1]',
    }  # fmt: skip
    v.update(values)
    return {'level': 0, 'message': 'running', 'values': v}


def _limb(i, level=0):
    return {
        'level': level,
        'message': 'ok',
        'values': {
            'limb': str(i), 'mode': 'smc_dob_dual', 'tracking_error_rms_m': '6.1e-10',
            'tracking_error_max_m': '2e-09', 'macro_saturation_count': '[0]',
            'micro_saturation_count': '[3]', 'restarts_after_hold': '0',
            'stale_samples_dropped': '2',
        },
    }  # fmt: skip


def _graph(**bridge_values):
    reports = {'bridge': _bridge(**bridge_values)}
    reports['trajectory'] = {
        'level': 0,
        'message': 'holding pose',
        'values': {
            'setpoints_accepted': '2', 'setpoints_rejected': '1',
            'last_rejection': 'goal unreachable: limb 4 elongation exceeds its maximum by 1 mm',
        },
    }  # fmt: skip
    reports.update({f'limb_controller_{i}': _limb(i) for i in range(1, 7)})
    return reports


def test_the_screen_shows_state_timing_the_last_rejection_and_every_limb():
    text = status_screen(_graph())
    lines = text.splitlines()
    assert lines[0].startswith('bridge      OK running (real time, 1000 Hz, tick 60000')
    assert 'on time 0.9995 last window, 0.99983 since start; held 0.0000' in lines[1]
    assert 'jitter p99 41 us' in lines[1] and 'CPU 402 us per tick' in lines[1]
    assert 'last rejection: goal unreachable: limb 4' in text
    rows = [line for line in lines if line[:1].isdigit()]
    assert len(rows) == 6
    assert rows[0].split()[:4] == ['1', 'OK', 'smc_dob_dual', '0.61']
    assert '0 / 3' in rows[0]


def test_lockstep_and_missing_figures_are_not_shown_as_numbers():
    text = status_screen(_graph(mode='lockstep', window_on_time_ratio='nan'))
    assert 'lockstep: commands on time 0.99983 since start' in text
    assert 'nan' not in text
    text = status_screen(_graph(cpu_per_tick_us='nan'))
    assert 'CPU n/a us per tick' in text


def test_no_bridge_says_so():
    assert status_screen({}).splitlines()[0].startswith('bridge      no report')


def test_the_status_waits_for_every_node_of_the_graph():
    reports = _graph()
    assert graph_reported(reports)
    del reports['limb_controller_6']
    assert not graph_reported(reports)
    del reports['bridge']
    assert not graph_reported(reports)
