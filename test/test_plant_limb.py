"""LuGre friction, ball-screw drive, sensors, the coupled limb and the platform load."""

from __future__ import annotations

import numpy as np
import pytest

from smc_stewart.core.ball_screw import BallScrewParams
from smc_stewart.core.dual_stage_limb import DualStageLimbPlant
from smc_stewart.core.lugre import LuGreParams, lugre_force, lugre_substep, steady_state_friction
from smc_stewart.core.params import ConfigError, config_dir, load_params
from smc_stewart.core.platform_load import holding_wrench, limb_forces_from_wrench


@pytest.fixture
def params():
    return load_params(('system', 'limb'))


def _slide(lp: LuGreParams, mass: float, force: np.ndarray, seconds: float, h=2.5e-4):
    v = np.zeros(force.size)
    z = np.zeros(force.size)
    rate = np.zeros(force.size)
    x = np.zeros(force.size)
    for _ in range(int(seconds / h)):
        v, z, rate = lugre_substep(lp, mass, v, z, rate, force, h)
        x = x + h * v
    return x, v, z, rate


def test_lugre_steady_sliding_follows_the_stribeck_curve(params):
    lp = LuGreParams.from_params(params)
    force = np.array([60.0, 150.0])
    _x, v, z, rate = _slide(lp, 1.0, force, 2.0)
    assert np.all(v > 0.0)
    assert steady_state_friction(lp, v) == pytest.approx(force, rel=1e-3)
    assert lugre_force(lp, v, z, rate) == pytest.approx(force, rel=1e-3)


def test_lugre_force_below_break_away_only_deflects_the_bristles(params):
    lp = LuGreParams.from_params(params)
    x, v, _z, _rate = _slide(lp, 1387.0, np.array([0.5 * lp.coulomb_n]), 1.0)
    assert abs(x[0]) < lp.static_n / lp.sigma0_n_per_m  # pre-sliding, micrometres
    assert abs(v[0]) < 1e-6


def test_lugre_bristle_update_is_stable_at_a_long_step(params):
    lp = LuGreParams.from_params(params)
    # relaxation rate * h >> 1: backward Euler stays bounded (explicit Euler would blow up)
    v, z, _ = lugre_substep(lp, 1.0, np.array([0.05]), np.zeros(1), np.zeros(1), np.zeros(1), 1e-2)
    assert abs(z[0]) <= lp.static_n / lp.sigma0_n_per_m


def test_static_friction_below_coulomb_is_refused(params):
    params['plant.friction.static_n'] = 10.0
    with pytest.raises(ConfigError, match=r'plant\.friction\.static_n'):
        LuGreParams.from_params(params)


def test_ball_screw_derived_quantities_are_plausible(params):
    bs = BallScrewParams.from_params(params)
    assert bs.encoder_resolution_m == pytest.approx(1e-3 / (29.64 * 2048))
    assert bs.encoder_resolution_m == pytest.approx(16.47e-9, rel=1e-3)
    assert 1000.0 < bs.reflected_mass_kg < 2000.0
    assert bs.force_constant_n_per_a == pytest.approx(0.8 * 0.0134 / bs.travel_per_rad_m)


def test_bad_ball_screw_efficiency_is_refused(params):
    params['plant.ball_screw.efficiency'] = 1.5
    with pytest.raises(ConfigError, match=r'plant\.ball_screw\.efficiency'):
        BallScrewParams.from_params(params)


def test_encoder_quantises_to_whole_counts(params):
    plant = DualStageLimbPlant.from_params(params, n_limbs=2, period_s=1e-3)
    res = plant.screw.encoder_resolution_m
    q = np.array([2.4 * res, -0.3 * res])
    assert plant._sensors.encoder(q) == pytest.approx([2 * res, -1 * res])


def test_default_tip_sensor_resolves_a_nanometre(params):
    params['sensors.tip_noise_std_m'] = 0.0
    plant = DualStageLimbPlant.from_params(params, n_limbs=3, period_s=1e-3)
    tip = plant._sensors.tip(np.array([1.4e-9, 2.6e-9, -1.2e-9]))
    assert tip == pytest.approx([1e-9, 3e-9, -1e-9])


