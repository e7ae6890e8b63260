"""Demo figures from stamp-aligned series: RMS/max per run and per move, start-up apart."""

import numpy as np
import pytest

from smc_stewart.bag.tracking_metrics import RunSeries, tracking_metrics
from smc_stewart.experiment import DemoScenario


def _series(error_x_m: np.ndarray) -> RunSeries:
    n = error_x_m.size
    t = np.arange(n) * 1e-3
    ref = np.zeros((n, 3))
    ref[:, 2] = 0.3
    plat = ref.copy()
    plat[:, 0] += error_x_m
    limb_ref = np.zeros((n, 6))
    return RunSeries(t, ref, plat, 'test', t, limb_ref, limb_ref + error_x_m[:, None])


def test_constant_error_gives_equal_rms_and_max():
    m = tracking_metrics(_series(np.full(100, 2e-9)))
    assert m.platform_rms_error_m == pytest.approx(2e-9)
    assert m.platform_max_error_m == pytest.approx(2e-9)
    assert m.limb_rms_error_m == pytest.approx([2e-9] * 6)


def test_startup_transient_is_reported_apart_from_the_run():
    err = np.full(1000, 1e-9)
    err[:50] = 5e-7  # before the first move
    m = tracking_metrics(_series(err), [('move', 0.1, 0.6), ('back', 0.6, 1.0)])
    assert m.startup_max_error_m == pytest.approx(5e-7)
    assert m.platform_max_error_m == pytest.approx(1e-9)
    assert [s['segment'] for s in m.segments] == ['move', 'back']
    assert m.samples == 900


def test_sine_error_rms_is_amplitude_over_root_two():
    t = np.arange(10000) * 1e-3
    m = tracking_metrics(_series(1e-8 * np.sin(2 * np.pi * t)))
    assert m.platform_px_rms_error_m == pytest.approx(1e-8 / np.sqrt(2), rel=1e-3)


def test_demo_scenario_schedules_moves_back_to_back():
    s = DemoScenario((2e-4, 0.0), 1.0, 0.5, 0.2, 0.3, 60.0, 600.0)
    assert [m[0] for m in s.moves()] == [0.2, 1.7]
    assert s.end_s == pytest.approx(3.0)
    assert [seg[0] for seg in s.segments()] == ['0 -> 0.2 mm', '0.2 mm -> 0']
