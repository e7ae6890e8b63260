"""The CiA 402 state machine tables: every numbered transition, both sides of the bus."""

import pytest

from smc_stewart.hardware import cia402
from smc_stewart.hardware.cia402 import (
    FAULT,
    FAULT_REACTION_ACTIVE,
    NOT_READY,
    OPERATION_ENABLED,
    QUICK_STOP_ACTIVE,
    STATES,
    SWITCH_ON_DISABLED,
    TRANSITIONS,
    Cia402Error,
    decode_statusword,
    drive_transition,
    next_controlword,
)

COMMANDED = [(k, v) for k, v in TRANSITIONS.items() if v[0] is not None]


@pytest.mark.parametrize('state', STATES)
def test_statusword_of_each_state_decodes_to_that_state(state):
    assert decode_statusword(cia402.statusword_of(state)) == state


@pytest.mark.parametrize('state', STATES)
def test_decoding_ignores_the_bits_outside_the_state_mask(state):
    noisy = cia402.statusword_of(state) | 0x0200 | 0x0400  # remote, target reached
    assert decode_statusword(noisy) == state


def test_statusword_matching_no_state_is_refused():
    with pytest.raises(Cia402Error, match='0x0001 matches no CiA 402 state'):
        decode_statusword(0x0001)


@pytest.mark.parametrize(
    ('edge', 'command'), COMMANDED, ids=[f'transition_{v[1]}' for _, v in COMMANDED]
)
def test_drive_makes_each_commanded_transition(edge, command):
    (start, end), (controlword, number) = edge, command
    assert drive_transition(start, controlword, previous_controlword=0) == (end, number)


@pytest.mark.parametrize(
    ('edge', 'command'), COMMANDED, ids=[f'transition_{v[1]}' for _, v in COMMANDED]
)
def test_master_picks_the_direct_transition_when_there_is_one(edge, command):
    start, end = edge
    assert next_controlword(start, end) == command


def test_every_standard_transition_number_is_in_the_table():
    numbers = sorted(number for _, number in TRANSITIONS.values())
    assert numbers == [n for n in range(1, 17) if n != 13]  # 13: any state on a drive fault


@pytest.mark.parametrize('start', STATES)
def test_master_walk_reaches_operation_enabled_one_transition_per_step(start):
    state, previous, steps = start, 0, 0
    while state != OPERATION_ENABLED:
        controlword, number = next_controlword(state)
        if controlword is None:  # automatic transition (1 or 14): the drive makes it
            state = next(end for (s, end), (_, n) in TRANSITIONS.items() if n == number)
        else:
            new, made = drive_transition(state, controlword, previous)
            assert made == number
            state, previous = new, controlword
        steps += 1
        assert steps <= 6
    assert next_controlword(state) == (None, 0)


def test_fault_reset_acts_on_the_rising_edge_only():
    assert drive_transition(FAULT, 0x0080, previous_controlword=0x0080) == (FAULT, 0)
    assert drive_transition(FAULT, 0x0080, previous_controlword=0x0000) == (
        SWITCH_ON_DISABLED,
        15,
    )


def test_illegal_command_leaves_the_state_unchanged():
    assert drive_transition(SWITCH_ON_DISABLED, cia402.CW_ENABLE_OPERATION, 0) == (
        SWITCH_ON_DISABLED,
        0,
    )


def test_drive_ignores_commands_during_fault_reaction_and_initialisation():
    for state in (FAULT_REACTION_ACTIVE, NOT_READY):
        assert drive_transition(state, cia402.CW_ENABLE_OPERATION, 0) == (state, 0)


def test_quick_stop_then_back_to_operation():
    state, n = drive_transition(OPERATION_ENABLED, cia402.CW_QUICK_STOP, 0x000F)
    assert (state, n) == (QUICK_STOP_ACTIVE, 11)
    assert next_controlword(QUICK_STOP_ACTIVE) == (cia402.CW_ENABLE_OPERATION, 16)


def test_lower_target_goes_through_switch_on_disabled():
    assert next_controlword(QUICK_STOP_ACTIVE, cia402.READY_TO_SWITCH_ON) == (
        cia402.CW_DISABLE_VOLTAGE,
        12,
    )


@pytest.mark.parametrize('target', [FAULT, FAULT_REACTION_ACTIVE, NOT_READY])
def test_uncommandable_target_is_refused(target):
    with pytest.raises(Cia402Error, match='cannot be commanded'):
        next_controlword(SWITCH_ON_DISABLED, target)


def test_unknown_state_is_refused():
    with pytest.raises(Cia402Error, match="unknown CiA 402 state 'RUNNING'"):
        next_controlword('RUNNING')


def test_unknown_target_is_refused():
    with pytest.raises(Cia402Error, match="unknown CiA 402 state 'FLYING'"):
        next_controlword(SWITCH_ON_DISABLED, 'FLYING')
