"""Intra-process delivery for rclpy nodes composed in one process (rclcpp's intra-process comms).

rclcpp's ``use_intra_process_comms`` hands a message published in a process to the
subscriptions of the same process directly, through a buffer per subscription, and uses the
middleware only for subscribers elsewhere (ros2/design, "Intra-process communications").
rclpy has no such thing: every message between two nodes of one process goes through Fast
DDS (serialisation and a send on the publisher's CPU, a wake-up and a take on the other side). This
module adds it for the nodes of one process:

- The process's DDS participant is told to ignore its own endpoints (the Fast DDS participant
  property ``fastdds.ignore_local_endpoints``, set by :func:`participant_profile` before
  ``rclpy.init``): a publisher and a subscription of this process never match in DDS, so no
  message is delivered twice, and ``Publisher.get_subscription_count()`` counts only the
  subscriptions outside the process. The endpoints still exist in DDS: the nodes, their
  topics, parameters and services are visible in the ROS graph as with separate processes.
- :class:`IntraProcessManager` (one per rclpy context) knows every subscription of the
  process by topic. A message published through an :class:`IntraProcessPublisher` is
  appended to the buffer of each compatible local subscription (same type; reliability and
  durability compatible as in DDS; a KEEP_LAST buffer holds ``depth`` messages and drops the
  oldest, as the middleware's queue does), in publication order, and the executor runs their
  callbacks in the same turn (:meth:`IntraProcessManager.dispatch`). Raw subscriptions get
  the bytes (serialised once if an object was published), others the message object
  (deserialised once if bytes were published); an object handed over must not be changed by
  its publisher afterwards, as with rclcpp's ``unique_ptr`` publish.
- The same message goes to DDS only while a subscriber outside the process is matched (a
  recorder, ``ros2 topic echo``, a node on another host), and for TRANSIENT_LOCAL publishers
  always (late joiners get the history from the middleware). To keep the middleware's cost
  out of the loop's latency, that send waits until the local deliveries it caused have run
  (:meth:`IntraProcessManager.flush`, when the dispatch queue is empty), but never past the
  same publisher's next message: each topic's DDS stream stays in order and complete.
- Subscriptions the node reads only when it needs them (``tick_executor.set_polled``) keep
  their messages in their buffer until :func:`smc_stewart.nodes.tick_executor.take_pending`.
- A TRANSIENT_LOCAL subscription created after its publisher has published gets the
  publisher's last ``depth`` messages (the latched ``/platform/enabled``).
- A tap (:meth:`IntraProcessManager.add_tap`) sees every message published in the process as
  it is published, whatever a queue's depth: the composed recorder records through one
  (``nodes/recorder.py``), and publishers count it as a subscription of its topics.

Only nodes of the class :class:`smc_stewart.nodes.common.GraphNode` (every node of this
package) go through the manager; it is installed by the composed container
(:mod:`smc_stewart.nodes.composed`) and switched off with ``--intra-process off``
(``SMC_STEWART_INTRA_PROCESS=off``), for comparison and debugging.
"""

from __future__ import annotations

import logging
import os
import re
import tempfile
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

__all__ = [
    'INTRA_PROCESS_ENV',
    'IntraProcessManager',
    'IntraProcessPublisher',
    'install',
    'intra_process_enabled',
    'manager_for',
    'manager_of',
    'participant_profile',
    'uninstall',
]

LOG = logging.getLogger(__name__)
INTRA_PROCESS_ENV = 'SMC_STEWART_INTRA_PROCESS'  # on (default) | off
# Key of the message info (callbacks WithMessageInfo) of a message handed over in the process.
DELIVERED_IN_PROCESS = 'delivered_in_process'
PROFILES_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
# The participant profile of a composed process: this participant does not match its own
# readers and writers (Fast DDS >= 2.10 participant property).
_PROFILE_XML = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="smc_stewart_composed" is_default_profile="true">
      <rtps>
        <propertiesPolicy>
          <properties>
            <property>
              <name>fastdds.ignore_local_endpoints</name>
              <value>true</value>
            </property>
          </properties>
        </propertiesPolicy>
      </rtps>
    </participant>
  </profiles>
