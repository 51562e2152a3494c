"""Message <-> array conversions at the ROS boundary: one function per direction and type.

Units follow REP-103 on the wire (rad/s for rotors, SI everywhere); inside the pure code rotor
speeds are rpm (quad_model.units). Frames: world NED, body FRD (quad_model.topics).
"""
from __future__ import annotations

import json
import math
import secrets
from array import array
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from quad_model import guard, topics
from quad_model.dynamics import MATH_OPS, rotation_entries
from quad_model.frames import euler_to_quat_one, quat_to_euler_one
from quad_model.single import body_velocity_one
from quad_model.units import rad_s_to_rpm, rpm_to_rad_s

__all__ = ["Imu", "JointState", "Odometry", "PoseStamped", "String", "Time", "Vector3Stamped"]


def stamp_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds: the exact key of a tick."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamp_seconds(stamp: Time) -> float:
    """builtin_interfaces/Time -> seconds (sim time)."""
    return stamp.sec + 1e-9 * stamp.nanosec


def to_stamp(ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


# Builders take ``out``: a message of theirs to refill instead of building a new one (a nested
# Python message costs 10-30 us to construct; the graph sends ~7 a tick). A refilled message is
# sent again only after its previous publish has been delivered (intra-process: the queue is
# drained within the tick; DDS: serialized at publish), so a subscriber owns a message for the
# duration of its callback and must copy what it keeps.

def set_time(t: Time, ns: int) -> None:
    """Write ns into a builtin_interfaces/Time in place."""
    t.sec = ns // 1_000_000_000
    t.nanosec = ns % 1_000_000_000


def set_stamp(header, ns: int) -> None:
    """Write stamp ns into ``header.stamp`` in place."""
    set_time(header.stamp, ns)


def imu_msg(ns: int, accel: np.ndarray, gyro: np.ndarray, out: Imu | None = None) -> Imu:
    """Specific force (3,) [m/s^2] and gyro (3,) [rad/s], FRD -> Imu (no orientation)."""
    m = out
    if m is None:
        m = Imu()
        m.header.frame_id = topics.BODY_FRAME
        m.orientation_covariance[0] = -1.0  # no orientation estimate in this message
    set_stamp(m.header, ns)
    a, w = m.linear_acceleration, m.angular_velocity
    a.x, a.y, a.z = float(accel[0]), float(accel[1]), float(accel[2])
    w.x, w.y, w.z = float(gyro[0]), float(gyro[1]), float(gyro[2])
    return m


def rotor_msg(ns: int, w_rpm: np.ndarray, out: JointState | None = None) -> JointState:
    """Rotor speeds [rpm] (4,) -> JointState rotor_1..4 with velocity in rad/s."""
    m = out
    if m is None:
        m = JointState()
        m.name = list(topics.ROTOR_JOINTS)
        m.velocity = array("d", (0.0, 0.0, 0.0, 0.0))
    set_stamp(m.header, ns)
    vel = m.velocity
    w = rpm_to_rad_s(np.asarray(w_rpm, dtype=float))
    vel[0], vel[1], vel[2], vel[3] = float(w[0]), float(w[1]), float(w[2]), float(w[3])
    return m


def rotors_from_msg(m: JointState) -> np.ndarray:
    """JointState rotor_1..4 (rad/s) -> (4,) rpm, in rotor order whatever the message order."""
    if len(m.velocity) != 4 or len(m.name) != 4:
        raise ValueError(f"rotor message must carry 4 named velocities, got names {list(m.name)} and "
                         f"{len(m.velocity)} velocities")
    v = np.array(m.velocity, dtype=float)
    if tuple(m.name) == topics.ROTOR_JOINTS:
        return rad_s_to_rpm(v)
    try:
        idx = [list(m.name).index(j) for j in topics.ROTOR_JOINTS]
    except ValueError:
        raise ValueError(f"rotor message names must be {topics.ROTOR_JOINTS}, got {list(m.name)}") from None
    return rad_s_to_rpm(v[idx])


def odom_msg(ns: int, x: np.ndarray, twist_body: bool, child: str = topics.BODY_FRAME,
             out: Odometry | None = None) -> Odometry:
    """(>=12,) state -> Odometry in map_ned; twist in body frame if twist_body else world."""
    m = out
    if m is None:
        m = Odometry()
        m.header.frame_id = topics.WORLD_FRAME
        m.child_frame_id = child
    set_stamp(m.header, ns)
    xs = [float(v) for v in x[:12]]
    p = m.pose.pose.position
    p.x, p.y, p.z = xs[0], xs[1], xs[2]
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = euler_to_quat_one(xs[6], xs[7], xs[8])
    v = body_velocity_one(xs) if twist_body else xs[3:6]
    lin, ang = m.twist.twist.linear, m.twist.twist.angular
    lin.x, lin.y, lin.z = v[0], v[1], v[2]
    ang.x, ang.y, ang.z = xs[9], xs[10], xs[11]
    return m


def uninitialised_odometry(stamp: Time) -> Odometry:
    """A state/odom that says "no estimate yet" (pose.covariance[0] = -1, as Imu marks a missing
    orientation): the estimator still answers the tick, and controllers hold hover trim."""
    m = Odometry()
    m.header.stamp = stamp
    m.header.frame_id = topics.WORLD_FRAME
    m.child_frame_id = topics.BODY_FRAME
    m.pose.pose.orientation.w = 1.0
    m.pose.covariance[0] = -1.0
    return m


def odom_initialised(m: Odometry) -> bool:
    return m.pose.covariance[0] >= 0.0


def state_from_odom(m: Odometry) -> np.ndarray:
    """Odometry with a BODY-frame twist (state/odom) -> (12,) p, v_world, euler, rates."""
    p = m.pose.pose.position
    o = m.pose.pose.orientation
    euler = quat_to_euler_one(o.x, o.y, o.z, o.w)
    lin = m.twist.twist.linear
    ang = m.twist.twist.angular
    R = rotation_entries(*euler, MATH_OPS)
    v = [R[i][0] * lin.x + R[i][1] * lin.y + R[i][2] * lin.z for i in range(3)]
    return np.array([p.x, p.y, p.z, *v, *euler, ang.x, ang.y, ang.z])


def pose_msg(ns: int, position: np.ndarray, quat: np.ndarray, out: PoseStamped | None = None) -> PoseStamped:
    """Position (3,) [m] and quaternion (4,) (x, y, z, w) in map_ned -> PoseStamped."""
    m = out
    if m is None:
        m = PoseStamped()
        m.header.frame_id = topics.WORLD_FRAME
    set_stamp(m.header, ns)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, position)
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = map(float, quat)
    return m


