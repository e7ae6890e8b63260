"""An executor whose per-tick path is lean: subscriptions and timers straight off a wait set.

Measured here (``scripts/bench_executor.py``, publish + wait + take + callback of one
JointState): rclpy's ``SingleThreadedExecutor`` spends about 175 us of CPU per delivered
message, most of it rebuilding its wait set over every entity of every node (six parameter
services per node, clients, guard conditions, QoS event waitables) and wrapping each
callback in a task; waiting on the subscriptions and timers alone and calling the callback
directly costs about 45 us. At 1 kHz a limb controller takes two messages per tick and the
bridge six, so that difference is most of the loop's CPU.

:class:`TickExecutor` therefore waits on the nodes' subscriptions and timers only and runs
their callbacks itself (taking messages and calling timers as rclpy's executor does), and
every ``housekeeping_period_s`` lets a ``SingleThreadedExecutor`` over the same nodes, told
(``can_execute``) to leave subscriptions and timers alone, serve everything else: services
(parameters, ``/bridge/enable``), clients, QoS event handlers, guard conditions. All in one
thread: callbacks never run concurrently, as with the single-threaded executor. Ctrl-C /
SIGTERM (rclpy's signal handlers shut the context down) end :meth:`spin` within one
housekeeping period.

Polled subscriptions: every message that wakes a process costs its main thread a wait-set
return and a take (about 60 us of CPU here), also when the node only needs the message
later. :func:`set_polled` keeps a subscription out of the wait set: its messages stay in the
middleware's queue (bounded by the QoS depth; KEEP_LAST drops the oldest) until the node calls
:func:`take_pending`, which takes them in order and runs the subscription's callback for each.
The flag may be flipped at any time (a node can wait on a subscription only while it needs
its next message: the limb controller in lockstep). rclpy's own executors ignore the flag and
deliver such messages as usual, so a node behaves the same under either executor.
"""

from __future__ import annotations

import time

