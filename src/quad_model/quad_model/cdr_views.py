"""The one CDR reader of the graph's messages: bytes -> read-only views, in either byte order.

A view is a named tuple with the message's field names and nesting (``m.header.stamp.sec``,
``m.pose.pose.position.x``, ``m.pose.covariance[0]``), the fixed arrays as read-only float64 numpy
views of the bytes, sequences as tuples: it reads as the message does for everything a node or
an analysis reads, in 3-8 us where rclpy builds the Python message in 15-60 us. Plain CDR,
encapsulation 00 01 (little endian, what rclpy sends here) or 00 00 (big endian), fields aligned
to their size from the start of the body (4 bytes in). The nodes read their inputs with it
(flight_ros.cdr.deserializer) and the bag reader its recorded messages (flight_analysis.cdr_fields).

``read(type_name, data)`` -> the view, for the types of READERS; it raises ValueError,
struct.error, IndexError or UnicodeDecodeError for bytes that do not hold the type (the callers
turn that into their own one-line error). Stamps: ``leading_stamp_ns`` and ``stamp_reader``.
Pure: struct and numpy only.
"""
from __future__ import annotations

import struct
from collections import namedtuple
from typing import Any, Callable

import numpy as np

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
StringView = namedtuple("String", "data")


def _align(at: int, n: int) -> int:
    """Absolute offset ``at`` aligned to ``n`` from the body's start (4 bytes in)."""
    return at + (-(at - 4)) % n


class _Codec:
    """The readers of one byte order ('<' little, '>' big endian)."""

    def __init__(self, e: str):
        self.e, self.f8 = e, np.dtype(e + "f8")
        self.u32 = struct.Struct(e + "I").unpack_from
        self.time = struct.Struct(e + "iI").unpack_from
        self.d3 = struct.Struct(e + "3d").unpack_from
        self.d4 = struct.Struct(e + "4d").unpack_from
        self.d7 = struct.Struct(e + "7d").unpack_from
        # the last name sequence read, as (its bytes from the count on, the names): rotor names
        # repeat, and a CDR sequence of strings is prefix-free, so equal leading bytes are equal names
        self._last_names: tuple[bytes, tuple] = (b"", ())

    def f64(self, data: bytes, count: int, at: int) -> np.ndarray:
        return np.frombuffer(data, self.f8, count, at)

    def string_at(self, data: bytes, at: int) -> tuple[str, int]:
        """A CDR string at absolute offset ``at`` (4-aligned by the caller) -> (text, offset after it)."""
        n = self.u32(data, at)[0]
        if n == 0 or data[at + 3 + n] != 0:  # the length counts the terminating NUL
            raise ValueError(f"malformed CDR string at byte {at}")
        return data[at + 4:at + 3 + n].decode(), at + 4 + n

    def header_at(self, data: bytes) -> tuple[HeaderView, int]:
        frame, at = self.string_at(data, 12)
        return HeaderView(TimeView(*self.time(data, 4)), frame), at

    def clock(self, data: bytes) -> ClockView:
        return ClockView(TimeView(*self.time(data, 4)))

    def string(self, data: bytes) -> StringView:
        return StringView(self.string_at(data, 4)[0])

    def imu(self, data: bytes) -> ImuView:
        h, at = self.header_at(data)
        at = _align(at, 8)
        return ImuView(h, QuaternionView(*self.d4(data, at)), self.f64(data, 9, at + 32),
                       Vector3View(*self.d3(data, at + 104)), self.f64(data, 9, at + 128),
                       Vector3View(*self.d3(data, at + 200)), self.f64(data, 9, at + 224))

    def odometry(self, data: bytes) -> OdometryView:
        h, at = self.header_at(data)
        child, at = self.string_at(data, _align(at, 4))
        at = _align(at, 8)
        px, py, pz, qx, qy, qz, qw = self.d7(data, at)
        lin, ang = self.d3(data, at + 344), self.d3(data, at + 368)
        return OdometryView(h, child,
                            PoseWithCovarianceView(PoseView(Vector3View(px, py, pz), QuaternionView(qx, qy, qz, qw)),
                                                   self.f64(data, 36, at + 56)),
                            TwistWithCovarianceView(TwistView(Vector3View(*lin), Vector3View(*ang)),
                                                    self.f64(data, 36, at + 392)))

    def pose_stamped(self, data: bytes) -> PoseStampedView:
        h, at = self.header_at(data)
        px, py, pz, qx, qy, qz, qw = self.d7(data, _align(at, 8))
        return PoseStampedView(h, PoseView(Vector3View(px, py, pz), QuaternionView(qx, qy, qz, qw)))

    def vector3_stamped(self, data: bytes) -> Vector3StampedView:
        h, at = self.header_at(data)
        return Vector3StampedView(h, Vector3View(*self.d3(data, _align(at, 8))))

    def float64_seq_at(self, data: bytes, at: int) -> tuple[tuple, int]:
        at = _align(at, 4)
        n = self.u32(data, at)[0]
        at += 4
        if not n:
            return (), at
        at = _align(at, 8)
        if at + 8 * n > len(data):
            raise ValueError(f"CDR sequence of {n} float64 runs past the message's {len(data)} bytes")
        return struct.unpack_from(f"{self.e}{n}d", data, at), at + 8 * n

    def joint_state(self, data: bytes) -> JointStateView:
        h, at = self.header_at(data)
        at = _align(at, 4)
        encoded, names = self._last_names
        if encoded and data.startswith(encoded, at):
            at += len(encoded)
        else:
            start = at
            count = self.u32(data, at)[0]
            at += 4
            if count > len(data) // 5:  # each name takes at least 5 bytes: a wrong count, not a huge message
                raise ValueError(f"CDR name sequence of {count} strings in a {len(data)}-byte message")
            decoded = []
            for _ in range(count):
                name, at = self.string_at(data, _align(at, 4))
                decoded.append(name)
            names = tuple(decoded)
            self._last_names = (data[start:at], names)
        position, at = self.float64_seq_at(data, at)
        velocity, at = self.float64_seq_at(data, at)
        effort, at = self.float64_seq_at(data, at)
        return JointStateView(h, names, position, velocity, effort)