def test_thesis_sensor_preset_has_micrometre_tip_resolution():
    params = load_params(('system', 'limb'), [config_dir() / 'presets' / 'thesis_sensors.yaml'])
    plant = DualStageLimbPlant.from_params(params, n_limbs=1, period_s=1e-3)
    measured = {float(plant._sensors.tip(np.array([3.3e-7]))[0]) for _ in range(50)}
    assert measured <= {0.0, 1e-6}


def test_plant_is_deterministic_for_a_seed(params):
    def run(seed):
        plant = DualStageLimbPlant.from_params(params, n_limbs=6, period_s=1e-3, seed=seed)
        out = []
        for k in range(50):
            plant.step(np.full(6, 0.05), np.full(6, 0.5 * k))
            out.append(plant.measure()[1])
        return np.array(out)

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_sub_stepping_converges(params):
    def final(substeps):
        params['plant.substeps'] = substeps
        plant = DualStageLimbPlant.from_params(params, n_limbs=1, period_s=1e-3)
        for k in range(300):
            plant.step(
                np.array([0.04 * np.sin(0.02 * k)]), np.array([30.0 + 20 * np.sin(0.05 * k)])
            )
        return plant.macro_position_m[0], plant.piezo_extension_m[0]

    ref_q1, ref_z = final(128)
    errors = {n: np.abs(np.subtract(final(n), (ref_q1, ref_z))) for n in (4, 16)}
    assert np.all(errors[16] < errors[4])
    # piezo: exact ZOH + exact hysteresis increments, splitting error only
    assert errors[4][1] < 1e-3 * abs(ref_z)
    # macro: first-order semi-implicit LuGre through stick-slip reversals
    assert errors[4][0] < 0.06 * abs(ref_q1)


def test_current_beyond_the_limit_is_clipped_and_counted(params):
    plant = DualStageLimbPlant.from_params(params, n_limbs=2, period_s=1e-3)
    plant.step(np.array([5.0, 0.1]), np.zeros(2))
    assert plant.applied_current_a.tolist() == [plant.screw.current_limit_a, 0.1]
    assert plant.current_clip_count.tolist() == [1, 0]


def test_end_stop_holds_the_nut_at_half_stroke(params):
    params['plant.ball_screw.stroke_m'] = 2.0e-5  # a tiny stroke so the stop is reached fast
    plant = DualStageLimbPlant.from_params(params, n_limbs=1, period_s=1e-3)
    for _ in range(300):
        plant.step(np.array([0.3]), np.zeros(1))
    assert plant.macro_position_m[0] == pytest.approx(1.0e-5)
    assert plant.end_stop_hits[0] > 0


def test_tip_force_is_carried_by_the_piezo(params):
    plant = DualStageLimbPlant.from_params(params, n_limbs=1, period_s=1e-3)
    for _ in range(100):
        plant.step(np.zeros(1), np.zeros(1), np.array([20.0]))
    # the piezo is compressed; the nut holds the 20 N by friction (below break-away)
    assert plant.piezo_extension_m[0] < -1e-6
    assert abs(plant.macro_position_m[0]) < 2e-6


def test_limb_forces_balance_the_wrench():
    rng = np.random.default_rng(7)
    jac = rng.normal(size=(6, 6)) + 3 * np.eye(6)
    wrench = holding_wrench(2.0, np.array([0.01, 0.0, 0.0]))
    forces = limb_forces_from_wrench(jac, wrench)
    assert jac.T @ forces == pytest.approx(wrench)
    assert wrench[2] == pytest.approx(2.0 * 9.80665)
    assert wrench[4] == pytest.approx(-0.01 * 2.0 * 9.80665)  # My = -x Fz


def test_singular_jacobian_is_refused():
    with pytest.raises(ValueError, match='singular'):
        limb_forces_from_wrench(np.zeros((6, 6)), np.ones(6))


def test_wrong_jacobian_shape_is_refused():
    with pytest.raises(ValueError, match=r'shape \(5, 6\)'):
        limb_forces_from_wrench(np.zeros((5, 6)), np.ones(6))


