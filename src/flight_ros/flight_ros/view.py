"""What ROS tools draw: transforms (/tf, /tf_static), the flown path, plans and markers.

The graph computes in NED / FRD; these messages carry the same frames under REP-105 names
(``map_ned``, ``base_link_frd``) and, on /tf_static, the fixed rotations to REP-103's ENU / FLU
(``map``, ``base_link``), so that a viewer set to ``map`` shows the flight upright
(quad_model.topics names every frame; docs/topics.md draws the tree). Nothing here is on the
control path: the nodes publish these at viewer rates (topics.TF_RATE, PathTrail's periods).
"""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np
from geometry_msgs.msg import Point, Pose, PoseStamped, TransformStamped
from nav_msgs.msg import Path
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from quad_model import topics
from quad_model.frames import Q_ENU_NED, Q_FRD_FLU, euler_to_quat_one

from .messages import set_stamp, to_stamp


def transform(ns: int, parent: str, child: str, p: Sequence[float], q: Sequence[float],
              out: TransformStamped | None = None) -> TransformStamped:
    """child in parent at stamp ns: position p (3,) [m] and quaternion q (x, y, z, w) of the child
    in the parent -> TransformStamped (``out`` refilled when given)."""
    m = out
    if m is None:
        m = TransformStamped()
        m.header.frame_id = parent
        m.child_frame_id = child
    set_stamp(m.header, ns)
    t, r = m.transform.translation, m.transform.rotation
    t.x, t.y, t.z = float(p[0]), float(p[1]), float(p[2])
    r.x, r.y, r.z, r.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return m


def static_transforms(ns: int, body_frd: str, body_flu: str, with_map: bool) -> TFMessage:
    """/tf_static of one publisher: body_frd -> body_flu (FRD -> FLU), and map -> map_ned
    (ENU -> NED) when ``with_map`` (the plant's, so that one node owns it)."""
    tfs = [transform(ns, body_frd, body_flu, (0.0, 0.0, 0.0), Q_FRD_FLU)]
    if with_map:
        tfs.insert(0, transform(ns, topics.MAP_FRAME, topics.WORLD_FRAME, (0.0, 0.0, 0.0), Q_ENU_NED))
    return TFMessage(transforms=tfs)


class BodyTf:
    """A body's map_ned -> ``child`` transform, on /tf at most ``rate`` Hz of sim time: ``offer``
    it every pose, it publishes when the stamp enters a new 1/rate period (rate <= 0: never)."""

    def __init__(self, publisher, child: str, rate: float = topics.TF_RATE):
        self.pub = publisher
        self.period_ns = int(round(1e9 / rate)) if rate > 0 else 0
        self._last_slot = -1
        self.child = child
        self._tf = transform(0, topics.WORLD_FRAME, child, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        self._msg = TFMessage(transforms=[self._tf])

    def due(self, ns: int) -> bool:
        """True when a transform stamped ns would be published (a division: every tick asks)."""
        return self.period_ns > 0 and ns // self.period_ns > self._last_slot

    def offer(self, ns: int, pose: Pose) -> None:
        """The body's pose (position, orientation in map_ned) at stamp ns."""
        if not self.due(ns):
            return
        self._last_slot = ns // self.period_ns
        p, o = pose.position, pose.orientation
        transform(ns, topics.WORLD_FRAME, self.child, (p.x, p.y, p.z), (o.x, o.y, o.z, o.w), self._tf)
        self.pub.publish(self._msg)


class PathTrail:
    """The flown path as a nav_msgs/Path in map_ned: a pose kept every ``sample_period`` s (sim),
    the path published every ``publish_period`` s, the latest ``keep`` poses (a long flight's
    path stays a bounded message)."""

    def __init__(self, publisher, sample_period: float = 0.1, publish_period: float = 0.5, keep: int = 3000):
        self.pub = publisher
        self.sample_ns = int(round(sample_period * 1e9))
        self.publish_ns = int(round(publish_period * 1e9))
        self.keep = keep
        self.msg = Path()
        self.msg.header.frame_id = topics.WORLD_FRAME
        self._sampled = self._published = -1

    def due(self, ns: int) -> bool:
        return ns // self.sample_ns > self._sampled

    def offer(self, ns: int, pose: Pose) -> None:
        """The body's pose at stamp ns; kept and published at the trail's periods."""
        if not self.due(ns):
            return
        self._sampled = ns // self.sample_ns
        ps = PoseStamped()
        ps.header.frame_id = topics.WORLD_FRAME
        set_stamp(ps.header, ns)
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = pose.position.x, pose.position.y, pose.position.z
        o = pose.orientation
        ps.pose.orientation.x, ps.pose.orientation.y, ps.pose.orientation.z, ps.pose.orientation.w = o.x, o.y, o.z, o.w
        poses = self.msg.poses
        poses.append(ps)
        if len(poses) > self.keep:
            del poses[0]
        if ns // self.publish_ns > self._published:
            self._published = ns // self.publish_ns
            set_stamp(self.msg.header, ns)
            self.pub.publish(self.msg)


def path_msg(ns: int, t: np.ndarray, positions: np.ndarray, yaws: np.ndarray | None = None) -> Path:
    """A planned path: positions (n, 3) [m, map_ned] at plan times t (n,) [s from ns] -> Path,
    each pose stamped ns + t and headed by yaw (n,) [rad] when given."""
    m = Path()
    m.header.frame_id = topics.WORLD_FRAME
    m.header.stamp = to_stamp(ns)
    for i, (ti, p) in enumerate(zip(np.asarray(t, float), np.asarray(positions, float))):
        ps = PoseStamped()
        ps.header.frame_id = topics.WORLD_FRAME
        ps.header.stamp = to_stamp(ns + int(round(ti * 1e9)))
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = float(p[0]), float(p[1]), float(p[2])
        q = euler_to_quat_one(0.0, 0.0, float(yaws[i])) if yaws is not None else (0.0, 0.0, 0.0, 1.0)
        o = ps.pose.orientation
        o.x, o.y, o.z, o.w = q
        m.poses.append(ps)
    return m


# marker colours (r, g, b, a)
TARGET_RGBA = (1.0, 0.55, 0.0, 1.0)
GATE_RGBA = (1.0, 0.55, 0.0, 0.15)
TRACK_RGBA = (0.2, 0.6, 1.0, 0.8)


def _marker(ns: int, name: str, ident: int, kind: int, scale: float, rgba: Sequence[float],
            points: Iterable[Sequence[float]]) -> Marker:
    m = Marker()
    m.header.frame_id = topics.WORLD_FRAME
    m.header.stamp = to_stamp(ns)
    m.ns, m.id, m.type, m.action = name, ident, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = float(scale)
    m.color.r, m.color.g, m.color.b, m.color.a = (float(c) for c in rgba)
    m.frame_locked = False
    m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points]
    return m


