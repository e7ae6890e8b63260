"""The bridge node's per-tick pose logic in one process: the true pose is solved only when read."""

from __future__ import annotations

import time

import numpy as np
import pytest
from ros_harness import wait_for

pytestmark = pytest.mark.ros


@pytest.fixture
def bridge():
    import rclpy

    from smc_stewart.nodes.bridge import BridgeNode

    rclpy.init()
    node = BridgeNode()
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def test_the_true_pose_is_solved_and_published_only_while_someone_subscribes(bridge):
    import rclpy
    from geometry_msgs.msg import PoseStamped

    from smc_stewart.core.kinematics import forward_kinematics
    from smc_stewart.nodes import messages as m

    node = bridge
    g = node._geometry
    tracker = node._loop._true_pose_tracker
    home = tracker.pose
    # Nobody reads /sim/platform/pose: no forward kinematics of the true lengths, no message.
    node._update_pose(1_000_000, np.full(6, 1e-6))
    assert tracker.pose is home

    received: list[PoseStamped] = []
    reader = rclpy.create_node('true_pose_reader')
    reader.create_subscription(PoseStamped, m.POSE_TRUE, received.append, m.CONTROL_QOS)
    assert wait_for(lambda: node._true_pose_pub.get_subscription_count() == 1, 10.0)

    # A subscriber: every tick solves the true pose, from the last solution (here: home).
    true_tip = node._backend.true_tip_position_m()
    node._update_pose(2_000_000, np.full(6, 1e-6))
    expected = forward_kinematics(g, g.home_lengths_m + true_tip, seed=home).pose
    np.testing.assert_allclose(tracker.pose.position_m, expected.position_m, atol=1e-12)
    np.testing.assert_allclose(tracker.pose.rotation, expected.rotation, atol=1e-12)
    deadline = time.monotonic() + 10.0
    while not received and time.monotonic() < deadline:
        rclpy.spin_once(reader, timeout_sec=0.05)
    assert received, 'no /sim/platform/pose message'
    got = received[-1].pose.position
    np.testing.assert_allclose([got.x, got.y, got.z], expected.position_m, atol=1e-12)
    assert received[-1].header.stamp.nanosec == 2_000_000
    reader.destroy_node()


def test_an_operator_hold_is_latched_until_enable(bridge):
    from std_srvs.srv import Trigger

    from smc_stewart.core.watchdog import WatchdogState

    node = bridge
    loop = node._loop
    for _ in range(3):  # three ticks, every limb answering each sample
        loop.advance()
        loop.sample(loop.tick * 1_000_000)
        loop.apply()
        for index in range(loop.n_limbs):
            assert loop.command(index, loop.tick * 1_000_000, 0.01, 10.0) == loop.tick
    loop.advance()
    loop.sample(loop.tick * 1_000_000)
    loop.apply()
    assert node._watchdog.state == WatchdogState.RUNNING
    response = node._on_hold(Trigger.Request(), Trigger.Response())
    assert response.success and response.message == 'holding: operator'
    assert node._watchdog.state == WatchdogState.HOLDING and node._watchdog.reason == 'operator'
    assert np.all(node._backend.applied_current_a == 0.0)  # held at once, not at the next tick
    again = node._on_hold(Trigger.Request(), Trigger.Response())
    assert again.message == 'already holding (operator)'
    for index in range(loop.n_limbs):
        loop.command(index, loop.tick * 1_000_000, 0.01, 10.0)
    enabled = node._on_enable(Trigger.Request(), Trigger.Response())
    assert enabled.success and node._watchdog.state == WatchdogState.RUNNING
