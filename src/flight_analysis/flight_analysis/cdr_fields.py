"""The fields a flight analysis reads, straight from a recorded message's CDR bytes.

rosbags' deserializer builds a full message object per message (~20-40 us for an Odometry);
reading a bag is mostly that. The graph's stream types have fixed layouts, so the few fields an
analysis uses are unpacked here with ``struct`` at their offsets (~2-4 us). Plain CDR, either
byte order (encapsulation 00 00 big, 00 01 little endian), fields aligned to their size from the
start of the body. Each decoder returns (stamp [s], frame_id bytes, values) or raises ValueError for
bytes that do not hold the type (the reader then falls back to rosbags, which says what is wrong).
``tests/unit/test_bags_and_scenarios.py`` checks these against rosbags on recorded bags.
"""
from __future__ import annotations

import struct
from typing import Callable


class _Layout:
    """Precompiled structs for one byte order."""

    def __init__(self, e: str):
        self.head = struct.Struct(e + "iII")      # stamp sec, nanosec, frame_id length
        self.u32 = struct.Struct(e + "I")
        self.d3 = struct.Struct(e + "3d")
        self.d6 = struct.Struct(e + "6d")
        self.d8 = struct.Struct(e + "8d")
        self.e = e


_LAYOUTS = {b"\x00\x00": _Layout(">"), b"\x00\x01": _Layout("<")}


def _align(pos: int, n: int) -> int:
    """Buffer offset ``pos`` rounded up to an n-byte boundary of the body (which starts at 4)."""
    return pos + (-(pos - 4)) % n


def _string(raw: bytes, L: _Layout, pos: int) -> tuple[bytes, int]:
    """-> (the string's bytes without its NUL, offset after it)."""
    pos = _align(pos, 4)
    (n,) = L.u32.unpack_from(raw, pos)
    if n < 1 or pos + 4 + n > len(raw):
        raise ValueError("string runs past the message")
    return raw[pos + 4:pos + 3 + n], pos + 4 + n


def _header(raw: bytes) -> tuple[_Layout, float, bytes, int]:
    """-> (layout, stamp [s], frame_id bytes, offset after the header)."""
    L = _LAYOUTS.get(raw[:2])
    if L is None or len(raw) < 16:
        raise ValueError("not a CDR message")
    sec, nsec, n = L.head.unpack_from(raw, 4)
    if n < 1 or 16 + n > len(raw):
        raise ValueError("frame_id runs past the message")
    return L, sec + nsec * 1e-9, raw[16:15 + n], 16 + n


def odometry(raw: bytes) -> tuple[float, bytes, tuple[float, ...]]:
    """nav_msgs/Odometry -> position (3), orientation (4), pose.covariance[0], twist linear (3), angular (3)."""
    L, t, frame, pos = _header(raw)
    _, pos = _string(raw, L, pos)               # child_frame_id
    pos = _align(pos, 8)
    if pos + 85 * 8 > len(raw):
        raise ValueError("Odometry too short")
    return t, frame, L.d8.unpack_from(raw, pos) + L.d6.unpack_from(raw, pos + 43 * 8)


def imu(raw: bytes) -> tuple[float, bytes, tuple[float, ...]]:
    """sensor_msgs/Imu -> linear acceleration (3), angular velocity (3)."""
    L, t, frame, pos = _header(raw)
    pos = _align(pos, 8)
    if pos + 37 * 8 > len(raw):
        raise ValueError("Imu too short")
    return t, frame, L.d3.unpack_from(raw, pos + 25 * 8) + L.d3.unpack_from(raw, pos + 13 * 8)


def _first_vector(raw: bytes, size: int, what: str) -> tuple[float, bytes, tuple[float, ...]]:
    """The 3 doubles after the header of a message whose body after it is ``size`` doubles."""
    L, t, frame, pos = _header(raw)
    pos = _align(pos, 8)
    if pos + size * 8 > len(raw):
        raise ValueError(f"{what} too short")
    return t, frame, L.d3.unpack_from(raw, pos)


def vector3_stamped(raw: bytes) -> tuple[float, bytes, tuple[float, ...]]:
    """geometry_msgs/Vector3Stamped -> vector (3)."""
    return _first_vector(raw, 3, "Vector3Stamped")


def pose_stamped(raw: bytes) -> tuple[float, bytes, tuple[float, ...]]:
    """geometry_msgs/PoseStamped -> position (3)."""
    return _first_vector(raw, 7, "PoseStamped")


def joint_state(raw: bytes) -> tuple[float, bytes, tuple[tuple[str, ...], tuple[float, ...]]]:
    """sensor_msgs/JointState -> (names, velocities)."""
    L, t, frame, pos = _header(raw)
    pos = _align(pos, 4)
    (n_names,) = L.u32.unpack_from(raw, pos)
    pos += 4
    if n_names > len(raw):
        raise ValueError("JointState name count runs past the message")
    names = []
    for _ in range(n_names):
        name, pos = _string(raw, L, pos)
        names.append(name.decode())
    seqs = []
    for _ in range(2):                          # position, velocity
        pos = _align(pos, 4)
        (n,) = L.u32.unpack_from(raw, pos)
        pos += 4
        if n:
            pos = _align(pos, 8)
            if pos + 8 * n > len(raw):
                raise ValueError("JointState sequence runs past the message")
        seqs.append(struct.unpack_from(f"{L.e}{n}d", raw, pos))
        pos += 8 * n
    return t, frame, (tuple(names), seqs[1])


def string(raw: bytes) -> str:
    """std_msgs/String -> data."""
    L = _LAYOUTS.get(raw[:2])
    if L is None:
        raise ValueError("not a CDR message")
    return _string(raw, L, 4)[0].decode()


DECODERS: dict[str, Callable] = {
    "nav_msgs/msg/Odometry": odometry,
    "sensor_msgs/msg/Imu": imu,
    "geometry_msgs/msg/Vector3Stamped": vector3_stamped,
    "geometry_msgs/msg/PoseStamped": pose_stamped,
    "sensor_msgs/msg/JointState": joint_state,
}
