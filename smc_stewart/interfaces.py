"""Names and shared constants of the node graph: topics, services, frames, joints, limbs, ns.

The interface contract of ARCHITECTURE.md sections 2 and 7 (topic, service, frame and joint
names, the number of limbs) plus the names of ours beyond it, defined once here. Imports
nothing of ROS, so rclpy-free modules (``core/``, ``bag/``, ``hardware/``, the launcher, the
launch file, scripts) read the same names as the nodes; :mod:`smc_stewart.nodes.messages`
re-exports them next to the QoS profiles and message conversions. The names must not change:
other tools and checks depend on them (``test/test_interfaces.py`` asserts each value).
"""

from __future__ import annotations

__all__ = [
    'BASE_FRAME',
    'CLOCK',
    'DIAGNOSTICS',
    'ENABLED',
    'ENABLE_SERVICE',
    'HOLD_SERVICE',
    'LIMBS_REFERENCE',
    'LIMBS_STATE',
    'LIMB_NUMBERS',
    'MARKERS',
    'NS_PER_S',
    'N_LIMBS',
    'PLATFORM_FRAME',
    'POSE_MEASURED',
    'POSE_REFERENCE',
    'POSE_SETPOINT',
    'POSE_TRUE',
    'REFERENCE_JOINTS',
    'SERVICES',
    'SETPOINT_STATUS',
    'START_SERVICE',
    'STATE_JOINTS',
    'TIP_JOINTS',
    'TOPICS',
    'WRENCH_SETPOINT',
    'command_joints',
    'command_topic',
    'macro_joint',
    'ns_to_sec_nanosec',
    'reference_joint',
    'sec_nanosec_to_ns',
    'tip_joint',
]

N_LIMBS = 6  # a 6-SPS Stewart platform
LIMB_NUMBERS = range(1, N_LIMBS + 1)  # 1..6, as in the names below
NS_PER_S = 1_000_000_000  # nanoseconds per second; stamps are integer ns

# Frames (section 3, conventions): poses are of the platform frame in frame ``base``.
BASE_FRAME = 'base'
PLATFORM_FRAME = 'platform'

# Topics (contract, section 2).
POSE_SETPOINT = '/platform/pose_setpoint'
POSE_REFERENCE = '/platform/pose_reference'
POSE_MEASURED = '/platform/pose'
LIMBS_REFERENCE = '/limbs/reference'
LIMBS_STATE = '/limbs/state'
MARKERS = '/platform/markers'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
# Topics (contract, section 7).
WRENCH_SETPOINT = '/platform/wrench_setpoint'  # WrenchStamped in base: force mode (not yet used)
# Topics of ours beyond the contract.
SETPOINT_STATUS = '/platform/setpoint_status'  # DiagnosticStatus: verdict on each setpoint
ENABLED = '/platform/enabled'  # std_msgs/Bool, latched: False while the bridge holds
POSE_TRUE = '/sim/platform/pose'  # sim back-end only: FK of the true (noise-free) limb lengths

# Services (std_srvs/Trigger; ``/bridge/enable`` and ``/bridge/hold`` are contract, section 7).
ENABLE_SERVICE = '/bridge/enable'  # std_srvs/Trigger: explicit re-enable after a safe hold
HOLD_SERVICE = '/bridge/hold'  # std_srvs/Trigger: operator stop, latched hold (reason "operator")
START_SERVICE = '/bridge/start'  # std_srvs/Trigger: start lockstep ticking (autostart false)


def command_topic(limb: int) -> str:
    """``/limb_<i>/command`` for limb 1..6."""
    return f'/limb_{limb}/command'


# Every topic name above, the six command topics included (the limb order last).
TOPICS = (
    POSE_SETPOINT, POSE_REFERENCE, POSE_MEASURED, LIMBS_REFERENCE, LIMBS_STATE, MARKERS,
    DIAGNOSTICS, CLOCK, WRENCH_SETPOINT, SETPOINT_STATUS, ENABLED, POSE_TRUE,
    *(command_topic(limb) for limb in LIMB_NUMBERS),
)  # fmt: skip
SERVICES = (ENABLE_SERVICE, HOLD_SERVICE, START_SERVICE)


# Joint names (section 2), fixed order everywhere.
def reference_joint(limb: int) -> str:
    """``limb_<i>``: limb i's elongation from home (m) and rate (m/s) in ``/limbs/reference``."""
    return f'limb_{limb}'


def macro_joint(limb: int) -> str:
    """``limb_<i>_macro``: limb i's ball-screw position (m, encoder) in ``/limbs/state``."""
    return f'limb_{limb}_macro'


def tip_joint(limb: int) -> str:
    """``limb_<i>_tip``: limb i's tip position (m, macro + piezo) in ``/limbs/state``."""
    return f'limb_{limb}_tip'


def command_joints(limb: int) -> list[str]:
    """``[limb_<i>_motor, limb_<i>_piezo]`` of ``/limb_<i>/command`` (efforts: A, V)."""
    return [f'limb_{limb}_motor', f'limb_{limb}_piezo']


REFERENCE_JOINTS = [reference_joint(limb) for limb in LIMB_NUMBERS]
STATE_JOINTS = [name for limb in LIMB_NUMBERS for name in (macro_joint(limb), tip_joint(limb))]
TIP_JOINTS = [tip_joint(limb) for limb in LIMB_NUMBERS]


def sec_nanosec_to_ns(sec: int, nanosec: int) -> int:
    """A stamp's (sec, nanosec), as in builtin_interfaces/Time, in integer ns."""
    return int(sec) * NS_PER_S + int(nanosec)


def ns_to_sec_nanosec(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of integer ns, nanosec in [0, 1e9) (floor: -1 ns is (-1, 999999999))."""
    return divmod(int(ns), NS_PER_S)
