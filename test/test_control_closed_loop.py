"""Closed loops in simulation (core only, no ROS), 1 kHz with one sample of transport delay.

Covers the issue's "tests must show": 1 nm and 5 nm piezo steps, observer convergence to a
step force, dual-stage beating single-stage on the thesis sigmoids, SMC + observer beating
PID where friction dominates, and the same gains surviving +/-30 % plant errors.
"""

from __future__ import annotations

import numpy as np
import pytest

from smc_stewart.core.params import load_params
from smc_stewart.core.simulation import sigmoid_profile, simulate_limb

TS = 1e-3
START_S = 0.5  # hold first: the dual stage moves the nut to -centre and the piezo to centre


@pytest.fixture(scope='module')
def params():
    p = load_params(('system', 'limb'))
    assert p['rate_hz'] == 1000.0 and p['control.transport_delay_samples'] == 1
    return p


def _sigmoid_rms(params, mode, amplitude_m, duration_s, tail_s=0.5, plant_params=None):
    r, rd = sigmoid_profile(
        amplitude_m, duration_s, TS, start_s=START_S, total_s=START_S + duration_s + tail_s
    )
    res = simulate_limb(params, mode, r, rd, evaluate_from_s=START_S, plant_params=plant_params)
    return float(res.rms_error_m[0]), res


def _staircase(base_m, step_m, starts, n_samples):
    r = np.full((1, n_samples), base_m)
    for t0 in starts:
        r[0, t0:] += step_m
    return r


@pytest.mark.parametrize('step_m', [5e-9, 1e-9], ids=['5nm', '1nm'])
def test_piezo_steps_are_resolved_with_the_1nm_sensor(params, step_m):
    starts = [500, 800, 1100]
    r = _staircase(10e-6, step_m, starts, 1400)
    res = simulate_limb(params, 'piezo', r, np.zeros_like(r))
    z = res.piezo_extension_m[0]
    levels = np.array([z[t0 + 100 : t0 + 300].mean() for t0 in [200, *starts]])
    assert np.diff(levels) == pytest.approx([step_m] * 3, abs=0.25 * step_m)
    # the ripple on a plateau is below the step
    assert max(np.std(z[t0 + 100 : t0 + 300]) for t0 in starts) < 0.6e-9


def test_piezo_tracks_the_thesis_1hz_sine(params):
    t = np.arange(3000) * TS
    w = 2 * np.pi
    r = (11e-6 + 11e-6 * np.sin(w * t))[None, :]
    rd = (11e-6 * w * np.cos(w * t))[None, :]
    res = simulate_limb(params, 'piezo', r, rd, evaluate_from_s=1.0)
    # of a 22 um peak-to-peak sine; at its troughs (0 um) the residual extension of the
    # hysteresis needs a little negative voltage, so the amplifier touches 0 V there
    assert res.rms_error_m[0] < 30e-9


def test_force_observer_converges_to_a_step_force(params):
    n = 1500
    r = np.zeros((1, n))
    force = np.zeros((1, n))
    force[0, 600:] = 15.0  # N, compressing the tip
    res = simulate_limb(params, 'dual_stage', r, np.zeros_like(r), external_force_n=force)
    estimate = res.diagnostics['force_estimate_n'][0]
    assert estimate == pytest.approx(15.0, rel=0.1)
    # and the macro observer sees it too, compared with the same run without the force: in
    # the right direction, within the force plus what static friction can take up.
    free = simulate_limb(params, 'dual_stage', r, np.zeros_like(r))
    seen_n = res.diagnostics['macro_disturbance_n'][0] - free.diagnostics['macro_disturbance_n'][0]
    assert 3.0 < seen_n < 15.0 + params['plant.friction.static_n']


@pytest.mark.parametrize('amplitude_m', [0.5e-3, 1.0e-3, 1.5e-3], ids=['0.5mm', '1mm', '1.5mm'])
def test_dual_stage_beats_single_stage_on_thesis_sigmoids(params, amplitude_m):
    dual, res = _sigmoid_rms(params, 'dual_stage', amplitude_m, 1.0)
    single, _ = _sigmoid_rms(params, 'single_stage', amplitude_m, 1.0)
    assert dual < 15e-9
    assert single > 10.0 * dual
    # The piezo never runs out of stroke in the move (at start-up, from 0 V, the re-centring
    # begins at the amplifier's 0 V floor for a few samples).
    v = res.voltage_v[0, res.window]
    assert params['plant.piezo.voltage_min_v'] < v.min()
    assert v.max() < params['plant.piezo.voltage_max_v']


