"""Read a flight bag (any rosbag2 bag of this graph) into numpy arrays, with rosbags only."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from quad_model import topics
from quad_model.frames import quat_to_euler, rotation_matrix
from quad_model.units import rad_s_to_rpm

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


@dataclass
class Series:
    """A stamped signal: t (K,) [s] from the message header, v (K, n)."""

    t: np.ndarray
    v: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class Flight:
    """What one bag holds, by topic. truth/state v: (K, 12) p, v_world, euler, rates;
    rotors/cmd v: (K, 4) rpm; imu v: (K, 6) specific force, gyro; events: dicts in bag order."""

    path: Path
    truth: Series | None = None
    state: Series | None = None
    imu: Series | None = None
    rotors: Series | None = None
    cmd: Series | None = None
    moment_ext: Series | None = None
    target: Series | None = None
    reference: Series | None = None
    events: list[dict] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)

    def event(self, kind: str) -> dict | None:
        return next((e for e in self.events if e.get("event") == kind), None)

    def rotor_limits(self) -> tuple[float, float] | None:
        """(w_min, w_max) [rpm] the plant announced in its start event."""
        e = self.event("start")
        return (e["w_min"], e["w_max"]) if e and "w_min" in e else None


def deserialize(raw: bytes, msgtype: str):
    """CDR bytes -> message, tolerating the up-to-7 bytes of end padding that rclpy (Fast CDR)
    writes and rosbags' strict check (at most 3) refuses, e.g. for JointState."""
    if len(raw) < 4 or bytes(raw[:2]) not in (b"\x00\x00", b"\x00\x01"):
        raise ValueError(f"invalid CDR encapsulation in a {msgtype} message")
    msgdef = TYPESTORE.get_msgdef(msgtype)
    func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    msg, pos = func(memoryview(raw)[4:], 0, msgdef.cls, TYPESTORE)
    if pos + 4 + 7 < len(raw):
        raise ValueError(f"CDR size mismatch in a {msgtype} message ({len(raw)} bytes, {pos + 4} used)")
    return msg


def _t(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _odom(msg, twist_body: bool) -> list[float]:
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    euler = quat_to_euler(np.array([o.x, o.y, o.z, o.w]))
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    v = np.array([lin.x, lin.y, lin.z])
    if twist_body:
        v = rotation_matrix(euler) @ v
    return [p.x, p.y, p.z, *v, *euler, ang.x, ang.y, ang.z]


def _rotors(msg) -> list[float]:
    names = list(msg.name)
    idx = [names.index(j) for j in topics.ROTOR_JOINTS]
    return list(rad_s_to_rpm(np.asarray(msg.velocity, dtype=float)[idx]))


_DECODERS = {
    topics.GROUND_TRUTH: ("truth", lambda m: _odom(m, twist_body=False)),
    topics.STATE: ("state", lambda m: _odom(m, twist_body=True)),
    topics.IMU: ("imu", lambda m: [m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z,
                                   m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]),
    topics.ROTOR_SPEEDS: ("rotors", _rotors),
    topics.ROTOR_CMD: ("cmd", _rotors),
    topics.MOMENT_EXT: ("moment_ext", lambda m: [m.vector.x, m.vector.y, m.vector.z]),
    topics.TARGET: ("target", lambda m: [m.pose.position.x, m.pose.position.y, m.pose.position.z]),
    topics.REFERENCE: ("reference", lambda m: _odom(m, twist_body=False)),
}


def read_flight(path: str | Path, only: set[str] | None = None) -> Flight:
    """Decode the graph's topics of a bag (in any namespace) into a Flight.

    ``only``: the Flight fields to decode (e.g. {"truth", "cmd"}); events are always read.
    Decoding is the cost of reading (~20 us a message), so analyses ask for what they use.
    """
    path = Path(path)
    if not (path / "metadata.yaml").is_file():
        raise FileNotFoundError(f"{path} is not a rosbag2 bag (no metadata.yaml)")
    flight = Flight(path)
    rows: dict[str, tuple[list, list]] = {}
    with Reader(path) as reader:
        for conn, _, raw in reader.messages():
            key = next((k for k in _DECODERS if conn.topic == "/" + k or conn.topic.endswith("/" + k)), None)
            flight.counts[conn.topic] = flight.counts.get(conn.topic, 0) + 1
            is_event = conn.topic.endswith(topics.EVENTS)
            if not is_event and (key is None or (only is not None and _DECODERS[key][0] not in only)):
                continue
            msg = deserialize(raw, conn.msgtype)
            if is_event:
                try:
                    flight.events.append(json.loads(msg.data))
                except json.JSONDecodeError:
                    flight.events.append({"event": "unparsed", "data": msg.data})
                continue
            attr, decode = _DECODERS[key]
            if key == topics.STATE and msg.pose.covariance[0] < 0:
                continue  # "no estimate yet" (the EKF before its first pose)
            ts, vs = rows.setdefault(attr, ([], []))
            ts.append(_t(msg))
            vs.append(decode(msg))
    for attr, (ts, vs) in rows.items():
        order = np.argsort(np.asarray(ts), kind="stable")
        setattr(flight, attr, Series(np.asarray(ts)[order], np.asarray(vs, dtype=float)[order]))
    return flight
