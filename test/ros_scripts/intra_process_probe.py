"""Test helper process: GraphNodes composed in one process, with or without intra-process delivery.

Usage: intra_process_probe.py --intra-process on|off [--count N] [--wait-outside S]
                               [--record DIR]

Nodes in this process (one TickExecutor):
- ``talker`` publishes ``/ipc/numbers`` (sensor_msgs/JointState, position [k], RELIABLE depth
  10) as bytes (raw CDR) and ``/ipc/latched`` (std_msgs/String, TRANSIENT_LOCAL depth 1) as
  an object before any listener exists, then N messages on ``/ipc/numbers``, one per spin;
- ``listener_raw`` (raw subscription, depth 10), ``listener_obj`` (message objects, depth 10)
  on ``/ipc/numbers``; ``listener_shallow`` (depth 3, polled: read only at the end) on it too;
- ``late`` subscribes ``/ipc/latched`` TRANSIENT_LOCAL after it was published;
- ``burst``: after the N single messages, 20 more in one callback, without spinning.

``--record DIR``: also a ``recorder`` node (nodes/recorder.py, the bag written by a child
process, as the composed container runs it) recording both topics into DIR.

``--wait-outside S``: first wait up to S s until a subscriber outside the process is matched
on ``/ipc/numbers`` (a second process started by the test), so it can get every message.
Prints one JSON object with what each listener received (positions), whether each message was
handled in the turn it was published (before the next spin), the manager's DDS egress count,
and the matched-subscription counts.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('--intra-process', choices=('on', 'off'), required=True)
    parser.add_argument('--count', type=int, default=50)
    parser.add_argument('--wait-outside', type=float, default=0.0)
    parser.add_argument('--record', default=None)
    args = parser.parse_args()
    on = args.intra_process == 'on'

    from smc_stewart.nodes import intra_process

    if on:
        assert intra_process.participant_profile() is not None
    import numpy as np
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from smc_stewart.nodes import cdr
    from smc_stewart.nodes.common import GraphNode
    from smc_stewart.nodes.tick_executor import TickExecutor, set_polled, take_pending

    rclpy.init()
    if on:
        intra_process.install(rclpy.get_default_context())
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    layout = cdr.JointStateLayout(['k'], n_position=1)
    executor = TickExecutor(housekeeping_period_s=0.01)
    talker = GraphNode('talker')
    numbers = talker.create_publisher(JointState, '/ipc/numbers', reliable)
    latch = talker.create_publisher(String, '/ipc/latched', latched)
    latch.publish(String(data='latched before any listener'))
    got: dict[str, list[float]] = {'raw': [], 'obj': [], 'shallow': [], 'late': []}
    turn = {'published': 0, 'handled_late': 0}

    def on_raw(data: bytes) -> None:
        value = float(layout.decode(data).position[0])
        got['raw'].append(value)
        if turn['published'] > 0 and value != turn['published']:
            turn['handled_late'] += 1

    raw_node = GraphNode('listener_raw')
    raw_node.create_subscription(JointState, '/ipc/numbers', on_raw, reliable, raw=True)
    obj_node = GraphNode('listener_obj')
    obj_node.create_subscription(
        JointState, '/ipc/numbers', lambda m: got['obj'].append(float(m.position[0])), reliable
    )
    shallow_node = GraphNode('listener_shallow')
    shallow = shallow_node.create_subscription(
        JointState,
        '/ipc/numbers',
        lambda m: got['shallow'].append(float(m.position[0])),
        QoSProfile(depth=3, reliability=ReliabilityPolicy.RELIABLE),
    )
    set_polled(shallow)
    nodes = [talker, raw_node, obj_node, shallow_node]
    recorder = None
    if args.record:
        from rclpy.parameter import Parameter

        from smc_stewart.nodes.recorder import RecorderNode

        recorder = RecorderNode(
            [
                Parameter('output_dir', value=args.record),
                Parameter('topics', value=['/ipc/numbers', '/ipc/latched']),
            ],
            recording_in_child_process=True,
        )
        nodes.append(recorder)
    for node in nodes:
        executor.add_node(node)

    def spin_for(seconds: float, until=lambda: False) -> bool:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not until():
            executor.spin_once(timeout_sec=0.01)
        return until()

    # Off: DDS must match the local endpoints first (discovery), as separate processes do.
    listeners = 3 if recorder is None else 4
    spin_for(10.0, lambda: on or numbers.get_subscription_count() >= listeners)
    if args.wait_outside:
        # On: only outside subscribers count in DDS (the local ones are matched directly).
        local = 0 if on else listeners
        spin_for(args.wait_outside, lambda: numbers.publisher.get_subscription_count() > local
                 if on else numbers.get_subscription_count() > local)  # fmt: skip
    late_node = GraphNode('late')
    late_node.create_subscription(String, '/ipc/latched', lambda m: got['late'].append(m.data),
                                  latched)  # fmt: skip
    nodes.append(late_node)
    executor.add_node(late_node)
    for k in range(1, args.count + 1):
        turn['published'] = float(k)
        numbers.publish(layout.encode(k, position=np.array([float(k)])))
        executor.spin_once(timeout_sec=0.0 if on else 0.05)
    spin_for(3.0, lambda: len(got['raw']) >= args.count and len(got['obj']) >= args.count)
    turn['published'] = -1.0  # a burst: 20 messages before the next spin

    def burst() -> None:
        timer.cancel()  # once
        for k in range(args.count + 1, args.count + 21):
            numbers.publish(layout.encode(k, position=np.array([float(k)])))

    timer = talker.create_timer(0.001, burst)
    spin_for(2.0, lambda: bool(got['raw']) and got['raw'][-1] >= args.count + 20)
    spin_for(1.0, lambda: len(got['late']) >= 1)
    take_pending(shallow)
    if recorder is not None:
        spin_for(3.0, lambda: recorder.received >= args.count + 21)
        recorder.close()
    manager = intra_process.manager_for(rclpy.get_default_context())
    result = {
        'intra_process': on,
        'raw': got['raw'],
        'obj': got['obj'],
        'shallow': got['shallow'],
        'late': got['late'],
        'handled_in_a_later_turn': turn['handled_late'],
        'sent_to_dds': numbers.sent_to_dds if on else None,
        'dds_subscription_count': numbers.publisher.get_subscription_count()
        if on
        else numbers.get_subscription_count(),
        'dispatched': manager.dispatched if manager else None,
        'recorded': None if recorder is None else recorder.received,
    }
    if args.wait_outside:
        # Reliable delivery to the outside subscriber completes before this writer goes away.
        numbers.publisher.wait_for_all_acked(Duration(seconds=10))
    print(json.dumps(result), flush=True)
    for node in nodes:
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
