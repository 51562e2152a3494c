"""Fast CDR encoding of the graph's stream messages: ``serialize(msg)`` -> the bytes rclpy would send.

rclpy's ``serialize_message`` converts a message field by field through the C type support
(10-30 us for an Imu or an Odometry, ~0.1 ms a tick over the graph's streams); the stream types
here have fixed layouts, so one ``struct`` pack and the covariance arrays' raw bytes make the
same encoding in 2-5 us. Plain CDR, little endian (encapsulation 00 01 00 00), fields aligned
to their size from the start of the body; padding bytes are zero (rclpy leaves them unset, so
compare decoded messages, never bytes). Any other type goes to rclpy's serializer.
"""
from __future__ import annotations

import struct
from typing import Callable

from rclpy.serialization import serialize_message

_ENCAPSULATION = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_D3 = struct.Struct("<3d")
_D4 = struct.Struct("<4d")
_D6 = struct.Struct("<6d")
_D7 = struct.Struct("<7d")
_ZEROS = bytes(8)


def _string(s: str) -> bytes:
    b = s.encode()
    return _U32.pack(len(b) + 1) + b + b"\x00"


def _header(h) -> bytes:
    st = h.stamp
    return _TIME.pack(st.sec, st.nanosec) + _string(h.frame_id)


def _pad(n: int, align: int) -> bytes:
    return _ZEROS[: (-n) % align]


def _clock(m) -> bytes:
    c = m.clock
    return _ENCAPSULATION + _TIME.pack(c.sec, c.nanosec)


def _imu(m) -> bytes:
    body = _header(m.header)
    body += _pad(len(body), 8)
    o, w, a = m.orientation, m.angular_velocity, m.linear_acceleration
    return b"".join((_ENCAPSULATION, body, _D4.pack(o.x, o.y, o.z, o.w), m.orientation_covariance.tobytes(),
                     _D3.pack(w.x, w.y, w.z), m.angular_velocity_covariance.tobytes(),
                     _D3.pack(a.x, a.y, a.z), m.linear_acceleration_covariance.tobytes()))


def _odometry(m) -> bytes:
    body = _header(m.header)
    body += _pad(len(body), 4) + _string(m.child_frame_id)
    body += _pad(len(body), 8)
    pose, twist = m.pose, m.twist
    p, q = pose.pose.position, pose.pose.orientation
    lin, ang = twist.twist.linear, twist.twist.angular
    return b"".join((_ENCAPSULATION, body, _D7.pack(p.x, p.y, p.z, q.x, q.y, q.z, q.w), pose.covariance.tobytes(),
                     _D6.pack(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z), twist.covariance.tobytes()))


def _pose_stamped(m) -> bytes:
    body = _header(m.header)
    body += _pad(len(body), 8)
    p, q = m.pose.position, m.pose.orientation
    return _ENCAPSULATION + body + _D7.pack(p.x, p.y, p.z, q.x, q.y, q.z, q.w)


def _vector3_stamped(m) -> bytes:
    body = _header(m.header)
    body += _pad(len(body), 8)
    v = m.vector
    return _ENCAPSULATION + body + _D3.pack(v.x, v.y, v.z)


def _float64_seq(body: bytearray, values) -> None:
    body += _pad(len(body), 4) + _U32.pack(len(values))
    if len(values):
        body += _pad(len(body), 8)
        # rclpy holds float64[] as array('d'); a list assigned by hand is packed
        body += values.tobytes() if hasattr(values, "tobytes") else struct.pack(f"<{len(values)}d", *values)


_NAMES: dict[tuple, bytes] = {}


def _names(names: tuple, offset: int) -> bytes:
    """The encoded name sequence starting at body offset ``offset`` (cached: rotor names repeat)."""
    key = (names, offset % 4)
    enc = _NAMES.get(key)
    if enc is None:
        body = bytearray(_pad(offset, 4) + _U32.pack(len(names)))
        for n in names:
            body += _pad(offset + len(body), 4) + _string(n)
        enc = bytes(body)
        if len(_NAMES) < 64:
            _NAMES[key] = enc
    return enc


def _joint_state(m) -> bytes:
    body = bytearray(_header(m.header))
    body += _names(tuple(m.name), len(body))
    for values in (m.position, m.velocity, m.effort):
        _float64_seq(body, values)
    return _ENCAPSULATION + bytes(body)


def _encoders() -> dict[type, Callable]:
    from geometry_msgs.msg import PoseStamped, Vector3Stamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState

    return {Clock: _clock, Imu: _imu, Odometry: _odometry, PoseStamped: _pose_stamped,
            Vector3Stamped: _vector3_stamped, JointState: _joint_state}


_BY_TYPE = _encoders()


def serialize(msg) -> bytes:
    """A message -> its CDR bytes (fast path for the stream types, rclpy for the rest)."""
    enc = _BY_TYPE.get(type(msg))
    return enc(msg) if enc is not None else serialize_message(msg)
