"""Fast CDR of the graph's stream messages, both ways.

``serialize(msg)`` -> the bytes rclpy would send. rclpy's ``serialize_message`` converts a
message field by field through the C type support (10-30 us for an Imu or an Odometry, ~0.1 ms
a tick over the graph's streams); the stream types here have fixed layouts, so one ``struct``
pack and the covariance arrays' raw bytes make the same encoding in 2-5 us. Plain CDR, little
endian (encapsulation 00 01 00 00), fields aligned to their size from the start of the body;
padding bytes are zero (rclpy leaves them unset, so compare decoded messages, never bytes). Any
other type goes to rclpy's serializer.

``deserializer(msg_type)`` -> a function from CDR bytes to a read-only *view* of the message:
named tuples with the message's field names and nesting (``m.header.stamp.sec``,
``m.pose.pose.position.x``, ``m.pose.covariance[0]``), the fixed arrays as read-only float64
numpy views of the bytes, sequences as tuples. A view reads as the message does for everything
a subscriber reads; it costs 3-8 us where rclpy's take builds the Python message in 15-60 us
(an Odometry: 62 us, measured), which is most of a separate-process node's work per tick.
Bytes in any other encapsulation (big endian, XCDR2) go to rclpy's deserializer.
"""
from __future__ import annotations

import struct
from collections import namedtuple
from typing import Any, Callable

import numpy as np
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


# -- decoding: read-only views with the messages' field names
TimeView = namedtuple("Time", "sec nanosec")
HeaderView = namedtuple("Header", "stamp frame_id")
Vector3View = namedtuple("Vector3", "x y z")
QuaternionView = namedtuple("Quaternion", "x y z w")
PoseView = namedtuple("Pose", "position orientation")
PoseWithCovarianceView = namedtuple("PoseWithCovariance", "pose covariance")
TwistView = namedtuple("Twist", "linear angular")
TwistWithCovarianceView = namedtuple("TwistWithCovariance", "twist covariance")
ImuView = namedtuple("Imu", "header orientation orientation_covariance angular_velocity "
                            "angular_velocity_covariance linear_acceleration linear_acceleration_covariance")
OdometryView = namedtuple("Odometry", "header child_frame_id pose twist")
PoseStampedView = namedtuple("PoseStamped", "header pose")
Vector3StampedView = namedtuple("Vector3Stamped", "header vector")
JointStateView = namedtuple("JointState", "header name position velocity effort")
ClockView = namedtuple("Clock", "clock")

_U32_AT = _U32.unpack_from
_TIME_AT = _TIME.unpack_from
_D3_AT = _D3.unpack_from
_D4_AT = _D4.unpack_from
_D7_AT = _D7.unpack_from


def _f64(data: bytes, count: int, at: int) -> np.ndarray:
    return np.frombuffer(data, "<f8", count, at)


def _string_at(data: bytes, at: int) -> tuple[str, int]:
    """A CDR string at absolute offset ``at`` (4-aligned by the caller) -> (text, offset after it)."""
    n = _U32_AT(data, at)[0]
    if n == 0 or data[at + 3 + n] != 0:  # the length counts the terminating NUL
        raise ValueError(f"malformed CDR string at byte {at}")
    return data[at + 4:at + 3 + n].decode(), at + 4 + n


def _align(at: int, n: int) -> int:
    """Absolute offset ``at`` aligned to ``n`` from the body's start (4 bytes in)."""
    return at + (-(at - 4)) % n


def _header_at(data: bytes) -> tuple[HeaderView, int]:
    frame, at = _string_at(data, 12)
    return HeaderView(TimeView(*_TIME_AT(data, 4)), frame), at


def string_data(data: bytes) -> str:
    """A std_msgs/String's text from its CDR bytes ("" for bytes that are not one: a malformed
    message counts as unsigned where it is checked)."""
    try:
        return _string_at(data, 4)[0]
    except (ValueError, IndexError, UnicodeDecodeError, struct.error):
        return ""


def leading_stamp_ns(data: bytes) -> int:
    """The stamp [ns] of a message whose first field is a Time or a Header (a Clock, every stamped
    type), read from its CDR bytes without decoding the rest."""
    sec, nanosec = _TIME_AT(data, 4)
    return sec * 1_000_000_000 + nanosec


#: message types whose first field is a Header or a Time: ``leading_stamp_ns`` reads their stamp
LEADING_STAMP_TYPES = frozenset({
    "rosgraph_msgs/msg/Clock", "sensor_msgs/msg/Imu", "sensor_msgs/msg/JointState",
    "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/Vector3Stamped", "geometry_msgs/msg/TransformStamped",
    "nav_msgs/msg/Odometry", "nav_msgs/msg/Path", "diagnostic_msgs/msg/DiagnosticArray",
})


def first_transform_stamp_ns(data: bytes) -> int | None:
    """The stamp [ns] of a tf2_msgs/TFMessage's first transform (None when it holds none)."""
    (n,) = _U32_AT(data, 4)
    return leading_stamp_ns(data[4:]) if n else None


