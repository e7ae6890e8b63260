"""The limb controller node's wiring in one process: decode, call the core loop, encode.

The per-sample policy itself (hold detection, restarts, stale samples, reference matching) is
tested without ROS in test_limb_loop.py.
"""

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
    node = LimbControllerNode(limb=2)
    sent: list[bytes] = []
    node._cmd_pub = type('Capture', (), {'publish': staticmethod(sent.append)})()
    yield node, sent
    node.destroy_node()
    rclpy.try_shutdown()


def _command(data: bytes) -> tuple[int, float, float]:
    from smc_stewart.nodes import messages as m

    sample = m.COMMAND_LAYOUTS[2].decode(data)
    assert sample is not None, 'not a /limb_2/command in the layout'
    return sample.stamp_ns, float(sample.effort[0]), float(sample.effort[1])


def _state(stamp_ns: int, tip_m: float = 2e-9) -> bytes:
    from smc_stewart.nodes import messages as m

    values = np.zeros((m.N_LIMBS, 2))
    values[:, 1] = tip_m
    values[1, 1] = 5e-9  # limb 2's own tip, so the node must pick its limb
    return m.STATE_LAYOUT.encode(stamp_ns, position=values.ravel(), effort=np.zeros(12))


def _reference(stamp_ns: int) -> bytes:
    from smc_stewart.nodes import messages as m

    position = np.full(m.N_LIMBS, 3e-6)
    position[1] = REFERENCE[0]
    return m.REFERENCE_LAYOUT.encode(stamp_ns, position=position, velocity=np.zeros(m.N_LIMBS))


def test_a_state_sample_is_answered_with_the_loops_command_for_this_limb(controller):
    import copy

    from smc_stewart.core.limb_loop import LimbLoop

    node, sent = controller
    twin = LimbLoop(copy.deepcopy(node._law), node._loop.settings, lockstep=False)
    now = node.get_clock().now().nanoseconds
    node._on_reference(_reference(now))
    node._on_state(_state(now))
    twin.on_reference(now, REFERENCE[0], REFERENCE[1], now)
    expected = twin.on_sample(now, 0.0, 5e-9, 0.0, 0.0, now)
    assert len(sent) == 1
    stamp, current, voltage = _command(sent[0])
    assert stamp == now
    assert (current, voltage) == (expected.current_a, expected.voltage_v)


def test_sustained_stale_samples_are_reported_naming_the_limb(controller):
    node, sent = controller
    warnings: list[str] = []
    node.get_logger = lambda: type('Log', (), {'warning': staticmethod(warnings.append)})()
    node._on_reference(_reference(0))
    for _ in range(2000):  # two seconds of samples at 1 kHz, each 10 ms old
        node._on_state(_state(node.get_clock().now().nanoseconds - 10_000_000))
    assert sent == []
    assert len(warnings) == 2
    assert warnings[0].startswith('limb 2: 1000 state samples in a row')
    assert 'stale_sample_periods (2 ms; this one 10.' in warnings[0]


def test_unreadable_inputs_are_refused_without_a_crash(controller):
    node, sent = controller
    node._on_state(b'\x00\x01\x00\x00 not a JointState')
    node._on_reference(b'garbage')
    assert sent == []
    assert node._read_state.refused == 1 and node._read_reference.refused == 1
