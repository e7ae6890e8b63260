"""The lean executor of the node processes (nodes.tick_executor), in one process over DDS."""

from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.ros


@pytest.fixture
def rclpy_context():
    import rclpy

    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


def _spin_until(executor, predicate, timeout_s=10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not predicate():
        executor.spin_once()
    return predicate()


def test_subscriptions_timers_and_services_are_all_served(rclpy_context):
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    from smc_stewart.nodes.tick_executor import TickExecutor

    rclpy = rclpy_context
    server = rclpy.create_node('tick_executor_server')
    caller = rclpy.create_node('tick_executor_caller')
    received, ticks, calls = [], [], []
    server.create_subscription(JointState, '/tick_test', received.append, 10)

    def answer(request, response):
        calls.append(1)
        response.success, response.message = True, 'served'
        return response

    server.create_service(Trigger, '/tick_test_srv', answer)
    server.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    publisher = caller.create_publisher(JointState, '/tick_test', 10)
    client = caller.create_client(Trigger, '/tick_test_srv')
    executor = TickExecutor(housekeeping_period_s=0.005)
    for node in (server, caller):
        executor.add_node(node)
    try:
        assert _spin_until(executor, lambda: publisher.get_subscription_count() == 1)
        assert _spin_until(executor, client.service_is_ready)
        for k in range(50):
            msg = JointState()
            msg.position = [float(k)]
            publisher.publish(msg)
            executor.spin_once()
        assert _spin_until(executor, lambda: len(received) == 50)
        assert [m.position[0] for m in received] == [float(k) for k in range(50)]  # in order
        future = client.call_async(Trigger.Request())
        assert _spin_until(executor, future.done)
        assert future.result().message == 'served' and calls == [1]
        # A 100 Hz timer fires at its rate, never twice for one period.
        ticks.clear()
        start = time.monotonic()
        _spin_until(executor, lambda: False, timeout_s=0.5)
        elapsed = time.monotonic() - start
        assert 0 < len(ticks) <= int(elapsed / 0.01) + 1
    finally:
        executor.shutdown()
        server.destroy_node()
        caller.destroy_node()


def test_a_polled_subscription_waits_in_its_queue_until_taken(rclpy_context):
    from sensor_msgs.msg import JointState

    from smc_stewart.nodes.tick_executor import TickExecutor, is_polled, set_polled, take_pending

    rclpy = rclpy_context
    node = rclpy.create_node('tick_executor_polled')
    received, info_keys = [], []

    def on_message(msg, info):
        received.append(msg.position[0])
        info_keys.append(set(info))

    sub = node.create_subscription(JointState, '/tick_polled', on_message, 10)
    publisher = node.create_publisher(JointState, '/tick_polled', 10)
    set_polled(sub)
    assert is_polled(sub)
    executor = TickExecutor(housekeeping_period_s=0.005)
    executor.add_node(node)
    try:
        assert _spin_until(executor, lambda: publisher.get_subscription_count() == 1)
        for k in range(3):
            msg = JointState()
            msg.position = [float(k)]
            publisher.publish(msg)
        # Never delivered by the executor, however long it spins...
        assert not _spin_until(executor, lambda: bool(received), timeout_s=0.3)
        # ...but taken on demand, in order, with the message info, until the queue is empty.
        assert take_pending(sub) == 3
        assert received == [0.0, 1.0, 2.0]
        assert 'received_timestamp' in info_keys[0]
        assert take_pending(sub) == 0
        # Waited on again once unflagged: the executor delivers the next message itself.
        set_polled(sub, False)
        msg = JointState()
        msg.position = [3.0]
        publisher.publish(msg)
        assert _spin_until(executor, lambda: len(received) == 4)
        assert received[-1] == 3.0
    finally:
        executor.shutdown()
        node.destroy_node()


def test_a_node_without_subscriptions_or_timers_waits_and_serves_its_services(rclpy_context):
    from std_srvs.srv import Trigger

    from smc_stewart.nodes.tick_executor import TickExecutor

    rclpy = rclpy_context
    server = rclpy.create_node('tick_executor_bare')
    server.create_service(Trigger, '/tick_bare_srv', lambda request, response: response)
    executor = TickExecutor(housekeeping_period_s=0.005)
    executor.add_node(server)
    try:
        start = time.monotonic()
        assert executor.spin_once(timeout_sec=0.05) is False  # waited, nothing to run
        assert time.monotonic() - start < 5.0
        caller = rclpy.create_node('tick_executor_bare_caller')
        executor.add_node(caller)
        client = caller.create_client(Trigger, '/tick_bare_srv')
        assert _spin_until(executor, client.service_is_ready)
        future = client.call_async(Trigger.Request())
        assert _spin_until(executor, future.done)
        caller.destroy_node()
    finally:
        executor.shutdown()
        server.destroy_node()


def test_spin_returns_when_the_context_is_shut_down(rclpy_context):
    import threading

    from smc_stewart.nodes.tick_executor import TickExecutor

    rclpy = rclpy_context
    node = rclpy.create_node('tick_executor_stop')
    node.create_timer(0.001, lambda: None)
    executor = TickExecutor()
    executor.add_node(node)
    stopper = threading.Timer(0.3, rclpy.shutdown)
    stopper.start()
    start = time.monotonic()
    executor.spin()  # returns, no exception
    assert time.monotonic() - start < 5.0
    stopper.join()
    executor.shutdown()
    node.destroy_node()


def test_the_executor_choice_is_checked():
    import os

    from smc_stewart.core.params import ConfigError
    from smc_stewart.nodes.common import EXECUTOR_ENV, make_executor

    old = os.environ.get(EXECUTOR_ENV)
    os.environ[EXECUTOR_ENV] = 'multi_threaded'
    try:
        with pytest.raises(ConfigError, match="SMC_STEWART_EXECUTOR='multi_threaded'"):
            make_executor()
    finally:
        if old is None:
            del os.environ[EXECUTOR_ENV]
        else:
            os.environ[EXECUTOR_ENV] = old


def test_rclpys_executors_can_be_chosen_for_comparison():
    import os

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from smc_stewart.nodes.common import EXECUTOR_ENV, make_executor
    from smc_stewart.nodes.tick_executor import TickExecutor

    old = os.environ.get(EXECUTOR_ENV)
    rclpy.init()
    try:
        kinds = {}
        for choice in ('tick', 'single_threaded', 'events', ''):
            os.environ[EXECUTOR_ENV] = choice
            executor = make_executor()
            kinds[choice] = type(executor).__name__
            executor.shutdown()
        assert kinds['tick'] == kinds[''] == TickExecutor.__name__
        assert kinds['single_threaded'] == SingleThreadedExecutor.__name__
        assert kinds['events'] == 'EventsExecutor'
    finally:
        rclpy.try_shutdown()
        if old is None:
            os.environ.pop(EXECUTOR_ENV, None)
        else:
            os.environ[EXECUTOR_ENV] = old


def test_a_loop_timer_is_waited_on_at_any_period_and_other_slow_timers_are_background(
    rclpy_context,
):
    from smc_stewart.nodes.tick_executor import SLOW_TIMER_PERIOD_S, TickExecutor, set_loop_timer

    node = rclpy_context.create_node('tick_executor_loop_timer')
    ticks = []
    loop = set_loop_timer(node.create_timer(2 * SLOW_TIMER_PERIOD_S, lambda: ticks.append(1)))
    diagnostics = node.create_timer(2 * SLOW_TIMER_PERIOD_S, lambda: None)
    executor = TickExecutor()
    executor.add_node(node)
    try:
        assert _spin_until(executor, lambda: len(ticks) >= 3)
        assert loop in executor._tmrs and loop not in executor._slow_tmrs
        assert diagnostics in executor._slow_tmrs and diagnostics not in executor._tmrs
    finally:
        executor.shutdown()
        node.destroy_node()
