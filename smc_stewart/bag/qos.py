"""QoS profiles as rosbag2 (metadata version 9, ROS 2 Jazzy) serialises them.

A profile is a plain dict::

    {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',
     'durability': 'volatile', 'deadline': {'sec': 9223372036, 'nsec': 854775807},
     'lifespan': {...}, 'liveliness': 'automatic',
     'liveliness_lease_duration': {...}, 'avoid_ros_namespace_conventions': False}

Policy values are the lower-case enum names (version 9); version 8 bags carry the integer
values instead, and :func:`parse_qos_profiles` accepts both. ``metadata.yaml`` holds the list
as YAML, the MCAP channel metadata ``offered_qos_profiles`` as a YAML string of the same list.
The conversion to and from rclpy objects imports rclpy lazily, so this module also works
where rclpy is absent (reading bags).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import yaml

from smc_stewart.bag.errors import BagError
from smc_stewart.interfaces import ns_to_sec_nanosec, sec_nanosec_to_ns

__all__ = [
    'DURATION_INFINITE_NS',
    'YamlDumper',
    'dump_qos_profiles',
    'parse_qos_profiles',
    'qos_dict_from_rclpy',
    'rclpy_qos_from_dicts',
]

DURATION_INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE, {9223372036 s, 854775807 ns}

# Integer values of the rmw enums (metadata version <= 8) -> version 9 names.
_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown'}
_POLICIES = {
    'history': _HISTORY,
    'reliability': _RELIABILITY,
    'durability': _DURABILITY,
    'liveliness': _LIVELINESS,
}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')


class YamlDumper(yaml.SafeDumper):
    """Safe YAML without anchors/aliases (rosbag2's yaml-cpp neither writes nor needs them)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _duration_dict(ns: int) -> dict[str, int]:
    sec, nsec = ns_to_sec_nanosec(min(int(ns), DURATION_INFINITE_NS))
    return {'sec': sec, 'nsec': nsec}


def _duration_ns(value: Mapping[str, Any]) -> int:
    return sec_nanosec_to_ns(value['sec'], value['nsec'])


def qos_dict_from_rclpy(profile: Any) -> dict[str, Any]:
    """Version 9 dict of an rclpy ``QoSProfile`` (e.g. of ``get_publishers_info_by_topic``)."""
    return {
        'history': profile.history.name.lower(),
        'depth': int(profile.depth),
        'reliability': profile.reliability.name.lower(),
        'durability': profile.durability.name.lower(),
        'deadline': _duration_dict(profile.deadline.nanoseconds),
        'lifespan': _duration_dict(profile.lifespan.nanoseconds),
        'liveliness': profile.liveliness.name.lower(),
        'liveliness_lease_duration': _duration_dict(profile.liveliness_lease_duration.nanoseconds),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


def _normalise(profile: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, names in _POLICIES.items():
        value = profile[key]
        if isinstance(value, int) and not isinstance(value, bool):
            value = names.get(value, 'unknown')
        value = str(value).lower()
        if value not in names.values():
            raise BagError(f"QoS {key} '{value}' is not one of {sorted(names.values())}")
        out[key] = value
    out['depth'] = int(profile['depth'])
    for key in _DURATIONS:
        out[key] = _duration_dict(_duration_ns(profile[key]))
    out['avoid_ros_namespace_conventions'] = bool(profile['avoid_ros_namespace_conventions'])
    return out


def dump_qos_profiles(profiles: Iterable[Mapping[str, Any]]) -> str:
    """YAML text of a profile list, as in the MCAP ``offered_qos_profiles`` channel metadata."""
    items = [_normalise(p) for p in profiles]
    if not items:
        return ''
    return yaml.dump(items, Dumper=YamlDumper, default_flow_style=False, sort_keys=False).strip()


def parse_qos_profiles(value: str | list | None) -> list[dict[str, Any]]:
    """Profiles from YAML text or an already-parsed list (metadata version 4..9).

    Raises
    ------
    BagError
        If the text is not YAML or a profile lacks a field.
    """
    if not value:
        return []
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise BagError(f'offered_qos_profiles is not valid YAML: {exc}') from exc
    if not isinstance(value, list):
        raise BagError(f'offered_qos_profiles must be a list, got {type(value).__name__}')
    try:
        return [_normalise(p) for p in value]
    except (KeyError, TypeError, ValueError) as exc:
        raise BagError(f'offered_qos_profiles entry is incomplete or malformed: {exc!r}') from exc


def rclpy_qos_from_dicts(profiles: list[Mapping[str, Any]], depth: int) -> Any:
    """A publisher ``QoSProfile`` that matches what the recorded publishers offered.

    As ``ros2 bag play`` does: reliable and transient-local only if every recorded
    publisher offered it, history keep-last with ``depth`` (the recorded history is
    usually ``unknown``: DDS discovery does not carry it); deadline, lifespan and
    liveliness of the first profile.
    """
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth)
    if not profiles:
        return qos
    reliable = all(p['reliability'] == 'reliable' for p in profiles)
    transient = all(p['durability'] == 'transient_local' for p in profiles)
    qos.reliability = ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
    qos.durability = DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE
    first = profiles[0]
    for key in _DURATIONS:
        ns = _duration_ns(first[key])
        if 0 < ns < DURATION_INFINITE_NS:
            setattr(qos, key, Duration(nanoseconds=ns))
    if first['liveliness'] == 'manual_by_topic':
        qos.liveliness = LivelinessPolicy.MANUAL_BY_TOPIC
    return qos