def stamp_reader(msgtype: str):
    """'pkg/msg/Name' -> a function of CDR bytes giving the message's own stamp [ns] (None: it has
    none to give), or None for a type that carries no stamp (a String, a Float64MultiArray)."""
    if msgtype in LEADING_STAMP_TYPES:
        return stamp_if_any
    if msgtype == "tf2_msgs/msg/TFMessage":
        def tf_stamp(data: bytes) -> int | None:
            try:
                return first_transform_stamp_ns(data)
            except struct.error:
                return None
        return tf_stamp
    return None


def stamp_if_any(data: bytes) -> int | None:
    """``leading_stamp_ns``, or None for bytes too short to hold a stamp (a refused message's)."""
    try:
        return leading_stamp_ns(data)
    except struct.error:
        return None


def _read_clock(data: bytes) -> ClockView:
    return ClockView(TimeView(*_TIME_AT(data, 4)))


def _read_imu(data: bytes) -> ImuView:
    h, at = _header_at(data)
    at = _align(at, 8)
    return ImuView(h, QuaternionView(*_D4_AT(data, at)), _f64(data, 9, at + 32),
                   Vector3View(*_D3_AT(data, at + 104)), _f64(data, 9, at + 128),
                   Vector3View(*_D3_AT(data, at + 200)), _f64(data, 9, at + 224))


def _read_odometry(data: bytes) -> OdometryView:
    h, at = _header_at(data)
    child, at = _string_at(data, _align(at, 4))
    at = _align(at, 8)
    px, py, pz, qx, qy, qz, qw = _D7_AT(data, at)
    lin, ang = _D3_AT(data, at + 344), _D3_AT(data, at + 368)
    return OdometryView(h, child,
                        PoseWithCovarianceView(PoseView(Vector3View(px, py, pz), QuaternionView(qx, qy, qz, qw)),
                                               _f64(data, 36, at + 56)),
                        TwistWithCovarianceView(TwistView(Vector3View(*lin), Vector3View(*ang)),
                                                _f64(data, 36, at + 392)))


def _read_pose_stamped(data: bytes) -> PoseStampedView:
    h, at = _header_at(data)
    px, py, pz, qx, qy, qz, qw = _D7_AT(data, _align(at, 8))
    return PoseStampedView(h, PoseView(Vector3View(px, py, pz), QuaternionView(qx, qy, qz, qw)))


def _read_vector3_stamped(data: bytes) -> Vector3StampedView:
    h, at = _header_at(data)
    return Vector3StampedView(h, Vector3View(*_D3_AT(data, _align(at, 8))))


def _float64_seq_at(data: bytes, at: int) -> tuple[tuple, int]:
    at = _align(at, 4)
    n = _U32_AT(data, at)[0]
    at += 4
    if not n:
        return (), at
    at = _align(at, 8)
    if at + 8 * n > len(data):
        raise ValueError(f"CDR sequence of {n} float64 runs past the message's {len(data)} bytes")
    return struct.unpack_from(f"<{n}d", data, at), at + 8 * n


# the last name sequence decoded, as (its bytes from the count on, the names): rotor names repeat,
# and a CDR sequence of strings is prefix-free, so equal leading bytes are equal names
_last_names: tuple[bytes, tuple] = (b"", ())


def _read_joint_state(data: bytes) -> JointStateView:
    global _last_names
    h, at = _header_at(data)
    at = _align(at, 4)
    encoded, names = _last_names
    if encoded and data.startswith(encoded, at):
        at += len(encoded)
    else:
        start = at
        count = _U32_AT(data, at)[0]
        at += 4
        if count > len(data) // 5:  # each name takes at least 5 bytes: a wrong count, not a huge message
            raise ValueError(f"CDR name sequence of {count} strings in a {len(data)}-byte message")
        decoded = []
        for _ in range(count):
            name, at = _string_at(data, _align(at, 4))
            decoded.append(name)
        names = tuple(decoded)
        _last_names = (data[start:at], names)
    position, at = _float64_seq_at(data, at)
    velocity, at = _float64_seq_at(data, at)
    effort, at = _float64_seq_at(data, at)
    return JointStateView(h, names, position, velocity, effort)


def _decoders() -> dict[type, Callable[[bytes], Any]]:
    from geometry_msgs.msg import PoseStamped, Vector3Stamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState

    return {Clock: _read_clock, Imu: _read_imu, Odometry: _read_odometry, PoseStamped: _read_pose_stamped,
            Vector3Stamped: _read_vector3_stamped, JointState: _read_joint_state}


_READERS = _decoders()


class MalformedMessage(ValueError):
    """CDR bytes that do not hold a message of the expected type."""


def deserializer(msg_type) -> Callable[[bytes], Any] | None:
    """bytes -> read-only view of a ``msg_type`` message (None: no fast path for this type).

    Raises MalformedMessage, naming the type, for bytes that do not decode (too short, a string
    without its NUL, a count past the end)."""
    read = _READERS.get(msg_type)
    if read is None:
        return None
    name = msg_type.__name__

    def decode(data: bytes, _read=read) -> Any:
        if data[:4] != _ENCAPSULATION:
            try:
                return deserialize_message(data, msg_type)
            except Exception as exc:  # rclpy raises its own error types
                raise MalformedMessage(f"{name}: {exc}") from None
        try:
            return _read(data)
        except (struct.error, ValueError, IndexError, UnicodeDecodeError) as exc:
            raise MalformedMessage(f"{name} of {len(data)} bytes does not decode: {exc}") from None

    return decode