#: encapsulation (the bytes' first two) -> its codec
CODECS = {b"\x00\x01": _Codec("<"), b"\x00\x00": _Codec(">")}
_LE = CODECS[b"\x00\x01"]

#: type name ('pkg/msg/Name') -> the codec method that reads it
READERS: dict[str, str] = {
    "rosgraph_msgs/msg/Clock": "clock", "sensor_msgs/msg/Imu": "imu", "nav_msgs/msg/Odometry": "odometry",
    "geometry_msgs/msg/PoseStamped": "pose_stamped", "geometry_msgs/msg/Vector3Stamped": "vector3_stamped",
    "sensor_msgs/msg/JointState": "joint_state", "std_msgs/msg/String": "string",
}


def reader_table(type_name: str) -> dict[bytes, Callable[[bytes], Any]]:
    """'pkg/msg/Name' -> {the 4 encapsulation bytes: the function of CDR bytes giving its view} for
    each byte order ({} for a type without a view): the nodes' hot path looks its reader up once."""
    method = READERS.get(type_name)
    if method is None:
        return {}
    return {enc + b"\x00\x00": getattr(c, method) for enc, c in CODECS.items()}


def reader(type_name: str) -> Callable[[bytes], Any] | None:
    """'pkg/msg/Name' -> a function of CDR bytes (either byte order) giving its view; None for a
    type without one. Bytes of another encapsulation raise ValueError."""
    table = reader_table(type_name)
    if not table:
        return None

    def read(data: bytes, _table=table) -> Any:
        fn = _table.get(data[:4])
        if fn is None:
            raise ValueError(f"not plain CDR (encapsulation {data[:4].hex()})")
        return fn(data)

    return read


def string_data(data: bytes) -> str:
    """A std_msgs/String's text from its CDR bytes ("" for bytes that are not one: a malformed
    message counts as unsigned where it is checked)."""
    try:
        return CODECS[data[:2]].string_at(data, 4)[0]
    except (KeyError, ValueError, IndexError, UnicodeDecodeError, struct.error):
        return ""


def leading_stamp_ns(data: bytes) -> int:
    """The stamp [ns] of a message whose first field is a Time or a Header (a Clock, every stamped
    type), read from its CDR bytes without decoding the rest."""
    sec, nanosec = CODECS.get(data[:2], _LE).time(data, 4)
    return sec * 1_000_000_000 + nanosec


#: message types whose first field is a Header or a Time: ``leading_stamp_ns`` reads their stamp
LEADING_STAMP_TYPES = frozenset({
    "rosgraph_msgs/msg/Clock", "sensor_msgs/msg/Imu", "sensor_msgs/msg/JointState",
    "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/Vector3Stamped", "geometry_msgs/msg/TransformStamped",
    "nav_msgs/msg/Odometry", "nav_msgs/msg/Path", "diagnostic_msgs/msg/DiagnosticArray",
})


def first_transform_stamp_ns(data: bytes) -> int | None:
    """The stamp [ns] of a tf2_msgs/TFMessage's first transform (None when it holds none)."""
    (n,) = CODECS.get(data[:2], _LE).u32(data, 4)
    return leading_stamp_ns(data[:4] + data[8:]) if n else None


def stamp_if_any(data: bytes) -> int | None:
    """``leading_stamp_ns``, or None for bytes too short to hold a stamp (a refused message's)."""
    try:
        return leading_stamp_ns(data)
    except struct.error:
        return None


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
