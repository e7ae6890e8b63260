"""QoS, wire layouts and message <-> array conversion of the graph (ARCHITECTURE.md section 2).

The only place that knows the wire layout: nodes call these helpers and hand numpy arrays
to core objects. The per-tick topics travel as raw CDR both ways: the layouts below (see
:mod:`smc_stewart.nodes.cdr`) encode what the nodes publish, and :class:`RawReader` decodes
what they take, falling back to rclpy's deserialisation for a message of another shape.

The names (topics, services, frames, joints) and shared constants are defined once, without
rclpy, in :mod:`smc_stewart.interfaces`; this module re-exports them (``messages.LIMBS_STATE``)
so the nodes find them beside the QoS profiles.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from smc_stewart.bag import schemas
from smc_stewart.bag.errors import BagError
from smc_stewart.interfaces import (  # noqa: F401 (re-exported: messages.POSE_SETPOINT, ...)
    BASE_FRAME,
    CLOCK,
    DIAGNOSTICS,
    ENABLE_SERVICE,
    ENABLED,
    HOLD_SERVICE,
    LIMB_NUMBERS,
    LIMBS_REFERENCE,
    LIMBS_STATE,
    MARKERS,
    N_LIMBS,
    NS_PER_S,
    PLATFORM_FRAME,
    POSE_MEASURED,
    POSE_REFERENCE,
    POSE_SETPOINT,
    POSE_TRUE,
    REFERENCE_JOINTS,
    SERVICES,
    SETPOINT_STATUS,
    START_SERVICE,
    STATE_JOINTS,
    TIP_JOINTS,
    TOPICS,
    WRENCH_SETPOINT,
    command_joints,
    command_topic,
    macro_joint,
    ns_to_sec_nanosec,
    reference_joint,
    sec_nanosec_to_ns,
    tip_joint,
)
from smc_stewart.nodes import cdr

# The wire layouts of the per-tick messages this package publishes (ARCHITECTURE.md section 2).
STATE_LAYOUT = cdr.JointStateLayout(
    STATE_JOINTS, BASE_FRAME, n_position=2 * N_LIMBS, n_effort=2 * N_LIMBS
)
REFERENCE_LAYOUT = cdr.JointStateLayout(
    REFERENCE_JOINTS, BASE_FRAME, n_position=N_LIMBS, n_velocity=N_LIMBS
)
COMMAND_LAYOUTS = {
    limb: cdr.JointStateLayout(command_joints(limb), n_effort=2) for limb in LIMB_NUMBERS
}
POSE_LAYOUT = cdr.PoseStampedLayout(BASE_FRAME)
CLOCK_LAYOUT = cdr.ClockLayout()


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
    return sec_nanosec_to_ns(stamp.sec, stamp.nanosec)


def ns_to_stamp(ns: int, out: Time | None = None) -> Time:
    out = out if out is not None else Time()
    out.sec, out.nanosec = ns_to_sec_nanosec(ns)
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
    macro = np.array([pos[index[macro_joint(i)]] for i in LIMB_NUMBERS])
    tip = np.array([pos[index[tip_joint(i)]] for i in LIMB_NUMBERS])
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


# ---- raw per-tick messages: (fast) fixed layout, else rclpy -------------------------------


def state_from_layout(sample: cdr.JointStateSample):
    """``/limbs/state`` as (stamp_ns, macro_position_m (6,), tip_position_m (6,), effort (6, 2))."""
    values = sample.position.reshape(N_LIMBS, 2)
    return sample.stamp_ns, values[:, 0], values[:, 1], sample.effort.reshape(N_LIMBS, 2)


def state_from_message(msg: JointState):
    macro, tip = state_arrays(msg)
    effort = np.asarray(msg.effort, dtype=float).reshape(N_LIMBS, 2)
    return stamp_to_ns(msg.header.stamp), macro, tip, effort


def reference_from_layout(sample: cdr.JointStateSample):
    """``/limbs/reference`` as (stamp_ns, elongation_m (6,), velocity_m_s (6,))."""
    return sample.stamp_ns, sample.position, sample.velocity


def reference_from_message(msg: JointState):
    pos, vel = reference_arrays(msg)
    return stamp_to_ns(msg.header.stamp), pos, vel


def command_from_layout(sample: cdr.JointStateSample):
    """``/limb_<i>/command`` as (stamp_ns, current_a, voltage_v)."""
    return sample.stamp_ns, float(sample.effort[0]), float(sample.effort[1])


def command_from_message(msg: JointState):
    return stamp_to_ns(msg.header.stamp), float(msg.effort[0]), float(msg.effort[1])


def pose_from_layout(sample: cdr.PoseSample):
    """A PoseStamped as (stamp_ns, position_m (3,), quaternion_xyzw (4,))."""
    return sample


def pose_from_message(msg: PoseStamped):
    return (stamp_to_ns(msg.header.stamp), *pose_arrays(msg))


class RawReader:
    """Decodes the raw CDR of one per-tick topic (a ``raw=True`` subscription's bytes).

    Bytes in ``layout`` (what this package publishes) are read directly; anything else (a
    third-party publisher with other joint names, order or frame, big endian) is
    deserialised by rclpy and converted by name, as before. Bytes that neither can read,
    or a message that lacks a joint, are refused: :meth:`__call__` returns None and the
    first refusal (then every 1000th) is logged with the reason. Never raises on input.

    Parameters
    ----------
    topic : str
        For the log lines.
    layout : cdr layout
        The expected layout.
    msg_type : type
        The ROS message type, for rclpy's deserialisation.
    from_layout, from_message : callables
        Convert a decoded layout sample, or a deserialised message, to the caller's tuple.
    logger : rclpy logger
    fast : callable, optional
        Reads the caller's tuple from bytes in the layout directly (a layout's ``picker``),
        None for any other; then ``from_layout`` is not used.
    """

    def __init__(
        self, topic, layout, msg_type, from_layout, from_message, logger, fast=None
    ) -> None:
        self.topic = topic
        self._layout = layout
        self._msg_type = msg_type
        self._from_layout = from_layout
        self._from_message = from_message
        self._logger = logger
        self._fast = fast
        self.deserialised = 0  # messages not in the layout, read through rclpy
        self.refused = 0

    def __call__(self, data: bytes):
        fast = self._fast
        if fast is not None:
            result = fast(data)  # the values wanted, read straight from the bytes
            if result is not None:
                return result
        else:
            sample = self._layout.decode(data)
            if sample is not None:
                return self._from_layout(sample)
        self.deserialised += 1
        if self.deserialised == 1:
            self._logger.info(
                f'{self.topic}: a message not in the layout {self._layout.describe()}; '
                'such messages are deserialised by rclpy and read by joint name (slower)'
            )
        try:
            return self._from_message(deserialize_message(data, self._msg_type))
        except (_rclpy.RMWError, KeyError, IndexError, TypeError, ValueError) as exc:
            self.refused += 1
            if self.refused == 1 or self.refused % 1000 == 0:
                self._logger.warning(
                    f'{self.topic}: message refused ({self.refused} so far): '
                    f'{type(exc).__name__}: {exc}'
                )
            return None


# One reader per per-tick input: topic, layout, type and conversions belong together here.


def state_reader(logger) -> RawReader:
    """``/limbs/state`` -> (stamp_ns, macro (6,), tip (6,), effort (6, 2))."""
    return RawReader(
        LIMBS_STATE, STATE_LAYOUT, JointState, state_from_layout, state_from_message, logger
    )


def reference_reader(logger) -> RawReader:
    """``/limbs/reference`` -> (stamp_ns, elongation_m (6,), velocity_m_s (6,))."""
    return RawReader(
        LIMBS_REFERENCE, REFERENCE_LAYOUT, JointState, reference_from_layout,
        reference_from_message, logger,
    )  # fmt: skip


def command_reader(limb: int, logger) -> RawReader:
    """``/limb_<limb>/command`` -> (stamp_ns, current_a, voltage_v)."""
    layout = COMMAND_LAYOUTS[limb]
    return RawReader(
        command_topic(limb), layout, JointState, command_from_layout, command_from_message,
        logger, fast=layout.picker([('effort', 0, 2)]),
    )  # fmt: skip


def limb_state_reader(limb: int, logger) -> RawReader:
    """One limb's part of ``/limbs/state``: (stamp_ns, macro_m, tip_m, applied current A,
    applied voltage V), floats (the limb controller's per-tick input)."""
    i = limb - 1

    def from_message(msg: JointState):
        stamp_ns, macro, tip, effort = state_from_message(msg)
        return stamp_ns, float(macro[i]), float(tip[i]), float(effort[i, 0]), float(effort[i, 1])

    return RawReader(
        LIMBS_STATE, STATE_LAYOUT, JointState, None, from_message, logger,
        fast=STATE_LAYOUT.picker([('position', 2 * i, 2), ('effort', 2 * i, 2)]),
    )  # fmt: skip


def limb_reference_reader(limb: int, logger) -> RawReader:
    """One limb's part of ``/limbs/reference``: (stamp_ns, elongation_m, rate_m_s), floats."""
    i = limb - 1

    def from_message(msg: JointState):
        stamp_ns, pos, vel = reference_from_message(msg)
        return stamp_ns, float(pos[i]), float(vel[i])

    return RawReader(
        LIMBS_REFERENCE, REFERENCE_LAYOUT, JointState, None, from_message, logger,
        fast=REFERENCE_LAYOUT.picker([('position', i, 1), ('velocity', i, 1)]),
    )  # fmt: skip


def pose_reader(topic: str, logger) -> RawReader:
    """A PoseStamped topic in frame ``base`` -> (stamp_ns, position_m, quaternion_xyzw)."""
    return RawReader(topic, POSE_LAYOUT, PoseStamped, pose_from_layout, pose_from_message, logger)


def clock_reader(logger) -> RawReader:
    """``/clock`` -> its time in ns."""
    return RawReader(CLOCK, CLOCK_LAYOUT, ClockMsg, int, lambda msg: stamp_to_ns(msg.clock), logger)


def leading_stamp_ns(data: bytes) -> int | None:
    """The header stamp (ns) of raw CDR bytes of a stamped message, or None if too short."""
    try:
        return schemas.leading_stamp_ns(data)
    except BagError:
        return None


HARDWARE_ID = 'smc_stewart'


def diagnostic_status(
    name: str, level: int, message: str, values: dict, hardware_id: str = HARDWARE_ID
) -> DiagnosticStatus:
    """A DiagnosticStatus with ``values`` rendered as key/value strings (floats as %.6g)."""
    status = DiagnosticStatus()
    status.name = name
    status.level = bytes([level]) if isinstance(level, int) else level
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=_format_value(v)) for k, v in values.items()]
    return status


def status_report(name: str, level, message: str, values: dict, hardware_id: str = HARDWARE_ID):
    """The fields of :func:`diagnostic_status` for :func:`diagnostics_bytes` and
    :func:`status_bytes` (no message objects: a node's report costs a fraction of the time)."""
    level = level[0] if isinstance(level, bytes) else int(level)
    rendered = [(str(k), _format_value(v)) for k, v in values.items()]
    return (level, name, message, hardware_id, rendered)


def diagnostics_bytes(stamp_ns: int, reports) -> bytes:
    """A serialised ``/diagnostics`` DiagnosticArray of :func:`status_report` reports."""
    return cdr.encode_diagnostic_array(stamp_ns, '', reports)


def enabled_bytes(enabled: bool) -> bytes:
    """A serialised ``/platform/enabled`` (std_msgs/Bool)."""
    return cdr.encode_bool(enabled)


def status_bytes(report) -> bytes:
    """One serialised DiagnosticStatus (``/platform/setpoint_status``) of a report."""
    return cdr.encode_diagnostic_status(report)


def _format_value(value) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, (list, tuple, np.ndarray)):
        return '[' + ', '.join(_format_value(float(v)) for v in value) + ']'
    return str(value)
