"""An executor whose per-tick path is lean: subscriptions and timers straight off a wait set.

Why (docs/decisions/executor.md, with the figures): rclpy's ``SingleThreadedExecutor``
rebuilds its wait set over every entity of every node on each wake-up (six parameter services
per node, clients, guard conditions, QoS event waitables) and wraps each callback in a task;
at 1 kHz, with two messages per tick for a limb controller and six for the bridge, that is
most of the loop's CPU. Waiting on the subscriptions and timers alone and calling the
callbacks directly costs about a quarter of it.

:class:`TickExecutor` therefore waits on the nodes' subscriptions and fast timers only and
runs their callbacks itself (taking messages and calling timers as rclpy's executor does).
Everything else is background work, done in the slack after a tick, when the next fast timer
(period below 10 ms: the loop's tick) is far enough away for the work's measured cost, so it
never delays a tick: slow timers (diagnostics, markers), services (parameters, ``/bridge/*``)
and clients, looked at every ``service_poll_period_s`` (50 ms) on a wait set of their own and
served the same way (synchronous service callbacks), and what is left (QoS event handlers,
guard conditions, other waitables), which a ``SingleThreadedExecutor`` per node serves, told
(``can_execute``) to leave everything else alone, one node per ``housekeeping_period_s``.
Work that finds no slack for 0.2 s may take up to 40 % of a period beyond it (the tick is then
late by less than the half period that would count it as missed); work deferred a second runs
anyway. All in one thread: callbacks never run
concurrently, as with the single-threaded executor. Ctrl-C / SIGTERM (rclpy's signal handlers
shut the context down) end :meth:`spin` within one service poll.

Polled subscriptions: every message that wakes a process costs its main thread a wait-set
return and a take, also when the node only needs the message
later. :func:`set_polled` keeps a subscription out of the wait set: its messages stay in the
middleware's queue (bounded by the QoS depth; KEEP_LAST drops the oldest) until the node calls
:func:`take_pending`, which takes them in order and runs the subscription's callback for each.
The flag may be flipped at any time (a node can wait on a subscription only while it needs
its next message: the limb controller in lockstep). rclpy's own executors ignore the flag and
deliver such messages as usual, so a node behaves the same under either executor.

Intra-process delivery (composed process, :mod:`smc_stewart.nodes.intra_process`): messages
between nodes of the process wait in the local subscriptions' buffers; after the callbacks of
a wake-up the executor runs theirs, in publication order, and those they cause, in the same
turn (until none is left or the next housekeeping is due); a polled subscription's buffer is
read by :func:`take_pending` before its middleware queue. With ``isolate_faults`` (the
composed container) a callback that raises stops that node only: it is logged as an ERROR
naming the node, the node gets no further callbacks, and ``on_node_fault(node, exc)`` tells
the container (which has the bridge hold every limb).
"""

from __future__ import annotations

import time