def test_environment_contact_pushes_back_on_the_tip(params):
    free = DualStageLimbPlant.from_params(params, n_limbs=1, period_s=1e-3)
    params['plant.environment.stiffness_n_per_m'] = 4.0e6  # half the piezo stiffness
    params['plant.environment.contact_m'] = 0.0
    contact = DualStageLimbPlant.from_params(params, n_limbs=1, period_s=1e-3)
    for plant in (free, contact):
        for v in np.linspace(0.0, 50.0, 51):
            plant.step(np.zeros(1), np.array([v]))
    z_free, z_contact = free.piezo_extension_m[0], contact.piezo_extension_m[0]
    assert 0.0 < z_contact < z_free
    # series springs: the environment takes the share K_p / (K_p + K_ext) of the free stroke
    assert z_contact == pytest.approx(z_free * 8.0 / 12.0, rel=0.15)


def test_perturbation_scales_may_differ_per_limb(params):
    nominal = DualStageLimbPlant.from_params(params, n_limbs=2, period_s=1e-3)
    params['plant.perturbation.mass_scale'] = [1.0, 2.0]
    params['plant.perturbation.friction_scale'] = [1.0, 0.5]
    params['plant.perturbation.piezo_gain_scale'] = [1.0, 1.3]
    plant = DualStageLimbPlant.from_params(params, n_limbs=2, period_s=1e-3)
    screw, friction = BallScrewParams.from_params(params), LuGreParams.from_params(params)
    assert plant._mass.tolist() == [screw.reflected_mass_kg, 2.0 * screw.reflected_mass_kg]
    assert plant.friction.coulomb_n.tolist() == [friction.coulomb_n, 0.5 * friction.coulomb_n]
    t_em = nominal.piezo_params.transducer_n_per_v
    assert plant.piezo_params.transducer_n_per_v.tolist() == [t_em, 1.3 * t_em]
    for _ in range(200):
        for p in (nominal, plant):
            p.step(np.full(2, 0.05), np.full(2, 50.0))
    # limb 1 of the nominal-scale plant moves as the nominal one; limb 2 (twice the mass,
    # half the friction, 30 % more piezo gain) differently
    assert plant.macro_position_m[0] == pytest.approx(nominal.macro_position_m[0], rel=1e-9)
    assert plant.piezo_extension_m[0] == pytest.approx(nominal.piezo_extension_m[0], rel=1e-9)
    assert plant.piezo_extension_m[1] > 1.1 * nominal.piezo_extension_m[1]
    assert plant.macro_position_m[1] != pytest.approx(nominal.macro_position_m[1], rel=1e-3)


def test_uniform_perturbation_scales_stay_scalars(params):
    params['plant.perturbation.friction_scale'] = [1.3] * 6
    plant = DualStageLimbPlant.from_params(params, n_limbs=6, period_s=1e-3)
    assert isinstance(plant.friction.coulomb_n, float)
    assert plant.friction.coulomb_n == pytest.approx(1.3 * params['plant.friction.coulomb_n'])


@pytest.mark.parametrize(
    ('key', 'value', 'message'),
    [
        ('mass_scale', [1.0, 1.1, 1.2], 'has 3 values: expected 2'),
        ('friction_scale', [1.0, -0.1], 'must be >= 0.0'),
        ('piezo_gain_scale', [0.0, 1.0], 'must be >= 0.01'),
    ],
)
def test_bad_per_limb_perturbation_is_refused(params, key, value, message):
    params[f'plant.perturbation.{key}'] = value
    with pytest.raises(ConfigError, match=rf'plant\.perturbation\.{key}.*{message}'):
        DualStageLimbPlant.from_params(params, n_limbs=2, period_s=1e-3)


def test_tip_noise_is_one_draw_per_reading_of_the_seeded_generator(params):
    plant = DualStageLimbPlant.from_params(params, n_limbs=3, period_s=1e-3, seed=11)
    rng = np.random.default_rng(11)
    std, res = params['sensors.tip_noise_std_m'], params['sensors.tip_resolution_m']
    tip = np.array([1.0e-6, -2.0e-6, 3.3e-6])
    for _ in range(600):  # more than one block of pre-drawn noise
        expected = np.round((tip + rng.normal(0.0, std, 3)) / res) * res
        assert np.array_equal(plant._sensors.tip(tip), expected)
