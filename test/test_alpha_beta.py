"""The alpha-beta tracker of the dual-stage feed-forward (core.alpha_beta)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_stewart.core.alpha_beta import AlphaBetaPredictor, alpha_beta_gains

TS = 1e-3


def test_both_error_poles_sit_at_the_bandwidth():
    alpha, beta = alpha_beta_gains(30.0, TS)
    poles = np.roots([1.0, -(2.0 - alpha - beta), 1.0 - alpha])
    assert poles == pytest.approx([math.exp(-2 * math.pi * 30.0 * TS)] * 2, rel=1e-6)


def test_a_ramp_is_predicted_exactly_once_the_transient_has_gone():
    tracker = AlphaBetaPredictor(20.0, TS, 2)
    tracker.reset([1e-9, -3e-9])
    rate = np.array([2e-5, -7e-6])  # m/s
    for k in range(400):
        tracker.update(np.array([1e-9, -3e-9]) + rate * k * TS)
    k_last = 399
    assert tracker.rate == pytest.approx(rate, rel=1e-9)
    ahead = tracker.predict(2 * TS)
    assert ahead == pytest.approx(np.array([1e-9, -3e-9]) + rate * (k_last + 2) * TS, abs=1e-18)


def test_white_noise_is_attenuated_the_more_the_lower_the_bandwidth():
    rng = np.random.default_rng(1)
    noise = rng.normal(0.0, 1e-9, (4000, 1))
    spread = {}
    for hz in (10.0, 30.0, 100.0):
        tracker = AlphaBetaPredictor(hz, TS, 1)
        out = [tracker.update(x).copy() for x in noise]
        spread[hz] = float(np.std(np.array(out[500:])))
    assert spread[10.0] < spread[30.0] < spread[100.0] < 1e-9
    assert spread[30.0] < 0.5e-9


def test_a_change_of_slope_is_followed_within_about_one_over_the_bandwidth():
    hz = 30.0
    tracker = AlphaBetaPredictor(hz, TS, 1)
    t = np.arange(1000) * TS
    signal = np.where(t < 0.5, 0.0, 1e-5 * (t - 0.5))  # a ramp starts at 0.5 s
    errors = np.array([tracker.update(np.array([x]))[0] - x for x in signal])
    settle = int(round(0.5 / TS)) + int(round(2.5 / hz / TS))
    assert np.abs(errors[settle:]).max() < 0.05 * np.abs(errors).max()


@pytest.mark.parametrize('hz', [0.0, -5.0, float('nan')])
def test_the_bandwidth_must_be_positive(hz):
    with pytest.raises(ValueError, match='positive'):
        AlphaBetaPredictor(hz, TS, 6)
