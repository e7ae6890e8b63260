"""The nut position between encoder counts (core.encoder_estimate)."""

from __future__ import annotations

import numpy as np
import pytest

from smc_stewart.core.encoder_estimate import EncoderIntervalEstimate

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
