"""A limb controller's per-sample policy (core.limb_loop.LimbLoop), without ROS."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from smc_stewart.core.dual_stage import make_limb_controller
from smc_stewart.core.limb_loop import HOLD_RESTART_SAMPLES, LimbLoop, LimbLoopSettings
from smc_stewart.core.params import load_params

REFERENCE = (1e-6, 0.0)  # limb elongation (m), rate (m/s)
PERIOD_NS = 1_000_000
PARAMS = load_params(('system', 'platform', 'limb', 'controller'))


def _settings(**overrides) -> LimbLoopSettings:
    return LimbLoopSettings.from_params({**PARAMS, **overrides})


@pytest.fixture(params=['reference', 'compiled'])
def law(request):
    params = {**PARAMS, 'core.implementation': request.param}
    return make_limb_controller(params, n_limbs=1, period_s=1e-3)


def _fresh_command(law, applied, macro_m, tip_m) -> tuple[float, float]:
    """What a law restarted at this sample commands (the bumpless restart)."""
    twin = copy.deepcopy(law)
    twin.reset(
        current_a=applied[0], voltage_v=applied[1], macro_position_m=macro_m, tip_position_m=tip_m
    )
    current, voltage = twin.step(
        np.array([REFERENCE[0]]), np.array([REFERENCE[1]]), np.array([macro_m]), np.array([tip_m])
    )
    return float(current[0]), float(voltage[0])


class _Samples:
    """Feeds a lockstep loop samples at successive stamps, each with its reference."""

    def __init__(self, loop: LimbLoop) -> None:
        self.loop = loop
        self.stamp = 0

    def __call__(self, applied, macro_m=0.0, tip_m=2e-9):
        self.stamp += PERIOD_NS
        self.loop.on_reference(self.stamp, *REFERENCE, 0)
        command = self.loop.on_sample(self.stamp, macro_m, tip_m, *applied, 0)
        assert command is not None and command.stamp_ns == self.stamp
        return (command.current_a, command.voltage_v)


def test_a_sustained_hold_restarts_the_law_periodically_and_echoes_the_hold(law):
    loop = LimbLoop(law, _settings(), lockstep=True)
    sample = _Samples(loop)
    # Start: nothing applied yet (a one-sample hold): restart, then the law runs.
    first = sample((0.0, 0.0))
    assert loop.restarts == 1
    second = sample(first)
    assert loop.restarts == 1 and loop.steps == 2
    # A hold of 2.5 restart periods: restarts on its first sample and every
    # HOLD_RESTART_SAMPLES-th; the samples in between answer with the outputs in force.
    hold = (0.0, second[1])
    commands = [sample(hold, macro_m=1e-9 * k) for k in range(int(2.5 * HOLD_RESTART_SAMPLES))]
    restarted = [k for k, c in enumerate(commands) if c != hold]
    assert restarted == list(range(0, len(commands), HOLD_RESTART_SAMPLES))
    assert loop.restarts == 1 + len(restarted)
    assert loop.hold_echoes == len(commands) - len(restarted)
    # Re-enabled while it echoed: the echo is applied (indistinguishable from the hold), so
    # the law does not step on top of it; the next restart starts from it, bumpless.
    index = len(commands)
    while index % HOLD_RESTART_SAMPLES:
        assert sample(hold) == hold
        index += 1
    restarts = loop.restarts
    law_command = sample(hold, macro_m=3e-9, tip_m=4e-9)
    assert loop.restarts == restarts + 1
    # Then the law's command is applied and it runs on, without restarting again.
    for _ in range(5):
        law_command = sample(law_command)
    assert loop.restarts == restarts + 1
    assert law_command != hold


def test_a_restart_commands_what_a_freshly_restarted_law_does(law):
    loop = LimbLoop(law, _settings(), lockstep=True)
    sample = _Samples(loop)
    applied = sample((0.0, 20.0), 5e-9, 7e-9)  # start: a restart
    sample(applied, 5e-9, 7e-9)  # applied: a step
    assert loop.restarts == 1
    expected = _fresh_command(law, (0.0, 20.0), 6e-9, 9e-9)
    assert sample((0.0, 20.0), 6e-9, 9e-9) == expected  # held: restart from the hold outputs


def test_lockstep_waits_for_the_reference_of_the_samples_stamp(law):
    loop = LimbLoop(law, _settings(), lockstep=True)
    loop.on_reference(1 * PERIOD_NS, *REFERENCE, 0)
    assert loop.on_sample(2 * PERIOD_NS, 0.0, 2e-9, 0.0, 0.0, 0) is None  # its reference: later
    assert loop.waiting_for_reference
    assert loop.on_reference(3 * PERIOD_NS, *REFERENCE, 0) is None  # not the one it waits for
    command = loop.on_reference(2 * PERIOD_NS, *REFERENCE, 0)
    assert command is not None and command.stamp_ns == 2 * PERIOD_NS
    assert not loop.waiting_for_reference
    # A sample is never answered twice, nor an older one after a newer.
    assert loop.on_sample(2 * PERIOD_NS, 0.0, 2e-9, 0.0, 0.0, 0) is None
    assert loop.on_sample(1 * PERIOD_NS, 0.0, 2e-9, 0.0, 0.0, 0) is None
    assert loop.steps == 1


def test_a_non_finite_reference_is_ignored(law):
    loop = LimbLoop(law, _settings(), lockstep=True)
    assert loop.on_reference(PERIOD_NS, math.nan, 0.0, 0) is None
    assert loop.on_reference(PERIOD_NS, 1e-6, math.inf, 0) is None
    assert loop.on_sample(PERIOD_NS, 0.0, 0.0, 0.0, 0.0, 0) is None  # still waiting for one
    assert loop.waiting_for_reference


def test_real_time_uses_the_newest_reference_and_counts_a_late_one(law):
    loop = LimbLoop(law, _settings(reference_timeout_s=0.05), lockstep=False)
    now = 10_000_000_000
    loop.on_reference(now - 5 * PERIOD_NS, *REFERENCE, now - 5 * PERIOD_NS)
    assert loop.on_sample(now, 0.0, 2e-9, 0.0, 0.0, now) is not None  # the newest reference
    assert loop.stale_reference == 0
    late = now + 100 * PERIOD_NS  # 100 ms after the last reference came
    assert loop.on_sample(late, 0.0, 2e-9, 0.0, 0.0, late) is not None
    assert loop.stale_reference == 1


def test_stale_samples_are_dropped_and_a_sustained_run_of_them_is_reported(law):
    """Real time: a sample older than stale_sample_periods on arrival is not answered (its
    command would act on the past); when every sample arrives that late nothing is sent at
    all, so it is reported once a second of samples, with the threshold and the age."""
    loop = LimbLoop(law, _settings(), lockstep=False)
    now = 10_000_000_000
    loop.on_reference(now, *REFERENCE, now)
    rate = 1000  # samples per second at the loop rate
    warnings = []
    for k in range(2 * rate):
        t = now + k * PERIOD_NS
        assert loop.on_sample(t - 10 * PERIOD_NS, 0.0, 2e-9, 0.0, 0.0, t) is None  # 10 ms old
        if loop.stale_warning:
            warnings.append(loop.stale_warning)
    assert loop.stale_samples == 2 * rate
    assert len(warnings) == 2
    assert f'{rate} state samples in a row' in warnings[0]
    assert 'older than stale_sample_periods (2 ms; this one 10.' in warnings[0]
    # A fresh sample is answered and the run starts over.
    t = now + 2 * rate * PERIOD_NS
    assert loop.on_sample(t, 0.0, 2e-9, 0.0, 0.0, t) is not None
    assert loop.stale_in_a_row == 0 and not loop.stale_warning
