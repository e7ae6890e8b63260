"""Piezo stack (3.6)-(3.11) and Coleman-Hodgdon hysteresis (3.12)-(3.14)."""

from __future__ import annotations

import numpy as np
import pytest

from smc_stewart.core.hysteresis import HysteresisParams, quasi_static_loop_width
from smc_stewart.core.params import ConfigError, config_dir, load_params
from smc_stewart.core.piezo import PiezoParams, PiezoStack, environment_force

PRESET = config_dir() / 'presets' / 'thesis_hysteresis.yaml'


def _piezo(files=()):
    return PiezoParams.from_params(load_params(('system', 'limb'), files))


def _loop_width(p: PiezoParams) -> float:
    return quasi_static_loop_width(
        p.capacitance_f, p.transducer_n_per_v, p.stiffness_n_per_m, p.hysteresis
    )[0]


def _dynamic_loop_width(p: PiezoParams, period_s=1e-3, cycles=3, per_cycle=2000) -> float:
    """Loop width of the time-stepped stack for a slow 0-100 V sine (percent of span)."""
    stack = PiezoStack(p, 1, period_s / 4)
    theta = np.linspace(0.0, 2 * np.pi * cycles, per_cycle * cycles + 1)
    volts = 50.0 - 50.0 * np.cos(theta)
    x = np.empty_like(volts)
    for i, v in enumerate(volts):
        stack.step(np.array([v]), 0.0, 4)
        x[i] = stack.extension_m[0]
    last = slice(volts.size - per_cycle - 1, volts.size)
    u, xl = volts[last], x[last]
    half = per_cycle // 2
    grid = np.linspace(1.0, 99.0, 99)
    up = np.interp(grid, u[: half + 1], xl[: half + 1])
    down = np.interp(grid, u[half:][::-1], xl[half:][::-1])
    return float(np.max(np.abs(down - up)) / (xl.max() - xl.min()) * 100.0)


def test_table_3_1_literal_hysteresis_loop_is_narrow():
    # a_h, b_h read as uF, alpha_h in 1/V: the branches saturate within a volt.
    width = _loop_width(_piezo())
    assert 0.05 < width < 0.5


def test_thesis_hysteresis_preset_gives_15_to_20_percent_loop():
    width = _loop_width(_piezo([PRESET]))
    assert 15.0 <= width <= 20.0


def test_time_stepped_stack_reproduces_the_quasi_static_loop_width():
    p = _piezo([PRESET])
    assert _dynamic_loop_width(p) == pytest.approx(_loop_width(p), abs=1.5)


def test_loop_width_grows_as_b_over_a_falls():
    p = _piezo()
    widths = [
        quasi_static_loop_width(
            p.capacitance_f,
            p.transducer_n_per_v,
            p.stiffness_n_per_m,
            HysteresisParams(5e-6, b, 0.03),
        )[0]
        for b in (4.5e-6, 3.5e-6, 2.5e-6)
    ]
    assert widths[0] < widths[1] < widths[2]


def test_unloaded_extension_at_100_v_matches_branch_gain():
    p = _piezo()
    stack = PiezoStack(p, 1, 2.5e-4)
    for v in np.linspace(0.0, 100.0, 201):
        stack.step(np.array([v]), 0.0, 4)
    c_tot = p.capacitance_f + p.transducer_n_per_v**2 / p.stiffness_n_per_m
    branch = p.hysteresis.a_f / (c_tot + p.hysteresis.a_f)
    expected = p.transducer_n_per_v * 100.0 * branch / p.stiffness_n_per_m
    assert stack.extension_m[0] == pytest.approx(expected, rel=0.03)


def test_voltage_outside_the_amplifier_range_is_clipped():
    p = _piezo()
    stack = PiezoStack(p, 2, 2.5e-4)
    stack.step(np.array([-50.0, 500.0]), 0.0, 4)
    assert stack.voltage_v.tolist() == [p.voltage_min_v, p.voltage_max_v]


def test_external_force_compresses_the_stack():
    p = _piezo()
    stack = PiezoStack(p, 3, 2.5e-4)
    for _ in range(20):
        stack.step(np.zeros(3), np.array([0.0, 10.0, 20.0]), 4)
    x = stack.extension_m
    assert x[0] == 0.0
    assert x[2] < x[1] < 0.0
    # the electrical side stiffens the stack a little: within 30 % of F / k_p
    assert -x[1] == pytest.approx(10.0 / p.stiffness_n_per_m, rel=0.3)


def test_environment_force_is_stiffness_and_damping():
    f = environment_force(np.array([1e-6, 2e-6]), np.array([0.0, 1e-3]), 1e6, 10.0)
    assert f.tolist() == pytest.approx([1.0, 2.0 + 0.01])


def test_branch_slope_above_centre_slope_is_refused():
    params = load_params(('system', 'limb'))
    params['plant.piezo.hysteresis_b_f'] = 6.0e-6
    with pytest.raises(ConfigError, match='plant.piezo.hysteresis_b_f'):
        PiezoParams.from_params(params)


def test_folding_hysteresis_branch_is_refused():
    params = load_params(('system', 'limb'))
    params['plant.piezo.hysteresis_a_f'] = 20.0e-6
    with pytest.raises(ConfigError, match='plant.piezo.hysteresis_a_f'):
        PiezoParams.from_params(params)


@pytest.mark.parametrize(
    ('key', 'value'),
    [
        ('plant.piezo.mass_kg', 0.0),
        ('plant.piezo.stiffness_n_per_m', -1.0),
        ('plant.piezo.capacitance_f', 'big'),
        ('plant.piezo.voltage_max_v', -10.0),
    ],
)
def test_bad_piezo_parameter_is_refused_naming_the_key(key, value):
    params = load_params(('system', 'limb'))
    params[key] = value
    with pytest.raises(ConfigError, match=key.replace('.', r'\.')):
        PiezoParams.from_params(params)
