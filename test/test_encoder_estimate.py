"""The nut position between encoder counts (core.encoder_estimate)."""

from __future__ import annotations

import numpy as np
import pytest

from smc_stewart.core.encoder_estimate import EncoderIntervalEstimate, TipAidedNutEstimate

Q = 16.5e-9


def test_a_consistent_prediction_passes_and_an_inconsistent_one_is_pulled_to_the_count():
    est = EncoderIntervalEstimate(Q, 3)
    assert est.reset([0.0, Q, 2 * Q]) == pytest.approx([0.5 * Q, 1.5 * Q, 2.5 * Q])
    out = est.update(np.array([0.0, 0.0, 0.0]), np.array([0.3 * Q, -0.2 * Q, 1.7 * Q]))
    assert out == pytest.approx([0.3 * Q, 0.0, Q])  # inside; below the count; above it


def test_a_slow_nut_is_followed_well_within_one_count():
    """A nut creeping at 3 counts/s, predicted with a 20 % velocity error."""
    ts, n = 1e-3, 3000
    true = 3 * Q * np.arange(n) * ts + 0.37 * Q
    reading = np.floor(true / Q) * Q
    est = EncoderIntervalEstimate(Q, 1)
    est.reset(reading[:1])
    errors = []
    for k in range(1, n):
        predicted = est.position_m + 0.8 * 3 * Q * ts  # the model's (wrong) velocity
        errors.append(est.update(reading[k : k + 1], predicted)[0] - true[k])
    errors = np.array(errors[100:])
    raw_error = (reading - true)[101:]
    assert np.all(np.abs(errors) <= Q)
    assert np.sqrt(np.mean(errors**2)) < 0.5 * np.sqrt(np.mean((raw_error + 0.5 * Q) ** 2))


def test_the_resolution_must_be_positive():
    with pytest.raises(ValueError, match='positive'):
        EncoderIntervalEstimate(0.0, 6)


def _piezo_model():
    from smc_stewart.core.limb_config import LimbControlConfig
    from smc_stewart.core.params import load_params

    return LimbControlConfig.from_params(load_params(('system', 'limb'))).micro_model


def _tip_aided_run(true_nut, volts, offset_m, ts=1e-3, drift=1e-8, margin=1e-9):
    """Feed a TipAidedNutEstimate a plant whose piezo is the nominal model plus ``offset_m``."""
    model = _piezo_model()
    ad, bd = model.discretise(ts)
    state = np.array([model.static_gain_m_per_input() * volts[0], 0.0])
    est = TipAidedNutEstimate(Q, 1, model, ts, drift, margin)
    reading = np.floor(true_nut / Q) * Q
    est.reset(reading[:1], volts[:1], true_nut[:1] + state[0] + offset_m[0])
    out = np.empty(len(true_nut))
    out[0] = est.position_m[0]
    for k in range(1, len(true_nut)):
        state = ad @ state + bd * model.input_gain * volts[k - 1]
        tip = true_nut[k] + state[0] + offset_m[k]
        out[k] = est.update(reading[k : k + 1], np.array([tip]), volts[k - 1 : k])[0]
    return out, reading


def test_the_tip_aided_estimate_is_pinned_by_the_first_count_crossings():
    """A nut moving 3 counts/s under a piezo with an unknown 40 nm model offset and a varying
    voltage: once it has crossed counts, the estimate is within the tip margin (1 nm) plus
    what the allowed offset drift (1e-8 m/s) opens up between two crossings (0.33 s)."""
    ts, n = 1e-3, 3000
    t = np.arange(n) * ts
    true = 3 * Q * t + 0.37 * Q
    volts = 38.0 + 0.05 * np.sin(2 * np.pi * 3 * t)
    estimate, reading = _tip_aided_run(true, volts, np.full(n, 40e-9))
    error = (estimate - true)[1000:]
    assert np.all(estimate >= reading - 1e-15) and np.all(estimate <= reading + Q + 1e-15)
    assert np.abs(error).max() < 1e-9 + 0.5 * 1e-8 * (1 / 3)
    assert np.sqrt(np.mean(error**2)) < 0.05 * Q


def test_between_counts_the_tip_aided_estimate_follows_creep():
    """The nut creeps 0.4 count without crossing one: the count says nothing, the tip does."""
    ts, n = 1e-3, 450
    t = np.arange(n) * ts
    # one crossing at the start pins the offset: the nut comes from below the count
    true = np.interp(t, [0.0, 0.2, 0.25, 0.45], [-0.5 * Q, 0.1 * Q, 0.1 * Q, 0.5 * Q])
    estimate, reading = _tip_aided_run(true, np.full(n, 38.0), np.full(n, -25e-9))
    assert np.all(reading[200:] == 0.0)
    assert estimate[-1] - estimate[250] == pytest.approx(0.4 * Q, abs=1e-9)
    assert np.abs(estimate - true)[200:].max() < 2e-9


def test_a_sudden_model_offset_is_bounded_by_the_count_and_re_pinned_by_the_next_crossings():
    """A 200 nm step of the piezo's offset (a tip force of 1.6 N on k_p = 8 N/um) at t = 1 s."""
    ts, n = 1e-3, 4000
    t = np.arange(n) * ts
    true = 3 * Q * t + 0.37 * Q
    offset = np.where(t < 1.0, 0.0, 200e-9)
    estimate, reading = _tip_aided_run(true, np.full(n, 38.0), offset)
    assert np.all(estimate >= reading - 1e-15) and np.all(estimate <= reading + Q + 1e-15)
    assert np.abs(estimate - true)[2000:].max() < 1e-9 + 0.5 * 1e-8 * (1 / 3)


def test_the_tip_aided_estimate_refuses_bad_settings():
    model = _piezo_model()
    with pytest.raises(ValueError, match='positive'):
        TipAidedNutEstimate(0.0, 6, model, 1e-3, 1e-8, 1e-9)
    with pytest.raises(ValueError, match='>= 0'):
        TipAidedNutEstimate(Q, 6, model, 1e-3, -1e-8, 1e-9)
