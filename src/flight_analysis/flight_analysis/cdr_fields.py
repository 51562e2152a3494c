"""The fields a flight analysis reads, from a recorded message's CDR bytes through the graph's one
CDR reader (quad_model.cdr_views, either byte order).

rosbags' deserializer builds a full message object per message (~20-40 us for an Odometry);
reading a bag is mostly that. A view reads the few fields an analysis uses in ~2-4 us. Each decoder
returns (stamp [s], frame_id bytes, values) or raises ValueError for bytes that do not hold the
type (the reader then falls back to rosbags, which says what is wrong).
``tests/unit/test_bags_and_scenarios.py`` checks these against rosbags on recorded bags.
"""
from __future__ import annotations

import struct
from typing import Any, Callable

from quad_model.cdr_views import reader

_READ = {name: reader(name) for name in ("nav_msgs/msg/Odometry", "sensor_msgs/msg/Imu", "geometry_msgs/msg/PoseStamped",
                                          "geometry_msgs/msg/Vector3Stamped", "sensor_msgs/msg/JointState",
                                          "std_msgs/msg/String")}


def _view(name: str, raw: bytes) -> Any:
    try:
        return _READ[name](raw)
    except (struct.error, IndexError, UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{name.rsplit('/', 1)[-1]} of {len(raw)} bytes does not decode: {exc}") from None


def _head(m) -> tuple[float, bytes]:
    st = m.header.stamp
    return st.sec + st.nanosec * 1e-9, m.header.frame_id.encode()


def odometry(raw: bytes) -> tuple[float, bytes, tuple[float, ...]]:
    """nav_msgs/Odometry -> position (3), orientation (4), pose.covariance[0], twist linear (3), angular (3)."""
    m = _view("nav_msgs/msg/Odometry", raw)
    p, tw = m.pose, m.twist.twist
    return (*_head(m), (*p.pose.position, *p.pose.orientation, float(p.covariance[0]), *tw.linear, *tw.angular))


def imu(raw: bytes) -> tuple[float, bytes, tuple[float, ...]]:
    """sensor_msgs/Imu -> linear acceleration (3), angular velocity (3)."""
    m = _view("sensor_msgs/msg/Imu", raw)
    return (*_head(m), (*m.linear_acceleration, *m.angular_velocity))


def vector3_stamped(raw: bytes) -> tuple[float, bytes, tuple[float, ...]]:
    """geometry_msgs/Vector3Stamped -> vector (3)."""
    m = _view("geometry_msgs/msg/Vector3Stamped", raw)
    return (*_head(m), tuple(m.vector))


def pose_stamped(raw: bytes) -> tuple[float, bytes, tuple[float, ...]]:
    """geometry_msgs/PoseStamped -> position (3)."""
    m = _view("geometry_msgs/msg/PoseStamped", raw)
    return (*_head(m), tuple(m.pose.position))


def joint_state(raw: bytes) -> tuple[float, bytes, tuple[tuple[str, ...], tuple[float, ...]]]:
    """sensor_msgs/JointState -> (names, velocities)."""
    m = _view("sensor_msgs/msg/JointState", raw)
    return (*_head(m), (tuple(m.name), tuple(m.velocity)))


def string(raw: bytes) -> str:
    """std_msgs/String -> data."""
    return _view("std_msgs/msg/String", raw).data


DECODERS: dict[str, Callable] = {
    "nav_msgs/msg/Odometry": odometry,
    "sensor_msgs/msg/Imu": imu,
    "geometry_msgs/msg/Vector3Stamped": vector3_stamped,
    "geometry_msgs/msg/PoseStamped": pose_stamped,
    "sensor_msgs/msg/JointState": joint_state,
}
