"""The lockstep wait (core.lockstep.LockstepGate): start-up, silent limbs, the hold's timing.

Times are given, never read: the policy is checked tick by tick, without a clock."""

from __future__ import annotations

import numpy as np
import pytest

from smc_stewart.core.lockstep import STARTUP_SETTLE_S, TIMEOUT_REPORT_EVERY, LockstepGate
from smc_stewart.core.params import ConfigError, load_params
from smc_stewart.core.plant_loop import PlantLoop
from smc_stewart.core.watchdog import WatchdogState

N = 6
TIMEOUT_S = 0.5
STARTUP_S = 10.0
ALL = [True] * N


def _gate(**kwargs) -> LockstepGate:
    return LockstepGate(N, TIMEOUT_S, STARTUP_S, **kwargs)


def _started(now_s: float = 0.0) -> LockstepGate:
    gate = _gate(settle_s=0.0)
    gate.request_start(now_s)
    assert gate.check_start(now_s, ALL).due
    gate.tick_started(now_s)
    return gate


class FakeBackend:
    """Enough of a back-end for PlantLoop: nothing moves."""

    n_limbs = N

    def __init__(self) -> None:
        self.applied_current_a = np.zeros(N)
        self.applied_voltage_v = np.zeros(N)

    def advance(self) -> None:
        pass

    def read(self):
        return np.zeros(N), np.zeros(N)

    def apply(self, current_a, voltage_v) -> None:
        self.applied_current_a = np.array(current_a)

    def hold(self) -> None:
        self.applied_current_a = np.zeros(N)

    def check_faults(self) -> str:
        return ''


# ---- start-up ----------------------------------------------------------------------------


def test_the_first_tick_waits_for_every_controller_and_says_so_once():
    gate = _gate()
    assert not gate.starting
    gate.request_start(0.0)
    assert gate.starting
    first = gate.check_start(0.0, [False] * N)
    assert not first.due and first.missing == (1, 2, 3, 4, 5, 6)
    assert first.info.startswith('waiting for limb controllers [1, 2, 3, 4, 5, 6]')
    assert f'at most {STARTUP_S:g} s' in first.info
    # Later polls: still waiting, nothing more to say (not a line per poll).
    for k in range(1, 100):
        check = gate.check_start(k * 0.02, [True, True, False, True, True, True])
        assert not check.due and check.missing == (3,) and not check.info and not check.warning
    # All there: the first tick comes once they have been there for the settle time.
    t = 5.0
    assert not gate.check_start(t, ALL).due
    started = gate.check_start(t + STARTUP_SETTLE_S + 1e-9, ALL)
    assert started.due and started.missing == () and not started.warning
    assert 'every limb controller is there after 5.1 s' in started.info
    assert not gate.starting and not gate.silent


def test_a_controller_that_goes_again_during_the_settle_time_is_waited_for():
    gate = _gate()
    gate.request_start(0.0)
    assert not gate.check_start(0.00, ALL).due
    assert not gate.check_start(0.03, [False] + [True] * 5).due
    assert not gate.check_start(0.04, ALL).due  # the settle time counts again from here
    assert gate.check_start(0.04 + STARTUP_SETTLE_S + 1e-9, ALL).due


def test_controllers_already_there_start_the_clock_without_a_waiting_line():
    gate = _gate()
    gate.request_start(1.0)
    gate.check_start(1.0, ALL)
    started = gate.check_start(1.0 + STARTUP_SETTLE_S + 1e-9, ALL)
    assert started.due and not started.info and not started.warning


def test_the_start_up_wait_is_bounded_and_names_the_missing_limbs():
    gate = _gate()
    gate.request_start(0.0)
    present = [True, True, True, False, True, False]
    assert not gate.check_start(STARTUP_S - 0.01, present).due
    check = gate.check_start(STARTUP_S, present)
    assert check.due and check.missing == (4, 6)
    assert check.warning.startswith(f'no controller for limb(s) [4, 6] after {STARTUP_S:g} s')
    # The first tick does not wait for them either; they are waited for once they send.
    gate.tick_started(STARTUP_S)
    assert gate.silent == {4, 6}
    assert gate.complete([4, 6])
    gate.answered(4)
    assert not gate.complete([4, 6])


def test_no_start_before_it_is_asked_for():
    gate = _gate()  # lockstep.autostart false and /bridge/start not called yet
    assert not gate.check_start(100.0, ALL).due
    assert not gate.starting


@pytest.mark.parametrize(
    ('timeout_s', 'startup_s', 'settle_s'), [(0.0, 1.0, 0.0), (0.5, -1.0, 0.0), (0.5, 1.0, -0.1)]
)
def test_bad_bounds_are_refused(timeout_s, startup_s, settle_s):
    with pytest.raises(ValueError, match='must be'):
        LockstepGate(N, timeout_s, startup_s, settle_s)


def test_from_params_reads_the_shipped_defaults_and_refuses_a_bad_value():
    params = load_params(('bridge',))
    gate = LockstepGate.from_params(params, N)
    assert gate.timeout_s == params['lockstep.timeout_s']
    assert gate.startup_timeout_s == params['lockstep.startup_timeout_s']
    with pytest.raises(ConfigError, match='lockstep.startup_timeout_s'):
        LockstepGate.from_params({**params, 'lockstep.startup_timeout_s': -1.0}, N)


