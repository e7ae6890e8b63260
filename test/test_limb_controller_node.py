"""The limb controller node's per-sample logic in one process: hold detection and restarts."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.ros

REFERENCE = (1e-6, 0.0)  # limb elongation (m), rate (m/s)


@pytest.fixture
def controller():
    import rclpy

    from smc_stewart.nodes.limb_controller import LimbControllerNode

    rclpy.init()
    node = LimbControllerNode(limb=1)
    sent: list[bytes] = []
    node._cmd_pub = type('Capture', (), {'publish': staticmethod(sent.append)})()
    yield node, sent
    node.destroy_node()
    rclpy.try_shutdown()


def _command(data: bytes) -> tuple[float, float]:
    from smc_stewart.nodes import messages as m

    sample = m.COMMAND_LAYOUTS[1].decode(data)
    return float(sample.effort[0]), float(sample.effort[1])


def _fresh_law_command(node, applied, macro_m, tip_m) -> tuple[float, float]:
    """What a law restarted at this sample commands (the bumpless restart)."""
    law = node._law
    law.reset(
        current_a=applied[0], voltage_v=applied[1], macro_position_m=macro_m, tip_position_m=tip_m
    )
    current, voltage = law.step(
        np.array([REFERENCE[0]]), np.array([REFERENCE[1]]), np.array([macro_m]), np.array([tip_m])
    )
    return float(current[0]), float(voltage[0])


def test_a_sustained_hold_restarts_the_law_periodically_and_echoes_the_hold(controller):
    from smc_stewart.nodes.limb_controller import HOLD_RESTART_SAMPLES

    node, sent = controller
    stamp = [0]

    def sample(applied, macro_m=0.0, tip_m=2e-9):
        stamp[0] += 1_000_000
        node._compute((stamp[0], macro_m, tip_m, *applied), REFERENCE)
        return _command(sent[-1])

    # Start: nothing applied yet (a one-sample hold): restart, then the law runs.
    first = sample((0.0, 0.0))
    assert node._restarts == 1
    second = sample(first)
    assert node._restarts == 1 and node._steps == 2
    # A hold of 2.5 restart periods: restarts on its first sample and every
    # HOLD_RESTART_SAMPLES-th; the samples in between answer with the outputs in force.
    hold = (0.0, second[1])
    commands = [sample(hold, macro_m=1e-9 * k) for k in range(int(2.5 * HOLD_RESTART_SAMPLES))]
    restarted = [k for k, c in enumerate(commands) if c != hold]
    assert restarted == list(range(0, len(commands), HOLD_RESTART_SAMPLES))
    assert node._restarts == 1 + len(restarted)
    assert node._hold_echoes == len(commands) - len(restarted)
    # Re-enabled while it echoed: the echo is applied (indistinguishable from the hold), so
    # the law does not step on top of it; the next restart starts from it, bumpless.
    index = len(commands)
    while index % HOLD_RESTART_SAMPLES:
        assert sample(hold) == hold
        index += 1
    restarts = node._restarts
    law_command = sample(hold, macro_m=3e-9, tip_m=4e-9)
    assert node._restarts == restarts + 1
    # Then the law's command is applied and it runs on, without restarting again.
    for _ in range(5):
        law_command = sample(law_command)
    assert node._restarts == restarts + 1
    assert law_command != hold


def test_a_restart_commands_what_a_freshly_restarted_law_does(controller):
    import copy

    node, sent = controller
    node._compute((1_000_000, 5e-9, 7e-9, 0.0, 20.0), REFERENCE)  # start: a restart
    node._compute((2_000_000, 5e-9, 7e-9, *_command(sent[-1])), REFERENCE)  # applied: a step
    assert node._restarts == 1
    twin = copy.copy(node)
    twin._law = copy.deepcopy(node._law)
    expected = _fresh_law_command(twin, (0.0, 20.0), 6e-9, 9e-9)
    node._compute((3_000_000, 6e-9, 9e-9, 0.0, 20.0), REFERENCE)  # held: not the law's outputs
    assert _command(sent[-1]) == expected


def _state(stamp_ns: int) -> bytes:
    from smc_stewart.nodes import messages as m

    values = np.zeros((m.N_LIMBS, 2))
    values[:, 1] = 2e-9  # tip
    return m.STATE_LAYOUT.encode(stamp_ns, position=values.ravel(), effort=np.zeros(12))


def test_stale_samples_are_dropped_and_a_sustained_run_of_them_is_reported(controller):
    """Real time: a sample older than stale_sample_periods on arrival is not answered (its
    command would act on the past); when every sample arrives that late the controller sends
    nothing at all, so it says so once a second of samples, naming the limb and the age."""
    node, sent = controller
    warnings: list[str] = []
    node.get_logger = lambda: type('Log', (), {'warning': staticmethod(warnings.append)})()
    node._on_reference(_reference(0))
    rate = node._stale_warn_every  # samples per second at the loop rate (1 kHz)
    for _ in range(2 * rate):
        node._on_state(_state(node.get_clock().now().nanoseconds - 10_000_000))  # 10 ms old
    assert sent == []  # none of them answered
    assert node._stale_samples == 2 * rate
    assert len(warnings) == 2
    assert 'limb 1:' in warnings[0] and f'{rate} state samples in a row' in warnings[0]
    assert 'older than stale_sample_periods (2 ms; this one 10.' in warnings[0]
    # A fresh sample is answered and the run starts over.
    node._on_state(_state(node.get_clock().now().nanoseconds))
    assert len(sent) == 1 and node._stale_in_a_row == 0


def _reference(stamp_ns: int) -> bytes:
    from smc_stewart.nodes import messages as m

    return m.REFERENCE_LAYOUT.encode(
        stamp_ns, position=np.full(m.N_LIMBS, REFERENCE[0]), velocity=np.zeros(m.N_LIMBS)
    )
