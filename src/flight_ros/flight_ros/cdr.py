"""Fast CDR of the graph's stream messages, both ways.

``serialize(msg)`` -> the bytes rclpy would send. rclpy's ``serialize_message`` converts a
message field by field through the C type support (10-30 us for an Imu or an Odometry, ~0.1 ms
a tick over the graph's streams); the stream types here have fixed layouts, so one ``struct``
pack and the covariance arrays' raw bytes make the same encoding in 2-5 us. Plain CDR, little
endian (encapsulation 00 01 00 00), fields aligned to their size from the start of the body;
padding bytes are zero (rclpy leaves them unset, so compare decoded messages, never bytes). Any
other type goes to rclpy's serializer.

``deserializer(msg_type)`` -> a function from CDR bytes to a read-only *view* of the message
(quad_model.cdr_views, the one reader: named tuples with the message's field names and nesting,
in either byte order). A view reads as the message does for everything a subscriber reads; it
costs 3-8 us where rclpy's take builds the Python message in 15-60 us (an Odometry: 62 us,
measured), which is most of a separate-process node's work per tick. Bytes in any other
encapsulation (XCDR2) go to rclpy's deserializer.
"""
from __future__ import annotations

import struct
from typing import Any, Callable

from rclpy.serialization import deserialize_message, serialize_message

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


def _tf_message(m) -> bytes:
    """tf2_msgs/TFMessage: a sequence of TransformStamped (the view's /tf, one or a few each)."""
    body = bytearray(_U32.pack(len(m.transforms)))
    for t in m.transforms:
        body += _pad(len(body), 4) + _header(t.header)
        body += _pad(len(body), 4) + _string(t.child_frame_id)
        body += _pad(len(body), 8)
        tr, r = t.transform.translation, t.transform.rotation
        body += _D7.pack(tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w)
    return _ENCAPSULATION + bytes(body)


def _path(m) -> bytes:
    """nav_msgs/Path: a header and a sequence of PoseStamped (the view's flown path and plan)."""
    body = bytearray(_header(m.header))
    body += _pad(len(body), 4) + _U32.pack(len(m.poses))
    for ps in m.poses:
        body += _pad(len(body), 4) + _header(ps.header)
        body += _pad(len(body), 8)
        p, q = ps.pose.position, ps.pose.orientation
        body += _D7.pack(p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    return _ENCAPSULATION + bytes(body)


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
    from nav_msgs.msg import Odometry, Path
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState
    from tf2_msgs.msg import TFMessage

    return {Clock: _clock, Imu: _imu, Odometry: _odometry, PoseStamped: _pose_stamped,
            Vector3Stamped: _vector3_stamped, JointState: _joint_state, TFMessage: _tf_message, Path: _path}


_BY_TYPE = _encoders()


def serialize(msg) -> bytes:
    """A message -> its CDR bytes (fast path for the stream types, rclpy for the rest)."""
    enc = _BY_TYPE.get(type(msg))
    return enc(msg) if enc is not None else serialize_message(msg)


# -- decoding: quad_model.cdr_views, the one reader (the views and the stamps re-exported here)
from quad_model.cdr_views import (LEADING_STAMP_TYPES, ClockView, HeaderView, ImuView, JointStateView,  # noqa: E402,F401
                                  OdometryView, PoseStampedView, PoseView, QuaternionView, TimeView, TwistView,
                                  Vector3StampedView, Vector3View, first_transform_stamp_ns, leading_stamp_ns,
                                  reader_table, stamp_if_any, stamp_reader, string_data)

#: the stream types read as views (any other type: rclpy's message)
_VIEW_TYPES = ("rosgraph_msgs/msg/Clock", "sensor_msgs/msg/Imu", "nav_msgs/msg/Odometry",
               "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/Vector3Stamped", "sensor_msgs/msg/JointState")


def _type_name(msg_type) -> str:
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


class MalformedMessage(ValueError):
    """CDR bytes that do not hold a message of the expected type."""


def deserializer(msg_type) -> Callable[[bytes], Any] | None:
    """bytes -> read-only view of a ``msg_type`` message (None: no fast path for this type).

    Raises MalformedMessage, naming the type, for bytes that do not decode (too short, a string
    without its NUL, a count past the end)."""
    type_name = _type_name(msg_type)
    table = reader_table(type_name) if type_name in _VIEW_TYPES else {}
    if not table:
        return None
    name = msg_type.__name__

    def decode(data: bytes, _table=table) -> Any:
        read = _table.get(data[:4])
        if read is None:   # not plain CDR (XCDR2, say): rclpy's deserializer
            try:
                return deserialize_message(data, msg_type)
            except Exception as exc:  # rclpy raises its own error types
                raise MalformedMessage(f"{name}: {exc}") from None
        try:
            return read(data)
        except (struct.error, ValueError, IndexError, UnicodeDecodeError) as exc:
            raise MalformedMessage(f"{name} of {len(data)} bytes does not decode: {exc}") from None

    return decode
