"""The 2 kHz preset: the 1 kHz gains are refused at 2 kHz, the preset's are stable and track."""

from __future__ import annotations

import pytest

from smc_stewart.core.design import UnstableGains, check_stable
from smc_stewart.core.params import config_dir, load_params
from smc_stewart.core.simulation import sigmoid_profile, simulate_limb

PRESET = config_dir() / 'presets' / 'rate_2000hz.yaml'
START_S = 0.5


@pytest.fixture(scope='module')
def params_2khz():
    p = load_params(('system', 'limb'), [PRESET])
    assert p['rate_hz'] == 2000.0
    return p


def test_the_1khz_gains_are_refused_at_2khz_naming_the_loops():
    with pytest.raises(UnstableGains, match=r'rate_hz = 2000: loop\(s\) micro .*rate_2000hz'):
        check_stable(load_params(('system', 'limb')), 2000.0)


def test_the_preset_gains_are_stable_at_2khz_also_with_plant_errors(params_2khz):
    report = check_stable(params_2khz, params_2khz['rate_hz'])
    assert all(loop.stable for loop in report.loops.values())
    for name in ('micro', 'micro_gain_x0.5', 'micro_gain_x1.3', 'macro'):
        loop = report.loops[name]
        assert loop.gain_margin_db > 6.0 and loop.phase_margin_deg > 40.0, name


def _sigmoid_rms(params, mode, amplitude_m, duration_s=1.0, tail_s=0.5):
    ts = 1.0 / params['rate_hz']
    r, rd = sigmoid_profile(
        amplitude_m, duration_s, ts, start_s=START_S, total_s=START_S + duration_s + tail_s
    )
    res = simulate_limb(params, mode, r, rd, evaluate_from_s=START_S)
    return float(res.rms_error_m[0]), res


def test_at_2khz_the_dual_stage_tracks_a_thesis_sigmoid_as_at_1khz(params_2khz):
    dual, res = _sigmoid_rms(params_2khz, 'dual_stage', 1.0e-3)
    single, _ = _sigmoid_rms(params_2khz, 'single_stage', 1.0e-3)
    assert dual < 15e-9  # the 1 kHz test's bound (test_control_closed_loop.py)
    assert single > 10.0 * dual
    v = res.voltage_v[0, res.window]  # the piezo never runs out of stroke in the move
    assert params_2khz['plant.piezo.voltage_min_v'] < v.min()
    assert v.max() < params_2khz['plant.piezo.voltage_max_v']
