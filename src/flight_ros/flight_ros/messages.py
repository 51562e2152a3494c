"""Message <-> array conversions at the ROS boundary: one function per direction and type.

Units follow REP-103 on the wire (rad/s for rotors, SI everywhere); inside the pure code rotor
speeds are rpm (quad_model.units). Frames: world NED, body FRD (quad_model.topics).
"""
from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from quad_model import topics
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


def imu_msg(ns: int, accel: np.ndarray, gyro: np.ndarray) -> Imu:
    m = Imu()
    m.header.stamp = to_stamp(ns)
    m.header.frame_id = topics.BODY_FRAME
    m.orientation_covariance[0] = -1.0  # no orientation estimate in this message
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = map(float, accel)
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = map(float, gyro)
    return m


def rotor_msg(ns: int, w_rpm: np.ndarray) -> JointState:
    """Rotor speeds [rpm] (4,) -> JointState rotor_1..4 with velocity in rad/s."""
    m = JointState()
    m.header.stamp = to_stamp(ns)
    m.name = list(topics.ROTOR_JOINTS)
    m.velocity = [float(v) for v in rpm_to_rad_s(np.asarray(w_rpm, dtype=float))]
    return m


def rotors_from_msg(m: JointState) -> np.ndarray:
    """JointState rotor_1..4 (rad/s) -> (4,) rpm, in rotor order whatever the message order."""
    if len(m.velocity) != 4 or len(m.name) != 4:
        raise ValueError(f"rotor message must carry 4 named velocities, got names {list(m.name)} and "
                         f"{len(m.velocity)} velocities")
    try:
        idx = [list(m.name).index(j) for j in topics.ROTOR_JOINTS]
    except ValueError:
        raise ValueError(f"rotor message names must be {topics.ROTOR_JOINTS}, got {list(m.name)}") from None
    return rad_s_to_rpm(np.asarray(m.velocity, dtype=float)[idx])


def odom_msg(ns: int, x: np.ndarray, twist_body: bool, child: str = topics.BODY_FRAME) -> Odometry:
    """(>=12,) state -> Odometry in world_ned; twist in body frame if twist_body else world."""
    m = Odometry()
    m.header.stamp = to_stamp(ns)
    m.header.frame_id = topics.WORLD_FRAME
    m.child_frame_id = child
    p = m.pose.pose.position
    p.x, p.y, p.z = map(float, x[0:3])
    xs = [float(v) for v in x[:12]]
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = euler_to_quat_one(*xs[6:9])
    v = body_velocity_one(xs) if twist_body else xs[3:6]
    m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = map(float, v)
    m.twist.twist.angular.x, m.twist.twist.angular.y, m.twist.twist.angular.z = map(float, x[9:12])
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


def pose_msg(ns: int, position: np.ndarray, quat: np.ndarray) -> PoseStamped:
    m = PoseStamped()
    m.header.stamp = to_stamp(ns)
    m.header.frame_id = topics.WORLD_FRAME
    m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, position)
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = map(float, quat)
    return m


def vector_msg(ns: int, v: np.ndarray, frame: str = topics.BODY_FRAME) -> Vector3Stamped:
    m = Vector3Stamped()
    m.header.stamp = to_stamp(ns)
    m.header.frame_id = frame
    m.vector.x, m.vector.y, m.vector.z = map(float, v)
    return m


def event_msg(kind: str, t: float, **fields: Any) -> String:
    """A flight event as JSON: {"event": kind, "t": sim seconds, ...}."""
    return String(data=json.dumps({"event": kind, "t": round(float(t), 6), **fields}))


def all_finite(*values: float) -> bool:
    """True when every scalar is finite."""
    return all(math.isfinite(v) for v in values)