# ---- every tick --------------------------------------------------------------------------


def test_every_limb_answering_in_time_never_times_out():
    gate = _started()
    for k in range(1000):
        now = k * 0.001
        gate.tick_started(now)
        assert gate.overdue(now + 0.4, k, [1, 2, 3, 4, 5, 6]) is None  # within the timeout
        assert not gate.complete([2])
        for limb in range(1, N + 1):
            gate.answered(limb)
        assert gate.complete([])
    assert gate.timeouts == 0 and not gate.silent


def test_a_limb_that_timed_out_is_not_waited_for_until_it_sends_again():
    gate = _started()
    timeout = gate.overdue(TIMEOUT_S, 0, [3])
    assert timeout is not None and timeout.silent == (3,)
    assert 'lockstep tick 0: no command from limb(s) [3] within 0.5 s' in timeout.warning
    assert 'advancing without them' in timeout.warning
    assert gate.silent == {3} and gate.timeouts == 1
    # The next tick: complete as soon as the others answered, and never overdue for limb 3.
    gate.tick_started(TIMEOUT_S)
    assert not gate.complete([3, 5])
    assert gate.complete([3])
    assert gate.overdue(TIMEOUT_S + 0.001, 1, [3]) == timeout.__class__(())
    # A limb still waited for times out on its own, named alone.
    late = gate.overdue(2 * TIMEOUT_S, 1, [3, 5])
    assert late is not None and late.silent == (5,) and '[5]' in late.warning
    # Limb 3 sends again: waited for again (and timed out again, the full wait).
    gate.answered(3)
    gate.tick_started(3.0)
    assert not gate.complete([3])
    assert gate.overdue(3.0 + TIMEOUT_S / 2, 2, [3]) is None
    again = gate.overdue(3.0 + TIMEOUT_S, 2, [3])
    assert again is not None and again.silent == (3,)
    assert again.warning == ''  # named before: not on every timeout of a flapping limb


def test_a_flapping_limb_is_reported_again_every_hundredth_timeout():
    gate = _started()
    warnings = []
    for k in range(2 * TIMEOUT_REPORT_EVERY):
        gate.tick_started(float(k))
        warnings.append(gate.overdue(k + TIMEOUT_S, k, [2]).warning)
        gate.answered(2)  # its late command arrives: waited for again
    said = [k + 1 for k, text in enumerate(warnings) if text]
    assert said == [1, TIMEOUT_REPORT_EVERY, 2 * TIMEOUT_REPORT_EVERY]


def test_with_every_limb_silent_a_tick_is_due_at_once():
    gate = _started()
    assert gate.overdue(TIMEOUT_S, 0, [1, 2, 3, 4, 5, 6]).silent == (1, 2, 3, 4, 5, 6)
    gate.tick_started(TIMEOUT_S)
    due = gate.overdue(TIMEOUT_S, 1, [1, 2, 3, 4, 5, 6])
    assert due is not None and due.silent == () and due.warning == ''
    assert gate.timeouts == 1


def _lockstep_run(gate: LockstepGate, stale_limit: int, dead: int, dead_from: int, poll_s: float):
    """Simulate the bridge's lockstep loop on a wall clock of its own: every live limb
    answers each sample 1 ms after it, ``dead`` stops answering from tick ``dead_from``; the
    node polls every ``poll_s``. Returns (tick, wall time) at the hold, and the hold's reason."""
    loop = PlantLoop(FakeBackend(), stale_limit, period_ns=1_000_000)
    now = 0.0

    def advance():
        loop.advance()
        loop.sample(loop.tick * 1_000_000)
        transition = loop.apply()
        gate.tick_started(now)
        return transition

    advance()
    while True:
        k = loop.tick
        now += 0.001
        for index in range(N):
            if index + 1 == dead and k >= dead_from:
                continue
            loop.command(index, k * 1_000_000, 0.1, 1.0)
            gate.answered(index + 1)
        if loop.all_commanded or gate.complete(loop.missing()):
            transition = advance()
        else:
            while gate.overdue(now, k, loop.missing()) is None:
                now += poll_s
            transition = advance()
        if transition is not None and transition.after == WatchdogState.HOLDING:
            return loop.tick, now, transition.reason
        assert loop.tick < 10_000, 'no hold'


@pytest.mark.parametrize('stale_limit', [5, 20])
def test_a_dead_controller_holds_after_stale_limit_ticks_and_about_one_timeout(stale_limit):
    gate = _started()
    tick, wall_s, reason = _lockstep_run(gate, stale_limit, dead=3, dead_from=100, poll_s=0.02)
    # Limb 3's last command answers tick 99: the hold comes when it is stale_limit + 1
    # periods old, one timeout (and one poll) after it fell silent, not stale_limit timeouts.
    assert tick == 100 + stale_limit + 1
    assert wall_s < 100 * 0.001 + TIMEOUT_S + 0.02 + (stale_limit + 2) * 0.001 + 1e-9
    assert f'limb 3 ({stale_limit + 1} periods)' in reason
    assert gate.timeouts == 1 and gate.silent == {3}