from rclpy.client import Client
from rclpy.exceptions import InvalidHandle
from rclpy.executors import (
    ExternalShutdownException,
    ShutdownException,
    SingleThreadedExecutor,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.service import Service
from rclpy.subscription import Subscription
from rclpy.timer import Timer
from rclpy.utilities import get_default_context

from smc_stewart.nodes import intra_process

__all__ = [
    'HOUSEKEEPING_PERIOD_S',
    'SERVICE_POLL_PERIOD_S',
    'TickExecutor',
    'is_polled',
    'set_loop_timer',
    'set_polled',
    'take_pending',
]

# Services and clients are looked at this often (s): a service call waits at most this long.
SERVICE_POLL_PERIOD_S = 0.05
# One node's QoS events and guard conditions (rclpy's executor) are served this often (s),
# the nodes in turn.
HOUSEKEEPING_PERIOD_S = 0.25
# Timers with a period of at least this (s) are background work (diagnostics, markers),
# unless marked as a loop's tick (set_loop_timer), which is waited on whatever its period.
SLOW_TIMER_PERIOD_S = 0.01
# Background work runs in the slack before the next fast timer, if its measured cost plus
# this margin (s) fits; work deferred this long (s) runs anyway (an overloaded loop must still
# say so on /diagnostics).
BACKGROUND_MARGIN_S = 0.0001
BACKGROUND_STARVATION_S = 1.0
# Work deferred this long (s) may also take up to this share of a fast timer's period beyond
# the slack: it then delays that tick (jitter) by less than the half period that would count
# it as missed, instead of waiting for the starvation limit and running anywhere.
BACKGROUND_PATIENCE_S = 0.2
BACKGROUND_STRETCH = 0.4
# Messages handed over in the process are run for at most this long at a time (s) before the
# executor looks at the middleware, services and timers again (a lockstep graph's messages
# never stop coming).
DISPATCH_SLICE_S = 0.01

_POLLED = '_smc_stewart_polled'  # attribute set on a Subscription by set_polled
_LOOP_TIMER = '_smc_stewart_loop_timer'  # attribute set on a Timer by set_loop_timer


def set_loop_timer(timer: Timer) -> Timer:
    """Mark ``timer`` as a control loop's tick: the TickExecutor waits on it and keeps
    background work out of its way at any period (a 100 Hz loop's 10 ms tick included)."""
    setattr(timer, _LOOP_TIMER, True)
    return timer


def set_polled(subscription: Subscription, polled: bool = True) -> None:
    """Keep ``subscription`` out of the TickExecutor's wait set (True), or wait on it (False).

    A polled subscription's messages are read only by :func:`take_pending`. Takes effect at
    the next wait (intra-process messages: at once).
    """
    setattr(subscription, _POLLED, bool(polled))
    manager = intra_process.manager_of(subscription)
    if manager is not None:
        manager.set_polled(subscription, bool(polled))


def _is_loop_timer(timer: Timer) -> bool:
    return getattr(timer, _LOOP_TIMER, False)


def is_polled(subscription: Subscription) -> bool:
    return getattr(subscription, _POLLED, False)


def take_pending(subscription: Subscription) -> int:
    """Take every message queued on ``subscription``, oldest first, running its callback for
    each (intra-process messages first, then the middleware's); the number taken (0 once
    destroyed)."""
    taken = 0
    local = getattr(subscription, '_smc_local', None)  # delivered within the process
    if local is not None:
        buffer, run = local.buffer, local.manager.run
        while buffer:
            run(local)
            taken += 1
        if not local.outside_publishers(time.monotonic_ns()):
            return taken  # nothing outside publishes to it: its middleware queue is empty
    while _take_one(subscription):
        taken += 1
    return taken


class _HousekeepingExecutor(SingleThreadedExecutor):
    """Everything but subscriptions, timers, services and clients (the lean path's alone)."""

    def can_execute(self, entity) -> bool:
        if isinstance(entity, (Subscription, Timer, Service, Client)):
            return False
        return super().can_execute(entity)


class TickExecutor:
    """Spin nodes: subscriptions and timers on a lean path, services polled, the rest in turn.

    Parameters
    ----------
    housekeeping_period_s : float
        One node's QoS events and guard conditions are served this often (module docstring).
    context : rclpy Context, optional
    isolate_faults : bool
        A callback that raises stops its node only (module docstring).
    on_node_fault : callable(node, reason), optional
        Called after a node was stopped for a fault.
    service_poll_period_s : float
        Services and clients are looked at this often.
    """

    def __init__(
        self,
        housekeeping_period_s: float = HOUSEKEEPING_PERIOD_S,
        context=None,
        isolate_faults: bool = False,
        on_node_fault=None,
        service_poll_period_s: float = SERVICE_POLL_PERIOD_S,
    ) -> None:
        for name, value in (
            ('housekeeping_period_s', housekeeping_period_s),
            ('service_poll_period_s', service_poll_period_s),
        ):
            if not value > 0.0:
                raise ValueError(f'{name} must be positive: {value}')
        self._context = get_default_context() if context is None else context
        self._housekeepers: dict[int, _HousekeepingExecutor] = {}  # by id(node)
        self._nodes: list[Node] = []
        self._housekeeping_ns = int(housekeeping_period_s * 1e9)
        self._service_poll_ns = int(service_poll_period_s * 1e9)
        self._margin_ns = int(BACKGROUND_MARGIN_S * 1e9)
        self._starvation_ns = int(BACKGROUND_STARVATION_S * 1e9)
        self._patience_ns = int(BACKGROUND_PATIENCE_S * 1e9)
        self._stretch_ns = 0  # BACKGROUND_STRETCH of the shortest fast timer period
        self._slice_ns = int(DISPATCH_SLICE_S * 1e9)
        self._next_housekeeping_ns = 0
        self._next_service_poll_ns = 0
        self._next_background_ns = 0  # the soonest of the three kinds of background work
        self._turn = 0  # the node whose housekeeping is next
        self._wait_set = None
        self._service_sets: dict[int, tuple] = {}  # id(node) -> (services, clients, wait set)
        self._service_turn = 0
        self._subs: list[Subscription] = []
        self._tmrs: list[Timer] = []  # fast timers: in the wait set
        self._slow_tmrs: list[Timer] = []  # background timers
        self._cost_ns: dict[object, float] = {}  # background work -> its measured cost
        self._owner: dict[int, Node] = {}  # id(entity) -> node, for fault reports
        self._isolate_faults = isolate_faults
        self._on_node_fault = on_node_fault
        self.faulted: dict[str, str] = {}  # node name -> what it raised
        self._intra = intra_process.manager_for(self._context)
        if self._intra is not None and isolate_faults:
            self._intra.on_callback_error = self._node_failed

    @property
    def context(self):
        return self._context

    def add_node(self, node: Node) -> bool:
        if node not in self._nodes:
            self._nodes.append(node)
        self._entities_changed()
        housekeeper = self._housekeepers.get(id(node))
        if housekeeper is None:
            housekeeper = self._housekeepers[id(node)] = _HousekeepingExecutor(
                context=self._context
            )
        return housekeeper.add_node(node)

    def remove_node(self, node: Node) -> None:
        if node in self._nodes:
            self._nodes.remove(node)
        self._entities_changed()
        housekeeper = self._housekeepers.pop(id(node), None)
        if housekeeper is not None:
            housekeeper.remove_node(node)
            housekeeper.shutdown(timeout_sec=0.0)

    def _entities_changed(self) -> None:
        self._wait_set = None
        self._service_sets = {}
        self._next_background_ns = 0  # timers may have come: look at them at once

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        for housekeeper in self._housekeepers.values():
            housekeeper.shutdown(timeout_sec)
        return True

    def spin(self) -> None:
        """Until the context is shut down (Ctrl-C, SIGTERM, ``rclpy.shutdown``)."""
        while self._context.ok():
            self.spin_once()

    def spin_once(self, timeout_sec: float | None = None) -> bool:
        """Serve ready subscriptions and timers (and what is due of the rest); True if a
        callback ran.

        Waits at most until the next service poll (and at most ``timeout_sec``; 0: do not
        wait).
        """
        intra = self._intra
        timeout_ns = self._until_background_ns()
        if timeout_sec is not None:
            timeout_ns = min(timeout_ns, max(0, int(timeout_sec * 1e9)))
        if intra is not None and intra.pending:
            timeout_ns = 0  # local messages wait: look at the middleware, then run them
        try:
            with self._context.handle:
                wait_set = self._wait_set or self._build_wait_set()
                wait_set.clear_entities()
                try:
                    now_ns = time.monotonic_ns()
                    for sub in self._subs:
                        if is_polled(sub):
                            continue
                        local = getattr(sub, '_smc_local', None)
                        if local is not None and not local.outside_publishers(now_ns):
                            continue  # only handed over within the process: nothing to wait for
                        wait_set.add_subscription(sub.handle)
                    for tmr in self._tmrs:
                        wait_set.add_timer(tmr.handle)
                except (InvalidHandle, RuntimeError):
                    # An entity was destroyed since the list was made (by a callback, e.g.
                    # the recorder's on a write error): make the list again.
                    self._entities_changed()
                    return False
                wait_set.wait(timeout_ns)
        except InvalidHandle:
            self._entities_changed()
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
        if self._isolate_faults:
            for tmr in timers:
                self._guarded(tmr, _call_timer, tmr)
            for sub in subs:
                self._guarded(sub, _take_one, sub)
        else:
            for tmr in timers:
                _call_timer(tmr)
            # One message per ready subscription and wake-up: a backlog keeps the wait set
            # ready, so the next spin takes the next one, without an empty take after each.
            for sub in subs:
                _take_one(sub)
        ran = 0
        if intra is not None and intra.pending:
            ran = intra.dispatch(time.monotonic_ns() + self._slice_ns)
        elif intra is not None:
            intra.flush()
        background = self._background()
        if background is None:
            return False  # shut down during the housekeeping
        return bool(timers or subs or ran or background)

    # ---- background work, in the slack after a tick ---------------------------------------

    def _until_background_ns(self) -> int:
        """How long the wait may last: until the next background work falls due (work due
        now but deferred for lack of slack waits for the next tick instead)."""
        soonest = self._next_background_ns - time.monotonic_ns()
        if soonest <= 0 and self._tmrs:
            return max(0, self._slack_ns())  # deferred: the next fast tick comes first
        return max(0, soonest)

    def _slack_ns(self) -> int:
        """Time until the next fast timer is due (a large number without fast timers)."""
        slack = 10**12
        for tmr in self._tmrs:
            try:
                until = tmr.time_until_next_call()
            except InvalidHandle:
                continue
            if until is not None and until < slack:
                slack = until
        return slack

    def _fits(self, work, slack_ns: int, overdue_ns: int) -> bool:
        """Whether ``work`` may run now (module docstring: slack, stretch, starvation)."""
        cost = self._cost_ns.get(work, 0.0) + self._margin_ns
        if cost <= slack_ns or overdue_ns >= self._starvation_ns:
            return True
        return overdue_ns >= self._patience_ns and cost <= slack_ns + self._stretch_ns

    def _measured(self, work, start_ns: int) -> int:
        """Record the cost of a background run (an exponential mean of its runs)."""
        spent = time.monotonic_ns() - start_ns
        previous = self._cost_ns.get(work)
        self._cost_ns[work] = spent if previous is None else 0.8 * previous + 0.2 * spent
        return spent

    def _background(self) -> bool | None:
        """Run the due background work that fits in the slack; True if anything ran, None
        if the context was shut down meanwhile."""
        now_ns = time.monotonic_ns()
        if now_ns < self._next_background_ns:
            return False  # nothing due: the common case, after every tick
        ran = False
        slack = self._slack_ns()
        if now_ns >= self._next_service_poll_ns:
            overdue = now_ns - self._next_service_poll_ns
            if self._fits('services', slack, overdue):
                # One node per round: every node's services each service_poll_period_s.
                self._next_service_poll_ns = now_ns + self._service_poll_ns // max(
                    1, len(self._nodes)
                )
                ran |= self._serve_services()
                slack -= self._measured('services', now_ns)
        next_slow_ns = 10**12  # until the next slow timer is due, for the wait's timeout
        for tmr in self._slow_tmrs:
            try:
                until = tmr.time_until_next_call()
            except InvalidHandle:
                continue
            if until is None:
                continue
            if until > 0 or not self._fits(tmr, slack, -until):
                next_slow_ns = min(next_slow_ns, max(until, 0))
                continue
            start_ns = time.monotonic_ns()
            if self._isolate_faults:
                self._guarded(tmr, _call_timer, tmr)
            else:
                _call_timer(tmr)
            ran = True
            slack -= self._measured(tmr, start_ns)
            next_slow_ns = min(next_slow_ns, tmr.timer_period_ns)
        now_ns = time.monotonic_ns()
        if now_ns >= self._next_housekeeping_ns:
            overdue = now_ns - self._next_housekeeping_ns
            node = self._nodes[(self._turn + 1) % len(self._nodes)] if self._nodes else None
            if node is not None and self._fits(id(node), slack, overdue):
                self._next_housekeeping_ns = now_ns + self._housekeeping_ns
                if not self._housekeep_next_node():
                    return None
                self._measured(id(node), now_ns)
        self._next_background_ns = min(
            self._next_service_poll_ns, self._next_housekeeping_ns, now_ns + next_slow_ns
        )
        return ran

    # ---- services, clients and the rest ------------------------------------------------

    def _serve_services(self) -> bool:
        """One node's ready service requests and client responses, in turn (no wait); True
        if any. A wait set over one node's services costs a few tens of microseconds, over all
        of them a few hundred: in turn it fits in a tick's slack."""
        if not self._nodes:
            return False
        self._service_turn = (self._service_turn + 1) % len(self._nodes)
        node = self._nodes[self._service_turn]
        entry = self._service_sets.get(id(node))
        if entry is None:
            srvs, clis = list(node.services), list(node.clients)
            wait_set = (
                _rclpy.WaitSet(0, 0, 0, len(clis), len(srvs), 0, self._context.handle)
                if srvs or clis
                else None
            )
            entry = self._service_sets[id(node)] = (srvs, clis, wait_set)
        srvs, clis, wait_set = entry
        if wait_set is None:
            return False
        try:
            with self._context.handle:
                wait_set.clear_entities()
                for srv in srvs:
                    wait_set.add_service(srv.handle)
                for cli in clis:
                    wait_set.add_client(cli.handle)
                wait_set.wait(0)
        except (InvalidHandle, RuntimeError):
            self._entities_changed()
            return False
        ready_srvs = wait_set.get_ready_entities('service')
        ready_clis = wait_set.get_ready_entities('client')
        srvs = [s for s in srvs if s.handle.pointer in ready_srvs] if ready_srvs else ()
        clis = [c for c in clis if c.handle.pointer in ready_clis] if ready_clis else ()
        for srv in srvs:
            if self._isolate_faults:
                self._guarded(srv, _serve_request, srv)
            else:
                _serve_request(srv)
        for cli in clis:
            _take_response(cli)
        return bool(srvs or clis)

    def _housekeep_next_node(self) -> bool:
        """One node's QoS events and guard conditions; False once the context is shut down."""
        if not self._nodes:
            return True
        self._turn = (self._turn + 1) % len(self._nodes)
        housekeeper = self._housekeepers.get(id(self._nodes[self._turn]))
        if housekeeper is None:
            return True
        try:
            housekeeper.spin_once(timeout_sec=0.0)
        except (ExternalShutdownException, ShutdownException):
            return False
        self._entities_changed()  # entities may have come or gone
        return True

    # ---- faults --------------------------------------------------------------------------

    def _guarded(self, entity, call, arg) -> None:
        try:
            call(arg)
        except Exception as exc:  # one node's fault must not stop the others
            node = self._owner.get(id(entity))
            if node is None:
                raise
            self._node_failed(node, exc)

    def _node_failed(self, node: Node, exc: BaseException) -> None:
        """``node``'s callback raised: log it, give the node nothing more, tell the container.

        While the context shuts down (Ctrl-C, SIGTERM) a callback's publish fails: that is the
        stop, not a fault, and ends the spin as without fault isolation.
        """
        import traceback

        if not self._context.ok():
            raise exc
        name = node.get_name()
        reason = f'{type(exc).__name__}: {exc}'
        self.faulted[name] = reason
        node.get_logger().error(
            f'callback raised, node {name} stopped (the other nodes go on): {reason}\n'
            + ''.join(traceback.format_exception(exc))
        )
        if self._intra is not None:
            self._intra.quarantine(node)
        self.remove_node(node)
        if self._on_node_fault is not None:
            self._on_node_fault(node, reason)

    def _build_wait_set(self):
        self._subs = [s for node in self._nodes for s in node.subscriptions]
        timers = [t for node in self._nodes for t in node.timers]
        slow_ns = int(SLOW_TIMER_PERIOD_S * 1e9)
        fast = [t.timer_period_ns < slow_ns or _is_loop_timer(t) for t in timers]
        self._tmrs = [t for t, is_fast in zip(timers, fast, strict=True) if is_fast]
        self._slow_tmrs = [t for t, is_fast in zip(timers, fast, strict=True) if not is_fast]
        shortest = min((t.timer_period_ns for t in self._tmrs), default=0)
        self._stretch_ns = int(BACKGROUND_STRETCH * shortest)
        self._owner = {
            id(entity): node
            for node in self._nodes
            for entity in (*node.subscriptions, *node.timers, *node.services)
        }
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


def _serve_request(srv: Service) -> None:
    """What rclpy's executor does for a ready service: take the request, answer it
    (synchronous callbacks, as every service of this package)."""
    try:
        with srv.handle:
            request, header = srv.handle.service_take_request(srv.srv_type.Request)
    except InvalidHandle:
        return
    if header is None:
        return
    response = srv.callback(request, srv.srv_type.Response())
    srv.send_response(response, header)


def _take_response(cli: Client) -> None:
    """What rclpy's executor does for a ready client: take the response, complete the future."""
    try:
        with cli.handle:
            header, response = cli.handle.take_response(cli.srv_type.Response)
    except InvalidHandle:
        return
    if header is None:
        return
    try:
        future = cli.get_pending_request(header.request_id.sequence_number)
    except KeyError:
        return  # the request was cancelled
    future.set_result(response)