def waypoint_markers(ns: int, points: np.ndarray, closed: bool, gate_radius: float = 0.0,
                     name: str = "targets") -> MarkerArray:
    """The controller's waypoints (n, 3) [m, map_ned] -> MarkerArray: a sphere each (0.12 m), the
    line through them (closed: back to the first, a lap), and, with gate_radius > 0, each gate's
    switch sphere (translucent, that radius)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    line = list(points) + ([points[0]] if closed and len(points) > 1 else [])
    markers = [_marker(ns, name, 0, Marker.SPHERE_LIST, 0.12, TARGET_RGBA, points),
               _marker(ns, name, 1, Marker.LINE_STRIP, 0.02, TRACK_RGBA, line)]
    if gate_radius > 0:
        markers.append(_marker(ns, name, 2, Marker.SPHERE_LIST, 2.0 * gate_radius, GATE_RGBA, points))
    return MarkerArray(markers=markers)


#: m, centre to rotor of the drawn vehicle (the Bebop 2's ~0.13 m; a drawing size, not a model parameter)
VEHICLE_ARM_M = 0.13
ESTIMATE_RGBA = (0.1, 0.8, 0.3, 1.0)
TRUTH_RGBA = (0.9, 0.9, 0.9, 0.6)


def vehicle_markers(ns: int) -> list[Marker]:
    """The vehicle drawn in its body frames (frame-locked, so it moves with /tf): an X of its four
    arms and a nose line along +x, green at the estimate (base_link), grey at the truth (base_link_truth)."""
    a = VEHICLE_ARM_M / 2 ** 0.5
    arms = [(0, 0, 0), (a, a, 0), (0, 0, 0), (a, -a, 0), (0, 0, 0), (-a, a, 0), (0, 0, 0), (-a, -a, 0),
            (0, 0, 0), (1.5 * VEHICLE_ARM_M, 0, 0)]
    out = []
    for ident, (frame, rgba) in enumerate(((topics.BODY_FLU_FRAME, ESTIMATE_RGBA),
                                          (topics.TRUTH_BODY_FLU_FRAME, TRUTH_RGBA))):
        m = _marker(ns, "vehicle", ident, Marker.LINE_LIST, 0.02, rgba, arms)
        m.header.frame_id = frame
        m.frame_locked = True
        out.append(m)
    return out
