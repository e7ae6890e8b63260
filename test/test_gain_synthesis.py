"""Gain synthesis for a loop rate (core/gain_synthesis.py), checked with the design analysis."""

from __future__ import annotations

import math

import pytest
import yaml

from smc_stewart.core import gain_synthesis as gs
from smc_stewart.core.design import analyse, check_stable
from smc_stewart.core.gain_synthesis import (
    parameter_file_text,
    synthesize_gains,
    synthesize_parameters,
    synthesized_file_text,
)
from smc_stewart.core.params import ConfigError, load_params
from smc_stewart.core.simulation import sigmoid_profile, simulate_limb

# Every loop of core/design.py's report, perturbed cases included.
PERTURBED = (
    'macro_presliding',
    'macro_mass_x0.7',
    'macro_mass_x1.3',
    'micro_gain_x0.5',
    'micro_gain_x0.7',
    'micro_gain_x1.3',
)
# Smallest margins the synthesized designs keep at every rate (module docstring: 5.7 dB and
# 21 deg are the worst cases over 100 Hz - 8 kHz), with some room.
MIN_GAIN_MARGIN_DB = 5.0
MIN_PHASE_MARGIN_DEG = 18.0


@pytest.fixture(scope='module')
def params():
    return load_params(('system', 'limb'))


def _with(params, overrides):
    out = dict(params)
    out.update(overrides)
    return out


def _synthesized(params, rate_hz):
    return _with(params, synthesize_parameters(params, rate_hz))


@pytest.fixture(scope='module')
def report(params):
    """``report(rate_hz)``: the analysis of the synthesized defaults at that rate (cached)."""
    cache = {}

    def get(rate_hz):
        if rate_hz not in cache:
            cache[rate_hz] = check_stable(_synthesized(params, rate_hz), rate_hz)
        return cache[rate_hz]

    return get


def test_at_1khz_the_rule_gives_the_configured_design_key_for_key(params):
    # The criterion "no worse than today's defaults at 1 kHz": the same gains, so the same
    # poles, margins and `bench tracking` rows (config/limb.yaml is the rule at 1000 Hz).
    synthesized = synthesize_parameters(params, 1000.0)
    assert set(synthesized) > {k for k in params if k.startswith('control.pid.')}
    differing = {k: (v, params.get(k)) for k, v in synthesized.items() if params.get(k) != v}
    assert differing == {}


def test_at_1khz_the_margins_are_those_of_the_configured_design(params, report):
    mine = report(1000.0)
    configured = analyse(params, 1000.0)
    for name, loop in configured.loops.items():
        assert mine.loops[name].stable
        for attr in ('gain_margin_db', 'phase_margin_deg'):
            ref = getattr(loop, attr)
            assert getattr(mine.loops[name], attr) == pytest.approx(ref, abs=0.05), (name, attr)


def test_at_1khz_the_synthesized_gains_track_as_the_configured_ones(params):
    # A short core closed loop (0.5 mm sigmoid in 0.5 s), dual stage and single stage: within
    # the 1.1x the issue allows of today's defaults (equal here, as the gains are).
    ts = 1e-3
    r, rd = sigmoid_profile(0.5e-3, 0.5, ts, start_s=0.3, total_s=1.0)

    def rms(p, mode):
        return float(simulate_limb(p, mode, r, rd, evaluate_from_s=0.3).rms_error_m[0])

    mine = _synthesized(params, 1000.0)
    for mode in ('smc_dob_dual', 'smc_dob_single'):
        assert rms(mine, mode) <= 1.1 * rms(params, mode), mode


@pytest.mark.parametrize('rate_hz', [100.0, 200.0, 250.0, 300.0, 500.0, 2000.0, 4000.0])
def test_synthesized_design_is_stable_with_margins_also_perturbed(report, rate_hz):
    loops = report(rate_hz).loops
    assert set(PERTURBED) <= set(loops)
    for name, loop in loops.items():
        assert max(math.hypot(*p) for p in loop.poles) < 1.0, name
        if loop.gain_margin_db is not None:
            assert loop.gain_margin_db > MIN_GAIN_MARGIN_DB, (name, loop.gain_margin_db)
        if loop.phase_margin_deg is not None:
            assert loop.phase_margin_deg > MIN_PHASE_MARGIN_DEG, (name, loop.phase_margin_deg)


@pytest.mark.parametrize('delay', [0, 2])
@pytest.mark.parametrize('rate_hz', [250.0, 4000.0])
def test_synthesized_design_is_stable_for_other_transport_delays(params, delay, rate_hz):
    p = _with(params, {'control.transport_delay_samples': delay})
    loops = analyse(_synthesized(p, rate_hz), rate_hz).loops
    unstable = [name for name, loop in loops.items() if not loop.stable]
    assert unstable == []


def test_control_loops_keep_their_discrete_loop_shape_below_1khz(report):
    # Per sample (delay-limited): the piezo loop's closed-loop poles are the same in z at
    # 250 Hz as at 1 kHz, and the ball-screw loop's crossover scales with the rate.
    slow, fast = report(250.0), report(1000.0)
    for name in ('micro', 'micro_gain_x1.3'):
        assert slow.loops[name].poles[0] == pytest.approx(fast.loops[name].poles[0], abs=2e-3)
    ratio = slow.loops['macro'].crossover_hz / fast.loops['macro'].crossover_hz
    assert ratio == pytest.approx(0.25, rel=0.15)


