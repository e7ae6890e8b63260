"""Discrete SMC (2.15), disturbance observer (4.2)-(4.9), PID baseline, controller factory."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smc_stewart.core.disturbance_observer import NominalModel, SmcDisturbanceObserver
from smc_stewart.core.dual_stage import MODE_ALIASES, make_limb_controller
from smc_stewart.core.params import ConfigError, load_params
from smc_stewart.core.pid import DiscretePid, PidGains
from smc_stewart.core.piezo import zoh_second_order
from smc_stewart.core.smc import DiscreteSmc, SmcGains

TS = 1e-3


@pytest.fixture
def params():
    return load_params(('system', 'limb'))


@given(st.lists(st.floats(-1e-3, 1e-3), min_size=1, max_size=40))
def test_smc_equals_its_velocity_form_pid(errors):
    # (2.15) with s = de + C e is a PID with Kp = K (C + D) / Ts, Ki = K C D / Ts, Kd = K / Ts
    g = SmcGains(c_per_s=40.0, d_per_s=70.0, gain_k=0.2)
    smc = DiscreteSmc(g, TS, 1, -1e9, 1e9)
    pid = DiscretePid(
        PidGains(
            g.gain_k * (g.c_per_s + g.d_per_s) / TS,
            g.gain_k * g.c_per_s * g.d_per_s / TS,
            g.gain_k / TS,
        ),
        TS,
        1,
        -1e9,
        1e9,
    )
    for e in [0.0, *errors]:  # from rest, as the positional PID assumes
        u_smc = smc.step(np.array([e]))
        u_pid = pid.step(np.array([e]))
        assert u_smc[0] == pytest.approx(u_pid[0], rel=1e-9, abs=1e-12)


def test_smc_incremental_form_does_not_wind_up():
    smc = DiscreteSmc(SmcGains(50.0, 50.0, 0.1), TS, 1, -0.3, 0.3)
    for _ in range(2000):
        u = smc.step(np.array([1e-3]))  # pinned at the limit for 2 s
    assert u[0] == 0.3
    assert smc.saturation_count[0] > 1900
    # the error reverses: the output leaves the limit on the very next steps
    u1 = smc.step(np.array([-1e-3]))
    assert u1[0] < 0.3


def test_smc_filtered_derivative_needs_a_corner_frequency(params):
    params['control.macro.derivative'] = 'filtered'
    params['control.macro.derivative_filter_hz'] = 0.0
    with pytest.raises(ConfigError, match=r'control\.macro\.derivative_filter_hz'):
        SmcGains.from_params(params, 'control.macro.')


def test_smc_filtered_derivative_attenuates_noise():
    rng = np.random.default_rng(1)
    noise = rng.normal(0.0, 1e-9, 500)
    outs = {}
    for name, gains in {
        'backward': SmcGains(2000.0, 2000.0, 0.16),
        'filtered': SmcGains(2000.0, 2000.0, 0.16, 'filtered', 100.0),
    }.items():
        smc = DiscreteSmc(gains, TS, 1, -1e3, 1e3)
        outs[name] = np.std(np.diff([smc.step(np.array([e]))[0] for e in noise]))
    assert outs['filtered'] < outs['backward']


@pytest.mark.parametrize(
    'key', ['control.macro.c_per_s', 'control.micro.gain_k', 'control.macro_observer.d_per_s']
)
def test_non_positive_smc_gain_is_refused_naming_the_key(params, key):
    params[key] = 0.0
    with pytest.raises(ConfigError, match=key.replace('.', r'\.')):
        make_limb_controller(params, 1, TS, 'smc_dob_dual')


@pytest.mark.parametrize(
    ('key', 'value'),
    [
        ('control.micro.feedforward_source', 'oracle'),
        ('control.micro.feedforward_filter_hz', 0.0),
        ('control.micro.feedforward_filter_hz', -15.0),
    ],
)
def test_a_bad_feed_forward_setting_is_refused_naming_the_key(params, key, value):
    params[key] = value
    with pytest.raises(ConfigError, match=key.replace('.', r'\.') + '.*' + str(value)):
        make_limb_controller(params, 1, TS, 'smc_dob_dual')


def test_observer_alpha_above_one_is_refused(params):
    params['control.micro_observer.alpha'] = 1.5
    with pytest.raises(ConfigError, match=r'control\.micro_observer\.alpha'):
        make_limb_controller(params, 1, TS, 'smc_dob_dual')


@pytest.mark.parametrize(
    'model',
    [
        NominalModel(1387.0, 3.0e4, 0.0, 2000.0),
        NominalModel(9.24e-4, 685.0, 8.0e6, 3.9),
    ],
    ids=['macro', 'piezo'],
)
def test_disturbance_observer_converges_to_a_step_force(model, params):
    gains = {'macro': SmcGains(100.0, 100.0, 800.0), 'piezo': SmcGains(2000.0, 2000.0, 0.6)}
    g = gains['macro' if model.stiffness_n_per_m == 0.0 else 'piezo']
    obs = SmcDisturbanceObserver(model, g, 1.0, TS, 1)
    ad, bd = zoh_second_order(model.mass_kg, model.damping_n_s_per_m, model.stiffness_n_per_m, TS)
    x = np.zeros(2)
    u = 0.01 if model.stiffness_n_per_m == 0.0 else 20.0
    force = 5.0
    for _ in range(1000):
        x = ad @ x + bd * (model.input_gain * u - force)  # true plant: nominal + step force
        est = obs.update(np.array([x[0]]), np.array([u]))
    assert est[0] == pytest.approx(force, rel=1e-3)
    assert obs.compensation()[0] == pytest.approx(force / model.input_gain, rel=1e-3)


def test_pid_conditional_integration_stops_windup():
    pid = DiscretePid(PidGains(1.0, 100.0, 0.0), TS, 1, -1.0, 1.0)
    for _ in range(5000):
        pid.step(np.array([10.0]))
    assert pid.integral[0] <= 1.0 + 1e-9


@pytest.mark.parametrize('alias', sorted(MODE_ALIASES))
def test_mode_aliases_resolve(params, alias):
    ctrl = make_limb_controller(params, 6, TS, alias)
    assert ctrl.mode == MODE_ALIASES[alias]


def test_unknown_mode_is_refused(params):
    with pytest.raises(ConfigError, match='turbo'):
        make_limb_controller(params, 6, TS, 'turbo')


def test_single_stage_holds_the_piezo_voltage(params):
    params['control.single_stage.voltage_v'] = 12.0
    ctrl = make_limb_controller(params, 2, TS, 'single_stage')
    _i, v = ctrl.step(np.full(2, 1e-6), np.zeros(2), np.zeros(2), np.zeros(2))
    assert v.tolist() == [12.0, 12.0]


def test_single_stage_voltage_outside_amplifier_range_is_refused(params):
    params['control.single_stage.voltage_v'] = 120.0
    with pytest.raises(ConfigError, match=r'control\.single_stage\.voltage_v'):
        make_limb_controller(params, 1, TS, 'single_stage')


@pytest.mark.parametrize('mode', ['smc_dob_dual', 'smc_dob_single', 'pid_dual', 'pid_single'])
def test_commands_respect_limits_and_diagnostics_are_plain(params, mode):
    ctrl = make_limb_controller(params, 6, TS, mode)
    for _ in range(5):
        i, v = ctrl.step(np.full(6, 1e-2), np.zeros(6), np.zeros(6), np.zeros(6))
    assert np.all(np.abs(i) <= 0.3)
    assert np.all((v >= 0.0) & (v <= 100.0))
    diag = ctrl.diagnostics()
    json.dumps(diag)
    assert {
        'macro_disturbance_n',
        'micro_disturbance_n',
        'force_estimate_n',
        'macro_saturation_count',
        'micro_saturation_count',
        'piezo_usage',
    } <= set(diag)
    ctrl.reset()
    assert ctrl.diagnostics()['ticks'] == 0