</dds>
"""
_IGNORE_LOCAL = re.compile(
    r'<name>\s*fastdds\.ignore_local_endpoints\s*</name>\s*<value>\s*true\s*</value>', re.I
)
KEEP_ALL_LIMIT = 100_000  # messages a KEEP_ALL local buffer holds at most (memory bound)
# How old the count of subscribers outside the process (and of publishers outside, for a
# subscription) may be before it is asked again (ns): a subscriber matched in DDS gets the
# messages from at most this long after it matched.
OUTSIDE_CHECK_NS = 20_000_000

_MANAGERS: dict[int, IntraProcessManager] = {}


def intra_process_enabled(value: str | None = None) -> bool:
    """``on`` / ``off`` (``SMC_STEWART_INTRA_PROCESS``, default on); anything else refused."""
    text = (os.environ.get(INTRA_PROCESS_ENV, 'on') if value is None else value).strip().lower()
    if text in ('on', '1', 'true', ''):
        return True
    if text in ('off', '0', 'false'):
        return False
    raise ValueError(f'{INTRA_PROCESS_ENV}={text!r}: expected on or off')


def participant_profile() -> Path | None:
    """Write the composed process's Fast DDS profile and point ``FASTRTPS_DEFAULT_PROFILES_FILE``
    at it; call before ``rclpy.init``. The path, or None if it cannot take effect.

    A profile file the user set already is kept: it is used as it is if it sets
    ``fastdds.ignore_local_endpoints`` to true, else None (intra-process delivery would then
    deliver every local message twice, once directly and once through DDS).
    """
    existing = os.environ.get(PROFILES_ENV)
    if existing:
        try:
            text = Path(existing).read_text()
        except OSError:
            return None
        return Path(existing) if _IGNORE_LOCAL.search(text) else None
    path = Path(tempfile.gettempdir()) / f'smc_stewart_composed_{os.getuid()}.xml'
    if not path.is_file() or path.read_text() != _PROFILE_XML:
        tmp = path.with_suffix(f'.{os.getpid()}.tmp')
        tmp.write_text(_PROFILE_XML)
        tmp.replace(path)
    os.environ[PROFILES_ENV] = str(path)
    return path


def install(context) -> IntraProcessManager:
    """The manager of ``context`` (created on first call); nodes created afterwards use it."""
    key = id(context)
    manager = _MANAGERS.get(key)
    if manager is None:
        manager = _MANAGERS[key] = IntraProcessManager()
    return manager


def uninstall(context) -> None:
    _MANAGERS.pop(id(context), None)


def manager_for(context) -> IntraProcessManager | None:
    """The manager installed for ``context``, or None (nodes then use DDS only)."""
    return _MANAGERS.get(id(context)) if _MANAGERS else None


def manager_of(subscription) -> IntraProcessManager | None:
    """The manager that delivers to ``subscription``, or None."""
    for manager in _MANAGERS.values():
        if manager.local_subscription(subscription) is not None:
            return manager
    return None


def _compatible(pub_qos, sub_qos) -> bool:
    """DDS request/offer rules for the two policies that decide a match here."""
    if (
        pub_qos.reliability == ReliabilityPolicy.BEST_EFFORT
        and sub_qos.reliability == ReliabilityPolicy.RELIABLE
    ):
        return False
    return not (
        pub_qos.durability == DurabilityPolicy.VOLATILE
        and sub_qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    )


def _depth(qos) -> int:
    if qos.history == HistoryPolicy.KEEP_ALL:
        return KEEP_ALL_LIMIT
    return max(1, int(qos.depth))


class _LocalSubscription:
    """A subscription of this process: its buffer and how its callback takes a message."""

    __slots__ = (
        'subscription', 'node', 'topic', 'msg_type', 'raw', 'qos', 'buffer', 'with_info',
        'polled', 'alive', 'taken', 'outside', 'outside_asked_ns', 'manager',
    )  # fmt: skip

    def __init__(self, node, subscription) -> None:
        self.subscription = subscription
        self.node = node
        self.topic = subscription.topic_name
        self.msg_type = subscription.msg_type
        self.raw = bool(subscription.raw)
        self.qos = subscription.qos_profile
        self.buffer: deque = deque(maxlen=_depth(self.qos))
        self.with_info = False
        self.polled = False
        self.alive = True
        self.taken = 0  # messages handed to the callback so far
        self.outside = 0  # publishers outside this process matched in DDS, when last asked
        self.outside_asked_ns = -OUTSIDE_CHECK_NS

    def outside_publishers(self, now_ns: int) -> int:
        """Publishers matched in DDS (outside this process), at most OUTSIDE_CHECK_NS old:
        only then can its middleware queue hold anything."""
        if now_ns - self.outside_asked_ns >= OUTSIDE_CHECK_NS:
            self.outside_asked_ns = now_ns
            self.outside = self.subscription.get_publisher_count()
        return self.outside


class IntraProcessPublisher:
    """What a node holds instead of the rclpy publisher in a composed process.

    ``publish`` accepts what rclpy's does (a message of the publisher's type, or its
    serialised bytes); everything else is passed to the rclpy publisher.
    """

    def __init__(self, manager: IntraProcessManager, publisher) -> None:
        self._manager = manager
        self._publisher = publisher
        self.topic = publisher.topic_name
        self.msg_type = publisher.msg_type
        self.qos_profile = publisher.qos_profile
        self._latched = publisher.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        self.history: deque = deque(maxlen=_depth(publisher.qos_profile)) if self._latched else None
        self.local: list[_LocalSubscription] = []  # compatible subscriptions of this process
        self.sequence = 0
        self.egress_pending = False
        self.sent_to_dds = 0
        self.delivered = 0
        self._outside = 0  # subscriptions outside this process matched in DDS, when last asked
        self._outside_asked_ns = -OUTSIDE_CHECK_NS

    def outside_subscribers(self, now_ns: int) -> int:
        """Subscriptions matched in DDS (outside this process), at most OUTSIDE_CHECK_NS old."""
        if now_ns - self._outside_asked_ns >= OUTSIDE_CHECK_NS:
            self._outside_asked_ns = now_ns
            self._outside = self._publisher.get_subscription_count()
        return self._outside

    @property
    def publisher(self):
        """The rclpy publisher underneath."""
        return self._publisher

    @property
    def topic_name(self) -> str:
        return self.topic

    @property
    def handle(self):
        return self._publisher.handle

    def get_subscription_count(self) -> int:
        """Subscriptions matched in DDS (outside this process, at most OUTSIDE_CHECK_NS old)
        plus those of this process and the taps that want the topic."""
        return (
            self.outside_subscribers(time.monotonic_ns())
            + len(self.local)
            + self._manager.taps_wanting(self.topic)
        )

    def publish(self, msg) -> None:
        if not isinstance(msg, (bytes, self.msg_type)):
            raise TypeError(f'Expected {self.msg_type}, got {type(msg)}')
        self._manager.publish(self, msg)

    def destroy(self) -> None:
        self._manager.remove_publisher(self)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._publisher, name)


class IntraProcessManager:
    """Local subscriptions by topic, their buffers, the dispatch queue and the DDS egress."""

    def __init__(self) -> None:
        self._subscriptions: dict[int, _LocalSubscription] = {}  # by id(rclpy subscription)
        self._by_topic: dict[str, list[_LocalSubscription]] = {}
        self._publishers: dict[str, list[IntraProcessPublisher]] = {}
        self._queue: deque[_LocalSubscription] = deque()  # one entry per message handed out
        self._egress: list[tuple[IntraProcessPublisher, Any]] = []
        self.on_callback_error: Callable[[Any, BaseException], None] | None = None
        self.dispatched = 0
        self.callback_errors = 0
        # Taps: (node, function(publisher, message, info), wants(topic)) called with every
        # message published in the process, where it is published (the composed recorder).
        self._taps: list[tuple[Any, Callable, Callable[[str], bool]]] = []

    # ---- registry --------------------------------------------------------------------

    def add_subscription(self, node, subscription) -> None:
        local = _LocalSubscription(node, subscription)
        from rclpy.subscription import Subscription

        local.with_info = subscription._callback_type is Subscription.CallbackType.WithMessageInfo
        local.manager = self
        self._subscriptions[id(subscription)] = local
        subscription._smc_local = local  # the executor's fast path (tick_executor.take_pending)
        self._by_topic.setdefault(local.topic, []).append(local)
        for pub in self._publishers.get(local.topic, ()):
            if self._matches(pub, local):
                pub.local.append(local)
                if pub.history and local.qos.durability == DurabilityPolicy.TRANSIENT_LOCAL:
                    for msg, info in pub.history:  # late joiner: the latched history
                        self._hand(local, pub, self._convert(msg, local), info)

    def remove_subscription(self, subscription) -> None:
        local = self._subscriptions.pop(id(subscription), None)
        if local is None:
            return
        subscription._smc_local = None
        local.alive = False
        local.buffer.clear()
        topic_subs = self._by_topic.get(local.topic, [])
        if local in topic_subs:
            topic_subs.remove(local)
        for pub in self._publishers.get(local.topic, ()):
            if local in pub.local:
                pub.local.remove(local)

    def add_publisher(self, publisher) -> IntraProcessPublisher:
        pub = IntraProcessPublisher(self, publisher)
        self._publishers.setdefault(pub.topic, []).append(pub)
        pub.local = [s for s in self._by_topic.get(pub.topic, ()) if self._matches(pub, s)]
        return pub

    def remove_publisher(self, pub: IntraProcessPublisher) -> None:
        pubs = self._publishers.get(pub.topic, [])
        if pub in pubs:
            pubs.remove(pub)
        self._egress = [(p, m) for p, m in self._egress if p is not pub]

    @staticmethod
    def _matches(pub: IntraProcessPublisher, local: _LocalSubscription) -> bool:
        return pub.msg_type is local.msg_type and _compatible(pub.qos_profile, local.qos)

    def quarantine(self, node) -> None:
        """Deliver nothing more to ``node`` (its callback raised; see TickExecutor)."""
        for local in self._subscriptions.values():
            if local.node is node:
                local.alive = False
                local.buffer.clear()
        self.remove_tap(node)

    def add_tap(
        self,
        node,
        tap: Callable[[IntraProcessPublisher, Any, dict], None],
        wants: Callable[[str], bool],
    ) -> None:
        """Call ``tap(publisher, message, info)`` with every message published in this
        process, as it is published (before any subscription has it); a publisher counts the
        tap as a subscription of the topics it ``wants`` (``get_subscription_count``). For a
        recorder: it sees every message, whatever a queue's depth. A tap that raises is
        removed (its node reported as a callback error); the publisher is not concerned."""
        self._taps.append((node, tap, wants))

    def remove_tap(self, node) -> None:
        self._taps = [entry for entry in self._taps if entry[0] is not node]

    def latched(self, topic: str) -> list[tuple[IntraProcessPublisher, Any, dict]]:
        """What a late-joining transient-local subscription of ``topic`` would get from this
        process's publishers: their kept history, oldest first, per publisher."""
        return [
            (pub, msg, info)
            for pub in self._publishers.get(topic, [])
            if pub.history is not None
            for msg, info in pub.history
        ]

    def taps_wanting(self, topic: str) -> int:
        return sum(1 for _, _, wants in self._taps if wants(topic))

    def local_subscription(self, subscription) -> _LocalSubscription | None:
        return self._subscriptions.get(id(subscription))

    def local_publishers(self, subscription) -> int:
        """Publishers of this process that hand their messages to ``subscription`` (DDS does
        not match them here: ``get_publisher_count`` counts only those outside)."""
        local = self._subscriptions.get(id(subscription))
        if local is None:
            return 0
        return sum(1 for pub in self._publishers.get(local.topic, ()) if local in pub.local)

    # ---- publishing ------------------------------------------------------------------

    def publish(self, pub: IntraProcessPublisher, msg) -> None:
        """Hand ``msg`` to the local subscriptions, then (later) to DDS if needed."""
        if pub.egress_pending:
            self.flush()  # never two messages of one publisher waiting: DDS stays in order
        pub.sequence += 1
        now_ns = time.time_ns()
        info = {
            'source_timestamp': now_ns,
            'received_timestamp': now_ns,
            'publication_sequence_number': pub.sequence,
            'reception_sequence_number': pub.sequence,
            DELIVERED_IN_PROCESS: True,
        }
        if pub.history is not None:
            pub.history.append((msg, info))
        for node, tap, _ in self._taps:
            try:
                tap(pub, msg, info)
            except Exception as exc:  # the tap's node fails, not the publisher
                self.remove_tap(node)
                self.callback_errors += 1
                if self.on_callback_error is None:
                    raise
                self.on_callback_error(node, exc)
        if pub.local:
            self._hand_all(pub, msg, info)
        if pub.history is not None or pub.outside_subscribers(time.monotonic_ns()):
            self._egress.append((pub, msg))
            pub.egress_pending = True
            if not self._queue:
                self.flush()  # nothing local to run first: send now

    def _hand_all(self, pub: IntraProcessPublisher, msg, info) -> None:
        """``msg`` to every local subscription of ``pub``, converted at most once each way."""
        as_bytes = msg if isinstance(msg, bytes) else None
        as_object = None if as_bytes is not None else msg
        queue = self._queue
        for local in pub.local:
            if not local.alive:
                continue
            if local.polled:
                local.buffer.append((msg, info))  # converted only if taken (run)
                continue
            if local.raw:
                if as_bytes is None:
                    as_bytes = serialize_message(msg)
                local.buffer.append((as_bytes, info))
            else:
                if as_object is None:
                    as_object = deserialize_message(msg, local.msg_type)
                local.buffer.append((as_object, info))
            if not local.polled:
                queue.append(local)
        pub.delivered += len(pub.local)

    @staticmethod
    def _convert(msg, local: _LocalSubscription):
        if local.raw and not isinstance(msg, bytes):
            return serialize_message(msg)
        if not local.raw and isinstance(msg, bytes):
            return deserialize_message(msg, local.msg_type)
        return msg

    def _hand(self, local: _LocalSubscription, pub: IntraProcessPublisher, msg, info) -> None:
        if not local.alive:
            return
        local.buffer.append((msg, info))
        pub.delivered += 1
        if not local.polled:
            self._queue.append(local)

    def flush(self) -> None:
        """Send what waits for DDS, in publication order."""
        egress, self._egress = self._egress, []
        for pub, msg in egress:
            pub.egress_pending = False
            try:
                pub.publisher.publish(msg)
            except Exception:  # a destroyed publisher or a context shut down meanwhile
                if pub.publisher.handle is not None:
                    LOG.debug('intra-process egress on %s failed', pub.topic, exc_info=True)
                continue
            pub.sent_to_dds += 1

    # ---- the executor's side ---------------------------------------------------------

    def set_polled(self, subscription, polled: bool) -> None:
        local = self._subscriptions.get(id(subscription))
        if local is None or local.polled == polled:
            return
        local.polled = polled
        if not polled:
            self._queue.extend([local] * len(local.buffer))

    @property
    def pending(self) -> bool:
        """Messages wait for a callback (not polled)."""
        return bool(self._queue)

    def dispatch(self, deadline_ns: int | None = None) -> int:
        """Run the callbacks of the buffered messages in publication order; the count.

        Messages published by those callbacks are run too, in the same turn, until none is
        left or ``deadline_ns`` (monotonic) passes; then the DDS egress is sent.
        """
        queue = self._queue
        count = 0
        while queue:
            local = queue.popleft()
            if local.polled or not local.buffer or not local.alive:
                continue  # polled meanwhile, or its oldest message was dropped (KEEP_LAST)
            self.run(local)
            count += 1
            if deadline_ns is not None and not count % 16 and time.monotonic_ns() >= deadline_ns:
                break
        if not queue:
            self.flush()
        self.dispatched += count
        return count

    def run(self, local: _LocalSubscription) -> None:
        """Run ``local``'s callback for its oldest buffered message (there is one)."""
        msg, info = local.buffer.popleft()
        if local.raw != isinstance(msg, bytes):  # buffered while polled, as published
            msg = self._convert(msg, local)
        local.taken += 1
        try:
            if local.with_info:
                local.subscription.callback(msg, info)
            else:
                local.subscription.callback(msg)
        except Exception as exc:  # one node's fault must not stop the others
            self.callback_errors += 1
            handler = self.on_callback_error
            if handler is None:
                raise
            handler(local.node, exc)
