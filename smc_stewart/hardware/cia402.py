"""The CiA 402 (IEC 61800-7-201) power drive state machine, as data.

Both sides of the bus use these tables: the back-end (master) decodes the statusword
(0x6041) and picks the controlword (0x6040) of the one legal transition towards its target
(:func:`next_controlword`, one transition per call, never blocking), and the drive simulator
applies a received controlword to its state (:func:`drive_transition`). The layout follows
``canopen.profiles.p402.State402``: controlword commands ``CW_*``, each state's statusword
``(mask, value)``, and the transition table keyed ``(from, to)`` with the standard's
transition number on every row.

States (statusword bits 0-3, 5, 6: ready to switch on, switched on, operation enabled,
fault, quick stop, switch on disabled)::

    START -0-> NOT READY TO SWITCH ON -1-> SWITCH ON DISABLED <-2/7-> READY TO SWITCH ON
    READY TO SWITCH ON <-3/6-> SWITCHED ON <-4/5-> OPERATION ENABLED
    OPERATION ENABLED -11-> QUICK STOP ACTIVE -16-> OPERATION ENABLED, -12-> SWITCH ON DISABLED
    any -13-> FAULT REACTION ACTIVE -14-> FAULT -15 (fault reset)-> SWITCH ON DISABLED
"""

from __future__ import annotations

__all__ = [
    'CW_DISABLE_VOLTAGE',
    'CW_ENABLE_OPERATION',
    'CW_FAULT_RESET',
    'CW_QUICK_STOP',
    'CW_SHUTDOWN',
    'CW_SWITCH_ON',
    'STATES',
    'STATUSWORD',
    'SW_MASKS',
    'TRANSITIONS',
    'NEXT_STATE',
    'Cia402Error',
    'decode_statusword',
    'drive_transition',
    'next_controlword',
    'statusword_of',
]

# Controlword 0x6040 commands (bits 0 switch on, 1 enable voltage, 2 quick stop (low active),
# 3 enable operation, 7 fault reset (rising edge)).
CW_DISABLE_VOLTAGE = 0x0000
CW_QUICK_STOP = 0x0002
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_FAULT_RESET = 0x0080

NOT_READY = 'NOT READY TO SWITCH ON'
SWITCH_ON_DISABLED = 'SWITCH ON DISABLED'
READY_TO_SWITCH_ON = 'READY TO SWITCH ON'
SWITCHED_ON = 'SWITCHED ON'
OPERATION_ENABLED = 'OPERATION ENABLED'
QUICK_STOP_ACTIVE = 'QUICK STOP ACTIVE'
FAULT_REACTION_ACTIVE = 'FAULT REACTION ACTIVE'
FAULT = 'FAULT'

STATES = (
    NOT_READY,
    SWITCH_ON_DISABLED,
    READY_TO_SWITCH_ON,
    SWITCHED_ON,
    OPERATION_ENABLED,
    QUICK_STOP_ACTIVE,
    FAULT_REACTION_ACTIVE,
    FAULT,
)

# Statusword 0x6041: (mask, value) identifying each state (CiA 402 Table 30).
SW_MASKS: dict[str, tuple[int, int]] = {
    NOT_READY: (0x4F, 0x00),
    SWITCH_ON_DISABLED: (0x4F, 0x40),
    READY_TO_SWITCH_ON: (0x6F, 0x21),
    SWITCHED_ON: (0x6F, 0x23),
    OPERATION_ENABLED: (0x6F, 0x27),
    QUICK_STOP_ACTIVE: (0x6F, 0x07),
    FAULT_REACTION_ACTIVE: (0x4F, 0x0F),
    FAULT: (0x4F, 0x08),
}

# The statusword a drive reports in each state (bit 4 voltage enabled where the power stage
# has voltage, bit 5 quick stop inactive where it applies).
STATUSWORD: dict[str, int] = {
    NOT_READY: 0x0000,
    SWITCH_ON_DISABLED: 0x0040,
    READY_TO_SWITCH_ON: 0x0031,
    SWITCHED_ON: 0x0033,
    OPERATION_ENABLED: 0x0037,
    QUICK_STOP_ACTIVE: 0x0017,
    FAULT_REACTION_ACTIVE: 0x001F,
    FAULT: 0x0008,
}