def test_smc_with_observer_beats_pid_where_friction_dominates(params):
    # slow, small single-stage move: friction (pre-sliding, Stribeck) dominates
    smc, _ = _sigmoid_rms(params, 'smc_dob_single', 5e-6, 1.0)
    pid, _ = _sigmoid_rms(params, 'pid_single', 5e-6, 1.0)
    assert pid > 3.0 * smc


@pytest.mark.parametrize('scale', [0.7, 1.3], ids=['-30%', '+30%'])
@pytest.mark.parametrize('key', ['mass_scale', 'friction_scale', 'piezo_gain_scale'])
def test_nominal_gains_survive_30_percent_plant_errors(params, key, scale):
    nominal, _ = _sigmoid_rms(params, 'dual_stage', 50e-6, 0.5)
    perturbed_plant = dict(params)
    perturbed_plant[f'plant.perturbation.{key}'] = scale
    perturbed, _ = _sigmoid_rms(params, 'dual_stage', 50e-6, 0.5, plant_params=perturbed_plant)
    assert perturbed < 2.0 * nominal


def test_long_fast_move_never_leaves_the_piezo_pinned(params):
    # 3 mm in 0.3 s: the macro lags by more than the piezo stroke, the piezo saturates
    # (anti-windup) and re-centres once the macro catches up
    rms, res = _sigmoid_rms(params, 'dual_stage', 3e-3, 0.3, tail_s=1.5)
    v = res.voltage_v[0, res.window]
    assert v.max() >= params['plant.piezo.voltage_max_v']  # out of stroke in the move
    z_end = res.piezo_extension_m[0, -200:]
    assert np.all(np.abs(z_end - params['control.micro.centre_m']) < 1e-6)
    assert np.max(np.abs(res.error_m[0, -200:])) < 20e-9


@pytest.mark.parametrize('mode', ['smc_dob_dual', 'pid_dual', 'smc_dob_single'])
def test_restart_from_the_applied_outputs_is_bumpless(mode):
    """After a safe hold the node restarts the law from what acts on the limb: no jump."""
    from smc_stewart.core.dual_stage import make_limb_controller
    from smc_stewart.core.dual_stage_limb import DualStageLimbPlant
    from smc_stewart.core.params import load_params

    params = load_params(['system', 'limb'])
    plant = DualStageLimbPlant.from_params(params, n_limbs=1, seed=3)
    law = make_limb_controller(params, n_limbs=1, period_s=1e-3, mode=mode)
    ref = np.array([2e-6])
    zero = np.zeros(1)
    held = (zero, zero)
    for _ in range(1500):  # settle on a reference
        macro, tip = plant.measure()
        current, voltage = law.step(ref, zero, macro, tip)
        plant.step(*held)
        held = (current, voltage)
    macro, tip = plant.measure()
    law.reset(current_a=held[0], voltage_v=held[1], macro_position_m=macro, tip_position_m=tip)
    current, voltage = law.step(np.asarray(tip), zero, macro, tip)
    assert abs(voltage[0] - held[1][0]) < 0.5  # V, out of a 0-100 V range
    assert abs(current[0] - held[0][0]) < 0.02  # A, out of a 0.3 A limit


@pytest.mark.parametrize('mode', ['dual_stage', 'single_stage'])
def test_the_encoder_interval_estimate_stops_the_nut_hunting_at_rest(params, mode):
    """A held limb: raw 16.5 nm counts make the SMC + observer hunt, the estimate does not
    (judged from 1.5 s: the start-up's re-centring and 5 um step have settled)."""
    r = np.full((1, 3000), 5e-6)
    rest = slice(1500, None)

    def at_rest(estimate):
        res = simulate_limb(
            {**params, 'control.macro.encoder_estimate': estimate}, mode, r, np.zeros_like(r),
            evaluate_from_s=1.5,
        )  # fmt: skip
        nut_steps = np.diff(res.macro_position_m[0, rest])
        return float(res.rms_error_m[0]), float(np.sqrt(np.mean(nut_steps**2)))

    (err_interval, hunt_interval), (err_raw, hunt_raw) = at_rest('interval'), at_rest('raw')
    assert hunt_interval < 0.25 * hunt_raw
    if mode == 'dual_stage':
        # The piezo loop then holds the tip at the 1 nm sensor's level; raw counts leak in.
        assert err_interval < 1e-9 < 3.0 * err_interval < err_raw


