"""``/platform/markers``: the platform as Foxglove / RViz 3D markers, in frame ``base``.

Base and plate as joint-polygon line strips, the six limbs as lines from base joint to
platform joint (green while enabled, red in the safe hold).
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.kinematics import Pose
from smc_stewart.interfaces import BASE_FRAME

NAMESPACE = 'smc_stewart'
LINE_WIDTH_M = 0.004
LIFETIME_S = 1  # a marker disappears if the bridge stops publishing


def _points(rows: np.ndarray) -> list[Point]:
    return [Point(x=float(r[0]), y=float(r[1]), z=float(r[2])) for r in rows]


def _marker(marker_id: int, kind: int, stamp: Time, rgba) -> Marker:
    marker = Marker()
    marker.header.frame_id = BASE_FRAME
    marker.header.stamp = stamp
    marker.ns = NAMESPACE
    marker.id = marker_id
    marker.type = kind
    marker.action = Marker.ADD
    marker.pose.orientation.w = 1.0
    marker.scale.x = LINE_WIDTH_M
    marker.color.r, marker.color.g, marker.color.b, marker.color.a = (float(c) for c in rgba)
    marker.lifetime = Duration(sec=LIFETIME_S)
    return marker


def platform_markers(
    geometry: PlatformGeometry, pose: Pose, stamp: Time, enabled: bool
) -> MarkerArray:
    """Markers of the platform at ``pose`` (measured), coloured by the enable state."""
    base = geometry.base_joints_m
    top = pose.position_m + geometry.platform_joints_m @ pose.rotation.T
    base_ring = _marker(0, Marker.LINE_STRIP, stamp, (0.5, 0.5, 0.5, 1.0))
    base_ring.points = _points(np.vstack([base, base[:1]]))
    plate_ring = _marker(1, Marker.LINE_STRIP, stamp, (0.2, 0.4, 0.9, 1.0))
    plate_ring.points = _points(np.vstack([top, top[:1]]))
    colour = (0.1, 0.8, 0.2, 1.0) if enabled else (0.9, 0.1, 0.1, 1.0)
    limbs = _marker(2, Marker.LINE_LIST, stamp, colour)
    limbs.points = _points(np.column_stack([base, top]).reshape(-1, 3))
    array = MarkerArray()
    array.markers = [base_ring, plate_ring, limbs]
    return array