# (from, to): (controlword, transition number). Controlword None: automatic (the drive
# makes it by itself, no command); FAULT REACTION ACTIVE is entered on a drive fault only.
TRANSITIONS: dict[tuple[str, str], tuple[int | None, int]] = {
    (NOT_READY, SWITCH_ON_DISABLED): (None, 1),  # automatic after initialisation
    (SWITCH_ON_DISABLED, READY_TO_SWITCH_ON): (CW_SHUTDOWN, 2),
    (READY_TO_SWITCH_ON, SWITCHED_ON): (CW_SWITCH_ON, 3),
    (SWITCHED_ON, OPERATION_ENABLED): (CW_ENABLE_OPERATION, 4),
    (OPERATION_ENABLED, SWITCHED_ON): (CW_SWITCH_ON, 5),  # disable operation
    (SWITCHED_ON, READY_TO_SWITCH_ON): (CW_SHUTDOWN, 6),
    (READY_TO_SWITCH_ON, SWITCH_ON_DISABLED): (CW_DISABLE_VOLTAGE, 7),
    (OPERATION_ENABLED, READY_TO_SWITCH_ON): (CW_SHUTDOWN, 8),
    (OPERATION_ENABLED, SWITCH_ON_DISABLED): (CW_DISABLE_VOLTAGE, 9),
    (SWITCHED_ON, SWITCH_ON_DISABLED): (CW_DISABLE_VOLTAGE, 10),
    (OPERATION_ENABLED, QUICK_STOP_ACTIVE): (CW_QUICK_STOP, 11),
    (QUICK_STOP_ACTIVE, SWITCH_ON_DISABLED): (CW_DISABLE_VOLTAGE, 12),
    (FAULT_REACTION_ACTIVE, FAULT): (None, 14),  # automatic when the reaction is done
    (FAULT, SWITCH_ON_DISABLED): (CW_FAULT_RESET, 15),
    (QUICK_STOP_ACTIVE, OPERATION_ENABLED): (CW_ENABLE_OPERATION, 16),
}

# Next state on the way towards OPERATION ENABLED (the indirect path of p402 NEXTSTATE2ANY).
NEXT_STATE: dict[str, str] = {
    NOT_READY: SWITCH_ON_DISABLED,
    SWITCH_ON_DISABLED: READY_TO_SWITCH_ON,
    READY_TO_SWITCH_ON: SWITCHED_ON,
    SWITCHED_ON: OPERATION_ENABLED,
    QUICK_STOP_ACTIVE: OPERATION_ENABLED,
    FAULT_REACTION_ACTIVE: FAULT,
    FAULT: SWITCH_ON_DISABLED,
}

# Device-side decoding of a received controlword (CiA 402 Table 28): (mask, value, command).
# Checked in order; fault reset is edge-triggered and handled separately.
_CW_DECODE: tuple[tuple[int, int, str], ...] = (
    (0x0082, 0x0000, 'disable voltage'),
    (0x0086, 0x0002, 'quick stop'),
    (0x0087, 0x0006, 'shutdown'),
    (0x008F, 0x0007, 'switch on'),
    (0x008F, 0x000F, 'enable operation'),
)