def test_the_tip_aided_nut_estimate_lets_the_piezo_follow_a_slow_stick_slip_move(params):
    """A 9 um limb move in 1 s (a limb of the platform's 50 um p_x move): the nut sticks and
    slips in the Stribeck region; seen through the tip sensor and the piezo model, the nut
    motion between counts is known to about a nanometre and the piezo cancels it."""
    r, rd = sigmoid_profile(9e-6, 1.0, TS, start_s=START_S, total_s=START_S + 1.5)

    def rms(estimate):
        res = simulate_limb(
            {**params, 'control.macro.encoder_estimate': estimate}, 'smc_dob_dual', r, rd,
            evaluate_from_s=START_S,
        )  # fmt: skip
        return float(res.rms_error_m[0])

    tip_aided, interval = rms('tip_aided'), rms('interval')
    assert tip_aided < 2e-9
    assert tip_aided < 0.4 * interval


def test_the_measured_nut_feed_forward_follows_the_friction_break_away(params):
    """A 22 um limb move in 1 s (the fastest limb of the platform's 50 um p_x move): as the
    nut breaks away from sticking it lags the macro observer's free-mass prediction by
    10-20 nm, so a piezo feed-forward from the model leaves that lag to the feedback; from
    the measured nut (tip-aided estimate, alpha-beta tracked) the piezo takes it at once."""
    r, rd = sigmoid_profile(22e-6, 1.0, TS, start_s=START_S, total_s=START_S + 1.5)
    figures = {}
    for source in ('measured', 'model'):
        res = simulate_limb(
            {**params, 'control.micro.feedforward_source': source}, 'smc_dob_dual', r, rd,
            evaluate_from_s=START_S,
        )  # fmt: skip
        break_away = (res.time_s >= START_S) & (res.time_s < START_S + 0.4)
        figures[source] = (res.rms_error_m[0], np.abs(res.error_m[0, break_away]).max())
    (rms_measured, max_measured), (rms_model, max_model) = figures['measured'], figures['model']
    assert rms_measured < 1e-9 and max_measured < 2.5e-9
    assert rms_measured < 0.6 * rms_model and max_measured < 0.5 * max_model


def test_the_piezo_is_recentred_smoothly_at_start_up(params):
    """Powered up at 0 V, the dual stage moves the piezo to its centre (10 um) and the nut the
    other way, the tip held on its reference: along the quintic over recentre_s the nut moves
    gently; as a step of the macro target the nut runs at the current limit and the piezo,
    behind it by the loop's delay, lets the tip jump by about a micrometre."""
    r = np.zeros((1, 700))

    def start_up(recentre_s):
        res = simulate_limb(
            {**params, 'control.micro.recentre_s': recentre_s}, 'smc_dob_dual', r,
            np.zeros_like(r),
        )  # fmt: skip
        return np.abs(res.error_m[0]), res

    smooth, res = start_up(params['control.micro.recentre_s'])
    step, _ = start_up(0.0)
    assert params['control.micro.recentre_s'] == pytest.approx(0.3)
    assert smooth.max() < 30e-9 < 300e-9 < step.max()
    assert smooth[500:].max() < 3e-9  # on the reference again 0.2 s after the re-centring
    z_end = res.piezo_extension_m[0, 500:]
    assert np.abs(z_end - params['control.micro.centre_m']).max() < 50e-9


def test_a_negative_recentring_time_is_refused(params):
    from smc_stewart.core.dual_stage import make_limb_controller
    from smc_stewart.core.params import ConfigError

    with pytest.raises(ConfigError, match=r'control\.micro\.recentre_s.*-0\.1'):
        make_limb_controller({**params, 'control.micro.recentre_s': -0.1}, 1, TS, 'dual_stage')