from rclpy.exceptions import InvalidHandle
from rclpy.executors import (
    ExternalShutdownException,
    ShutdownException,
    SingleThreadedExecutor,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.timer import Timer

__all__ = ['HOUSEKEEPING_PERIOD_S', 'TickExecutor', 'is_polled', 'set_polled', 'take_pending']

# Services (parameters, /bridge/enable), clients and events are served this often (s). Each
# round rebuilds rclpy's wait set over every entity (about 1 ms of CPU for the bridge), so
# it is kept well below the loop rate; a service call waits at most this long.
HOUSEKEEPING_PERIOD_S = 0.05

_POLLED = '_smc_stewart_polled'  # attribute set on a Subscription by set_polled


def set_polled(subscription: Subscription, polled: bool = True) -> None:
    """Keep ``subscription`` out of the TickExecutor's wait set (True), or wait on it (False).

    A polled subscription's messages are read only by :func:`take_pending`. Takes effect at
    the next wait.
    """
    setattr(subscription, _POLLED, bool(polled))


def is_polled(subscription: Subscription) -> bool:
    return getattr(subscription, _POLLED, False)


def take_pending(subscription: Subscription) -> int:
    """Take every message queued on ``subscription``, oldest first, running its callback for
    each; the number taken (0 once destroyed)."""
    taken = 0
    while _take_one(subscription):
        taken += 1
    return taken


class _HousekeepingExecutor(SingleThreadedExecutor):
    """Everything but subscriptions and timers (those are the lean path's alone)."""

    def can_execute(self, entity) -> bool:
        if isinstance(entity, (Subscription, Timer)):
            return False
        return super().can_execute(entity)


class TickExecutor:
    """Spin nodes: subscriptions and timers on a lean path, the rest every housekeeping period.

    Parameters
    ----------
    housekeeping_period_s : float
        Period at which services, clients, events and guard conditions are served.
    context : rclpy Context, optional
    """

    def __init__(self, housekeeping_period_s: float = HOUSEKEEPING_PERIOD_S, context=None) -> None:
        if not housekeeping_period_s > 0.0:
            raise ValueError(f'housekeeping_period_s must be positive: {housekeeping_period_s}')
        self._executor = _HousekeepingExecutor(context=context)
        self._context = self._executor.context
        self._nodes: list[Node] = []
        self._period_ns = int(housekeeping_period_s * 1e9)
        self._next_housekeeping_ns = 0
        self._wait_set = None
        self._subs: list[Subscription] = []
        self._tmrs: list[Timer] = []

    @property
    def context(self):
        return self._context

    def add_node(self, node: Node) -> bool:
        if node not in self._nodes:
            self._nodes.append(node)
        self._wait_set = None
        return self._executor.add_node(node)

    def remove_node(self, node: Node) -> None:
        if node in self._nodes:
            self._nodes.remove(node)
        self._wait_set = None
        self._executor.remove_node(node)

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        return self._executor.shutdown(timeout_sec)

    def spin(self) -> None:
        """Until the context is shut down (Ctrl-C, SIGTERM, ``rclpy.shutdown``)."""
        while self._context.ok():
            self.spin_once()

    def spin_once(self, timeout_sec: float | None = None) -> bool:
        """Serve ready subscriptions and timers; True if a callback ran.

        Waits at most until the next housekeeping (and at most ``timeout_sec``; 0: do not
        wait).
        """
        now_ns = time.monotonic_ns()
        if now_ns >= self._next_housekeeping_ns:
            self._next_housekeeping_ns = now_ns + self._period_ns
            try:
                self._executor.spin_once(timeout_sec=0.0)
            except (ExternalShutdownException, ShutdownException):
                return False
            self._wait_set = None  # entities may have come or gone: rebuild below
        timeout_ns = max(0, self._next_housekeeping_ns - time.monotonic_ns())
        if timeout_sec is not None:
            timeout_ns = min(timeout_ns, max(0, int(timeout_sec * 1e9)))
        try:
            with self._context.handle:
                wait_set = self._wait_set or self._build_wait_set()
                wait_set.clear_entities()
                try:
                    for sub in self._subs:
                        if not is_polled(sub):
                            wait_set.add_subscription(sub.handle)
                    for tmr in self._tmrs:
                        wait_set.add_timer(tmr.handle)
                except (InvalidHandle, RuntimeError):
                    # An entity was destroyed since the list was made (by a callback, e.g.
                    # the recorder's on a write error): make the list again.
                    self._wait_set = None
                    return False
                wait_set.wait(timeout_ns)
        except InvalidHandle:
            self._wait_set = None
            return False
        except RuntimeError:
            if not self._context.ok():
                return False  # shut down while waiting (Ctrl-C / SIGTERM)
            raise
        if not self._context.ok():
            return False
        ready_timers = wait_set.get_ready_entities('timer')
        ready_subs = wait_set.get_ready_entities('subscription')
        # Both lists before any callback runs (a callback may destroy an entity).
        timers = [t for t in self._tmrs if t.handle.pointer in ready_timers] if ready_timers else ()
        subs = [s for s in self._subs if s.handle.pointer in ready_subs] if ready_subs else ()
        for tmr in timers:
            _call_timer(tmr)
        # One message per ready subscription and wake-up: a backlog keeps the wait set ready,
        # so the next spin takes the next one, without an empty take after each message.
        for sub in subs:
            _take_one(sub)
        return bool(timers or subs)

    def _build_wait_set(self):
        self._subs = [s for node in self._nodes for s in node.subscriptions]
        self._tmrs = [t for node in self._nodes for t in node.timers]
        # At least one slot: rcl refuses to wait on a wait set of no capacity ("wait set is
        # empty"), which a node with only services (or no entities yet) would have.
        self._wait_set = _rclpy.WaitSet(
            max(1, len(self._subs)), 0, len(self._tmrs), 0, 0, 0, self._context.handle
        )
        return self._wait_set


def _call_timer(tmr) -> None:
    """What rclpy's executor does for a ready timer: reset it, then run the callback."""
    try:
        with tmr.handle:
            if not tmr.handle.is_timer_ready():  # cancelled meanwhile (rcl quirk)
                return
            tmr.handle.call_timer()
    except InvalidHandle:
        return
    tmr.callback()


def _take_one(sub: Subscription) -> bool:
    """What rclpy's executor does for a ready subscription: take a message, run the callback.

    False if there was none (or the subscription is gone).
    """
    try:
        with sub.handle:  # raises InvalidHandle once destroyed (e.g. by an earlier callback)
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
    except InvalidHandle:
        return False
    if taken is None:
        return False
    if sub._callback_type is Subscription.CallbackType.MessageOnly:
        sub.callback(taken[0])
    else:
        sub.callback(*taken)
    return True
