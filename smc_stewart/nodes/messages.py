"""Topic names, joint names, QoS and message <-> array conversion (ARCHITECTURE.md section 2).

The only place that knows the wire layout: nodes call these helpers and hand numpy arrays
to core objects. Message objects are built once and refilled every tick.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from sensor_msgs.msg import JointState

N_LIMBS = 6
BASE_FRAME = 'base'
PLATFORM_FRAME = 'platform'

# Topics (contract).
POSE_SETPOINT = '/platform/pose_setpoint'
POSE_REFERENCE = '/platform/pose_reference'
POSE_MEASURED = '/platform/pose'
LIMBS_REFERENCE = '/limbs/reference'
LIMBS_STATE = '/limbs/state'
MARKERS = '/platform/markers'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
# Topics of ours beyond the contract.
SETPOINT_STATUS = '/platform/setpoint_status'  # DiagnosticStatus: verdict on each setpoint
ENABLED = '/platform/enabled'  # std_msgs/Bool, latched: False while the bridge holds
POSE_TRUE = '/sim/platform/pose'  # sim back-end only: FK of the true (noise-free) limb lengths
ENABLE_SERVICE = '/bridge/enable'  # std_srvs/Trigger: explicit re-enable after a safe hold
START_SERVICE = '/bridge/start'  # std_srvs/Trigger: start lockstep ticking (autostart false)


def command_topic(limb: int) -> str:
    """``/limb_<i>/command`` for limb 1..6."""
    return f'/limb_{limb}/command'


REFERENCE_JOINTS = [f'limb_{i}' for i in range(1, N_LIMBS + 1)]
STATE_JOINTS = [
    name for i in range(1, N_LIMBS + 1) for name in (f'limb_{i}_macro', f'limb_{i}_tip')
]


def command_joints(limb: int) -> list[str]:
    return [f'limb_{limb}_motor', f'limb_{limb}_piezo']


# The control loop: every sample matters and lockstep must not lose one.
CONTROL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# Setpoints and their verdicts: reliable, a short queue.
SETPOINT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# Latched state (enabled flag): a late joiner gets the last value.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int, out: Time | None = None) -> Time:
    out = out if out is not None else Time()
    out.sec, out.nanosec = divmod(int(ns), 1_000_000_000)
    return out


def make_joint_state(names: list[str], frame_id: str = '') -> JointState:
    msg = JointState()
    msg.header.frame_id = frame_id
    msg.name = list(names)
    return msg


def fill_pose(msg: PoseStamped, position_m, quaternion_xyzw, stamp_ns: int) -> PoseStamped:
    ns_to_stamp(stamp_ns, msg.header.stamp)
    p = msg.pose.position
    p.x, p.y, p.z = (float(v) for v in position_m)
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = (float(v) for v in quaternion_xyzw)
    return msg


def pose_arrays(msg: PoseStamped) -> tuple[np.ndarray, np.ndarray]:
    """(position_m (3,), quaternion_xyzw (4,)) of a PoseStamped."""
    p = msg.pose.position
    q = msg.pose.orientation
    return np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w])


def state_arrays(msg: JointState) -> tuple[np.ndarray, np.ndarray]:
    """(macro_position_m (6,), tip_position_m (6,)) from ``/limbs/state``.

    Positions are looked up by joint name, so a publisher's order does not matter; a message
    that lacks a joint raises ``KeyError`` naming it.
    """
    if list(msg.name) == STATE_JOINTS:
        values = np.asarray(msg.position, dtype=float).reshape(N_LIMBS, 2)
        return values[:, 0].copy(), values[:, 1].copy()
    index = {name: i for i, name in enumerate(msg.name)}
    pos = np.asarray(msg.position, dtype=float)
    macro = np.array([pos[index[f'limb_{i}_macro']] for i in range(1, N_LIMBS + 1)])
    tip = np.array([pos[index[f'limb_{i}_tip']] for i in range(1, N_LIMBS + 1)])
    return macro, tip


def reference_arrays(msg: JointState) -> tuple[np.ndarray, np.ndarray]:
    """(elongation_m (6,), velocity_m_s (6,)) from ``/limbs/reference``."""
    pos = np.asarray(msg.position, dtype=float)
    vel = np.asarray(msg.velocity, dtype=float) if len(msg.velocity) else np.zeros(N_LIMBS)
    if list(msg.name) == REFERENCE_JOINTS:
        return pos, vel
    index = {name: i for i, name in enumerate(msg.name)}
    order = [index[name] for name in REFERENCE_JOINTS]
    return pos[order], vel[order]


def diagnostic_status(
    name: str, level: int, message: str, values: dict, hardware_id: str = 'smc_stewart'
) -> DiagnosticStatus:
    """A DiagnosticStatus with ``values`` rendered as key/value strings (floats as %.6g)."""
    status = DiagnosticStatus()
    status.name = name
    status.level = bytes([level]) if isinstance(level, int) else level
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=_format_value(v)) for k, v in values.items()]
    return status


def _format_value(value) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, (list, tuple, np.ndarray)):
        return '[' + ', '.join(_format_value(float(v)) for v in value) + ']'
    return str(value)