def test_control_loops_scale_with_the_rate_and_observers_keep_their_bandwidth_above_1khz(
    params, report
):
    one, two = synthesize_gains(params, 1000.0), synthesize_gains(params, 2000.0)
    # the ball-screw loop: K~ per sample kept, so K is the same and C = D double
    assert two['control.macro.gain_k'] == one['control.macro.gain_k']
    assert two['control.macro.c_per_s'] == 2.0 * one['control.macro.c_per_s']
    # its observer: the 1 kHz bandwidth in Hz (K ~ T_s, C fixed in 1/s)
    assert two['control.macro_observer.gain_k'] == 0.5 * one['control.macro_observer.gain_k']
    assert two['control.macro_observer.c_per_s'] == one['control.macro_observer.c_per_s']
    r1, r2 = report(1000.0), report(2000.0)
    for name in ('macro_observer', 'micro_observer', 'force_observer'):
        assert r2.loops[name].crossover_hz == pytest.approx(r1.loops[name].crossover_hz, rel=0.1)
    for name in ('macro', 'micro'):
        ratio = r2.loops[name].crossover_hz / r1.loops[name].crossover_hz
        assert ratio == pytest.approx(2.0, rel=0.1), name


def test_below_1khz_the_macro_compensation_is_lowered_to_keep_the_presliding_margin(params, report):
    p = _synthesized(params, 250.0)
    alpha = p['control.macro_observer.alpha']
    assert gs.ALPHA_MIN <= alpha < 1.0
    assert report(250.0).loops['macro_presliding'].gain_margin_db >= 6.0
    # with full compensation the loop, softer than the bristles, has next to no margin
    full = analyse(_with(p, {'control.macro_observer.alpha': 1.0}), 250.0)
    assert full.loops['macro_presliding'].gain_margin_db < 1.0
    assert synthesize_gains(params, 1000.0)['control.macro_observer.alpha'] == 1.0


def test_a_heavier_ball_screw_gets_other_macro_gains_and_the_same_piezo_gains(params):
    # The reflected mass m_N is the rotor's inertia through gear and screw (1388 kg here):
    # 1.5 times the inertia, ~1.5 times m_N, K = K~ m_N / K_N and K_obs with it.
    inertia = params['plant.ball_screw.rotor_inertia_kg_m2']
    heavy = _with(params, {'plant.ball_screw.rotor_inertia_kg_m2': 1.5 * inertia})
    nominal, other = synthesize_gains(params, 500.0), synthesize_gains(heavy, 500.0)
    for key in ('control.macro.gain_k', 'control.macro_observer.gain_k'):
        assert other[key] == pytest.approx(1.5 * nominal[key], rel=0.02), key
    assert other['control.pid.macro.kp'] > nominal['control.pid.macro.kp']
    assert other['control.micro.gain_k'] == nominal['control.micro.gain_k']
    assert check_stable(_synthesized(heavy, 500.0), 500.0).stable


def test_a_stiffer_piezo_gets_a_larger_piezo_gain(params):
    stiff = _with(params, {'plant.piezo.stiffness_n_per_m': 1.6e7})
    assert synthesize_gains(stiff, 1000.0)['control.micro.gain_k'] > 1.5 * 0.16


def test_the_pid_baselines_are_the_smc_law_in_pid_form(params, report):
    g = synthesize_gains(params, 400.0)
    ts = 1.0 / 400.0
    for stage in ('macro', 'micro'):
        k, c, d = (g[f'control.{stage}.{n}'] for n in ('gain_k', 'c_per_s', 'd_per_s'))
        assert g[f'control.pid.{stage}.kp'] == pytest.approx(k * (c + d) / ts)
        assert g[f'control.pid.{stage}.ki'] == pytest.approx(k * c * d / ts)
        assert g[f'control.pid.{stage}.kd'] == pytest.approx(k / ts)
    loops = report(400.0).loops
    for stage in ('macro', 'micro'):
        smc, pid = loops[stage], loops[f'pid_{stage}']
        assert pid.crossover_hz == pytest.approx(smc.crossover_hz, rel=0.02)


@pytest.mark.parametrize(('rate_hz', 'substeps'), [(1000.0, 3), (2000.0, 2), (4000.0, 1),
                                                   (250.0, 12), (300.0, 10)])  # fmt: skip
def test_plant_substeps_keep_the_sub_step_at_the_1khz_designs_333_us(params, rate_hz, substeps):
    assert synthesize_parameters(params, rate_hz)['plant.substeps'] == substeps


@pytest.mark.parametrize('rate_hz', [0.0, -10.0, math.inf, math.nan])
def test_a_bad_rate_is_refused(params, rate_hz):
    with pytest.raises(ConfigError, match='rate_hz'):
        synthesize_gains(params, rate_hz)


def test_the_file_reads_back_as_the_synthesized_values(params, tmp_path):
    values = synthesize_parameters(params, 250.0)
    path = tmp_path / 'gains.yaml'
    path.write_text(synthesized_file_text(params, 250.0, 'smc-stewart design --rate 250'))
    doc = yaml.safe_load(path.read_text())
    assert list(doc) == ['/**'] and 'ros__parameters' in doc['/**']
    loaded = load_params(('system', 'limb'), [path])
    assert {k: loaded[k] for k in values} == values
    assert all(type(loaded[k]) is type(v) for k, v in values.items())
    assert '`smc-stewart design --rate 250`' in path.read_text().splitlines()[1]


def test_small_and_large_floats_keep_their_type_in_the_file():
    text = parameter_file_text({'a.b': 1e-05, 'a.c': 2.5e20, 'a.d': 3, 'a.e': True, 'f': 'x'})
    flat = yaml.safe_load(text)['/**']['ros__parameters']
    assert flat == {'a': {'b': 1e-05, 'c': 2.5e20, 'd': 3, 'e': True}, 'f': 'x'}
    assert isinstance(flat['a']['b'], float)