# Device side: (state, command) -> (new state, transition number).
_DEVICE_TABLE: dict[tuple[str, str], tuple[str, int]] = {
    (SWITCH_ON_DISABLED, 'shutdown'): (READY_TO_SWITCH_ON, 2),
    (READY_TO_SWITCH_ON, 'switch on'): (SWITCHED_ON, 3),
    (READY_TO_SWITCH_ON, 'enable operation'): (SWITCHED_ON, 3),  # 3 then 4 on the next cycle
    (SWITCHED_ON, 'enable operation'): (OPERATION_ENABLED, 4),
    (OPERATION_ENABLED, 'switch on'): (SWITCHED_ON, 5),
    (SWITCHED_ON, 'shutdown'): (READY_TO_SWITCH_ON, 6),
    (READY_TO_SWITCH_ON, 'disable voltage'): (SWITCH_ON_DISABLED, 7),
    (READY_TO_SWITCH_ON, 'quick stop'): (SWITCH_ON_DISABLED, 7),
    (OPERATION_ENABLED, 'shutdown'): (READY_TO_SWITCH_ON, 8),
    (OPERATION_ENABLED, 'disable voltage'): (SWITCH_ON_DISABLED, 9),
    (SWITCHED_ON, 'disable voltage'): (SWITCH_ON_DISABLED, 10),
    (SWITCHED_ON, 'quick stop'): (SWITCH_ON_DISABLED, 10),
    (OPERATION_ENABLED, 'quick stop'): (QUICK_STOP_ACTIVE, 11),
    (QUICK_STOP_ACTIVE, 'disable voltage'): (SWITCH_ON_DISABLED, 12),
    (QUICK_STOP_ACTIVE, 'enable operation'): (OPERATION_ENABLED, 16),
}


class Cia402Error(ValueError):
    """A statusword that decodes to no state, or an uncommandable target."""


def decode_statusword(statusword: int) -> str:
    """The CiA 402 state a statusword (0x6041) reports.

    Raises
    ------
    Cia402Error
        If no state's ``(mask, value)`` matches (the drive reports nonsense).
    """
    for state, (mask, value) in SW_MASKS.items():
        if statusword & mask == value:
            return state
    raise Cia402Error(f'statusword 0x{statusword:04X} matches no CiA 402 state')


def statusword_of(state: str) -> int:
    """The statusword a drive in ``state`` reports (device side)."""
    return STATUSWORD[state]


def next_controlword(state: str, target: str = OPERATION_ENABLED) -> tuple[int | None, int]:
    """The controlword of the one transition from ``state`` towards ``target``.

    Returns ``(controlword, transition_number)``; ``(None, 0)`` when already there, and
    ``(None, n)`` when the next transition is automatic (the drive makes it by itself). A
    direct transition is used when the table has one, otherwise the path towards
    OPERATION ENABLED (:data:`NEXT_STATE`), or towards SWITCH ON DISABLED for lower targets.

    Raises
    ------
    Cia402Error
        For an unknown state or a target that cannot be commanded (FAULT, FAULT REACTION
        ACTIVE, NOT READY TO SWITCH ON).
    """
    if state not in SW_MASKS:
        raise Cia402Error(f'unknown CiA 402 state {state!r}')
    if target in (FAULT, FAULT_REACTION_ACTIVE, NOT_READY):
        raise Cia402Error(f'CiA 402 state {target!r} cannot be commanded')
    if target not in SW_MASKS:
        raise Cia402Error(f'unknown CiA 402 state {target!r}')
    if state == target:
        return None, 0
    direct = TRANSITIONS.get((state, target))
    if direct is not None:
        return direct
    if target == OPERATION_ENABLED or state in (NOT_READY, FAULT, FAULT_REACTION_ACTIVE):
        step = NEXT_STATE[state]
    elif target == QUICK_STOP_ACTIVE:
        step = NEXT_STATE[state]  # only reachable from OPERATION ENABLED
    else:
        step = SWITCH_ON_DISABLED if state != SWITCH_ON_DISABLED else NEXT_STATE[state]
    return TRANSITIONS[(state, step)]


def drive_transition(state: str, controlword: int, previous_controlword: int) -> tuple[str, int]:
    """Device side: the state after a controlword is received, and the transition number.

    The fault reset (bit 7) acts on its rising edge only (transition 15 from FAULT). A
    command that is not legal in ``state`` leaves it unchanged (transition 0). The
    automatic transitions 1 and 14 are the drive's own business (see the simulator).
    """
    if state == FAULT:
        rising = controlword & CW_FAULT_RESET and not previous_controlword & CW_FAULT_RESET
        return (SWITCH_ON_DISABLED, 15) if rising else (FAULT, 0)
    if state in (NOT_READY, FAULT_REACTION_ACTIVE):
        return state, 0
    for mask, value, command in _CW_DECODE:
        if controlword & mask == value:
            return _DEVICE_TABLE.get((state, command), (state, 0))
    return state, 0