def vector_msg(ns: int, v: np.ndarray, frame: str = topics.BODY_FRAME,
               out: Vector3Stamped | None = None) -> Vector3Stamped:
    """(3,) vector -> Vector3Stamped in ``frame``."""
    m = out
    if m is None:
        m = Vector3Stamped()
        m.header.frame_id = frame
    set_stamp(m.header, ns)
    m.vector.x, m.vector.y, m.vector.z = float(v[0]), float(v[1]), float(v[2])
    return m


def event_msg(kind: str, t: float, **fields: Any) -> String:
    """A flight event as JSON: {"event": kind, "t": sim seconds, ...} (unsigned: see EventSigner)."""
    return String(data=json.dumps({"event": kind, "t": round(float(t), 6), **fields}))


class EventSigner:
    """One sender's events: each numbered (``seq``, within a random ``session`` of this sender)
    and signed with ``key`` (quad_model.guard.sign_event; unsigned without a key)."""

    def __init__(self, key: bytes, src: str):
        self.key, self.src = key, src
        self.session, self.seq = secrets.token_hex(4), 0

    def msg(self, kind: str, t: float, **fields: Any) -> String:
        """The event {"event": kind, "t": sim s, ..., "src", "session", "seq", "sig"} as a message."""
        self.seq += 1
        body = json.dumps({"event": kind, "t": round(float(t), 6), **fields, "src": self.src,
                           "session": self.session, "seq": self.seq})
        return String(data=guard.sign_event(self.key, body))


def json_event(msg: String) -> dict | None:
    """A flight/events message -> its mapping (None for malformed JSON)."""
    try:
        ev = json.loads(msg.data)
    except json.JSONDecodeError:
        return None
    return ev if isinstance(ev, dict) else None


def end_event(msg: String) -> dict | None:
    """The plant's ``end`` event if ``msg`` (flight/events) is it, else None (also for malformed JSON)."""
    if '"end"' not in msg.data:  # most events are not: skip parsing them
        return None
    ev = json_event(msg)
    return ev if ev is not None and ev.get("event") == "end" else None


def all_finite(*values: float) -> bool:
    """True when every scalar is finite."""
    return all(math.isfinite(v) for v in values)
