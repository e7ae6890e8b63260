"""Test helper process: observe or poke the running graph, print one JSON line.

probe.py pose TOPIC                 newest PoseStamped on TOPIC
probe.py wait-hold TIMEOUT_S        wait for /platform/enabled false; bridge diagnostics
                                    and the /limbs/state outputs at that moment
probe.py enable                     call /bridge/enable
probe.py running TIMEOUT_S          wait until the bridge reports state running
"""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from smc_stewart.nodes import messages as m


def spin_until(node, predicate, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not predicate():
        rclpy.spin_once(node, timeout_sec=0.02)
    return predicate()


def main():
    rclpy.init()
    node = rclpy.create_node('smc_test_probe')
    out = {}
    verb = sys.argv[1]
    bridge = {}
    state = {}
    enabled = []

    def on_diag(msg):
        for s in msg.status:
            if s.name == 'bridge':
                bridge.clear()
                bridge.update({kv.key: kv.value for kv in s.values})
                bridge['_level'] = s.level[0]
                bridge['_message'] = s.message

    def on_state(msg):
        state['effort'] = list(msg.effort)
        state['stamp_ns'] = m.stamp_to_ns(msg.header.stamp)

    node.create_subscription(DiagnosticArray, m.DIAGNOSTICS, on_diag, 50)
    node.create_subscription(JointState, m.LIMBS_STATE, on_state, m.CONTROL_QOS)
    node.create_subscription(Bool, m.ENABLED, lambda msg: enabled.append(msg.data), m.LATCHED_QOS)
    if verb == 'pose':
        poses = []
        node.create_subscription(PoseStamped, sys.argv[2], poses.append, m.CONTROL_QOS)
        ok = spin_until(node, lambda: len(poses) >= 3, 20.0)
        if ok:
            p = poses[-1].pose.position
            q = poses[-1].pose.orientation
            out = {'position_m': [p.x, p.y, p.z], 'quaternion_xyzw': [q.x, q.y, q.z, q.w]}
    elif verb == 'running':
        ok = spin_until(node, lambda: bridge.get('state') == 'running', float(sys.argv[2]))
        out = {'bridge': bridge}
    elif verb == 'wait-hold':
        ok = spin_until(
            node,
            lambda: enabled and enabled[-1] is False and bridge.get('state') == 'holding',
            float(sys.argv[2]),
        )
        spin_until(node, lambda: False, 0.3)  # a few more state messages
        out = {'bridge': bridge, 'effort': state.get('effort'), 'enabled': enabled}
    elif verb == 'enable':
        client = node.create_client(Trigger, m.ENABLE_SERVICE)
        ok = client.wait_for_service(timeout_sec=10.0)
        if ok:
            future = client.call_async(Trigger.Request())
            ok = spin_until(node, future.done, 10.0)
            if ok:
                out = {'success': future.result().success, 'message': future.result().message}
    else:
        raise SystemExit(f'unknown verb {verb}')
    print(json.dumps({'ok': bool(ok), **out}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
