"""Read a flight bag (any rosbag2 bag of this graph) into numpy arrays, with rosbags only.

A damaged bag is read as far as it is intact: a segment file that is missing, or cut short (a
full disk, a copy interrupted), costs only its own messages. Each loss is a gap in
``Flight.gaps``: {"topics": [...], "from_s", "to_s" (bag receive time, sim s), "messages_lost",
"why": "segment bag_7.mcap truncated (812 of 2000 messages intact)"}. An MCAP segment cut in the
middle is read record by record (the mcap package's stream reader) up to its last whole chunk.
"""
from __future__ import annotations

import json
import sqlite3
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np
import yaml
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError
from rosbags.typesys import Stores, get_typestore

from quad_model import guard, topics
from quad_model.frames import quat_to_euler, rotation_matrix
from quad_model.units import rad_s_to_rpm

from . import cdr_fields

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
    #: the commands the plant applied, one per tick (plant/applied_cmd; rotor_cmd in older bags)
    cmd: Series | None = None
    #: every rotor_cmd message the controller signed, as recorded (None in older bags: then cmd)
    cmd_recorded: Series | None = None
    moment_ext: Series | None = None
    target: Series | None = None
    reference: Series | None = None
    events: list[dict] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    #: what a damaged bag lost: one dict per missing or truncated segment (see the module doc)
    gaps: list[dict] = field(default_factory=list)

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


# topic -> (Flight field, how a message's values become the field's row); messages of another
# type than topics.TYPES names are counted, not decoded
_FIELDS = {
    topics.GROUND_TRUTH: ("truth", "odom_body"),
    topics.STATE: ("state", "odom_body"),
    topics.IMU: ("imu", "values"),
    topics.ROTOR_SPEEDS: ("rotors", "rotors"),
    topics.ROTOR_CMD: ("cmd", "rotors"),
    topics.APPLIED_CMD: ("applied", "rotors"),
    topics.MOMENT_EXT: ("moment_ext", "values"),
    topics.TARGET: ("target", "values"),
    topics.REFERENCE: ("reference", "odom_world"),
}


def _message_fields(msg, msgtype: str):
    """A deserialized message -> (stamp [s], frame_id bytes, values) as cdr_fields' decoders give them."""
    h = msg.header
    t = h.stamp.sec + h.stamp.nanosec * 1e-9
    frame = h.frame_id.encode()
    if msgtype == "nav_msgs/msg/Odometry":
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
        return t, frame, (p.x, p.y, p.z, o.x, o.y, o.z, o.w, float(msg.pose.covariance[0]),
                               lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
    if msgtype == "sensor_msgs/msg/Imu":
        a, w = msg.linear_acceleration, msg.angular_velocity
        return t, frame, (a.x, a.y, a.z, w.x, w.y, w.z)
    if msgtype == "geometry_msgs/msg/Vector3Stamped":
        return t, frame, (msg.vector.x, msg.vector.y, msg.vector.z)
    if msgtype == "geometry_msgs/msg/PoseStamped":
        p = msg.pose.position
        return t, frame, (p.x, p.y, p.z)
    return t, frame, (tuple(msg.name), tuple(float(v) for v in msg.velocity))   # JointState


_NAN4 = (float("nan"),) * 4
#: the world frame's name in bags recorded before 2026-12-20, whose ground_truth/odom carried the
#: world-frame velocity (now the twist is in the child frame, the body, as Odometry says)
_LEGACY_WORLD = b"world_ned"
_SIGNED = guard.PREFIX.encode()


def _rotor_row(names: tuple, velocity: tuple) -> tuple:
    """(names, velocities [rad/s]) -> the 4 rotors' speeds [rad/s] in ROTOR_JOINTS order, NaN for a
    malformed message (recorded as it came; the nodes refused it)."""
    if len(velocity) != len(names) or not set(topics.ROTOR_JOINTS) <= set(names):
        return _NAN4
    return tuple(velocity[names.index(j)] for j in topics.ROTOR_JOINTS)


def _take(flight: Flight, rows: dict[str, tuple[list, list]], topic: str, msgtype: str, raw: bytes,
          only: set[str] | None, rosbags_decode: bool = False) -> None:
    """Count one message and, when it is one of the graph's topics asked for, decode it into rows."""
    flight.counts[topic] = flight.counts.get(topic, 0) + 1
    if topic.endswith(topics.EVENTS):
        try:
            data = cdr_fields.string(raw)
        except (ValueError, struct.error, UnicodeDecodeError):
            data = deserialize(raw, msgtype).data
        try:
            flight.events.append(json.loads(data))
        except json.JSONDecodeError:
            flight.events.append({"event": "unparsed", "data": data})
        return
    key = _topic_key(topic)
    if key is None or msgtype != topics.TYPES[key]:
        return
    attr, kind = _FIELDS[key]
    if only is not None and (attr if attr != "applied" else "cmd") not in only:
        return
    if key == topics.APPLIED_CMD:   # a batch of ticks: rows of t [s] and the 4 rotors [rad/s]
        data = np.asarray(deserialize(raw, msgtype).data, dtype=float).reshape(-1, 5)
        ts, vs = rows.setdefault(attr, ([], []))
        ts.extend(data[:, 0].tolist())
        vs.extend(map(tuple, data[:, 1:]))
        return
    fields = None
    if not rosbags_decode:
        try:
            fields = cdr_fields.DECODERS[msgtype](raw)
        except (ValueError, struct.error, UnicodeDecodeError):
            pass   # not what the type's layout says: rosbags' deserializer names what is wrong
    t, frame, values = fields or _message_fields(deserialize(raw, msgtype), msgtype)
    if kind == "rotors":
        values = _rotor_row(*values)
        if key == topics.ROTOR_CMD and not frame.startswith(_SIGNED):
            attr = "cmd_unsigned"  # not the run's controller's (a rogue's), unless no command is signed
    elif kind != "values":
        if key == topics.GROUND_TRUTH and frame == _LEGACY_WORLD:
            attr = "truth_world"   # a bag from before the Odometry convention: the twist in the world
        if key == topics.STATE and values[7] < 0:
            return  # "no estimate yet" (the EKF before its first pose)
        values = values[:7] + values[8:]
    ts, vs = rows.setdefault(attr, ([], []))
    ts.append(t)
    vs.append(values)


def _topic_key(topic: str) -> str | None:
    """The graph topic (in any namespace) a recorded topic is, or None."""
    key = _KEYS.get(topic)
    if key is None and topic not in _KEYS:
        key = _KEYS[topic] = next((k for k in _FIELDS if topic == "/" + k or topic.endswith("/" + k)), None)
    return key


_KEYS: dict[str, str | None] = {}


def _finish(kind: str, v: np.ndarray) -> np.ndarray:
    """Decoded rows -> the Flight field's values: odometry (p, q, v, w) -> (p, v_world, euler, w);
    rotor speeds [rad/s] -> [rpm]."""
    if kind == "rotors":
        return rad_s_to_rpm(v)
    if kind == "values":
        return v
    euler = quat_to_euler(v[:, 3:7])
    vel = v[:, 7:10]
    if kind == "odom_body":
        vel = np.einsum("kij,kj->ki", rotation_matrix(euler), vel)
    return np.concatenate([v[:, 0:3], vel, euler, v[:, 10:13]], axis=1)


def bag_info(path: Path) -> dict:
    """metadata.yaml's rosbag2_bagfile_information (a malformed file: ValueError naming it)."""
    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise ValueError(f"{path / 'metadata.yaml'}: not a rosbag2 metadata file ({exc})") from None
    return info


_MCAP_MAGIC = b"\x89MCAP0\r\n"


def _looks_damaged(path: Path, info: dict) -> bool:
    """A listed segment is missing, or an MCAP one does not end in its magic (cut short): cheap
    checks (no file is read beyond its last 8 bytes) that keep intact bags on rosbags' reader."""
    for rel in info.get("relative_file_paths") or []:
        file = path / rel
        if not file.is_file():
            return True
        if file.suffix == ".mcap":
            with open(file, "rb") as f:
                if f.seek(0, 2) < 16:
                    return True
                f.seek(-8, 2)
                if f.read(8) != _MCAP_MAGIC:
                    return True
    return False


#: what _mcap_messages yields for a chunk whose checksum does not match: (DAMAGED, "", start ns, end ns)
DAMAGED = "<damaged chunk>"


def _mcap_messages(file: Path) -> Iterator[tuple[str, str, int, bytes | int]]:
    """(topic, msgtype, log time ns, cdr) of an MCAP file in file order, up to where it is cut; a
    chunk whose CRC does not match what was written (flight_analysis.mcap_checksums) is skipped and
    stands as (DAMAGED, "", its first, its last message time ns).

    Raises whatever the stream reader meets at a cut (EndOfFile, a short record): the caller
    keeps the messages yielded until then."""
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    with open(file, "rb") as f:
        channels.update(_summary_channels(f))   # a damaged first chunk may hold the channel records
        for outer in StreamReader(f, emit_chunks=True).records:
            if isinstance(outer, Chunk):
                try:
                    records = breakup_chunk(outer, validate_crc=True)
                except CRCValidationError:   # one damaged chunk: the file's later chunks still read
                    yield DAMAGED, "", outer.message_start_time, outer.message_end_time
                    continue
            else:
                records = [outer]
            for rec in records:
                if isinstance(rec, Message):
                    topic, msgtype = channels[rec.channel_id]
                    yield topic, msgtype, rec.log_time, rec.data
                elif isinstance(rec, Channel):
                    channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec.name


def _summary_channels(f) -> dict[int, tuple[str, str]]:
    """channel id -> (topic, msgtype) from an MCAP file's summary section ({} where it has none:
    a file cut short); leaves the file at its start."""
    from mcap.reader import make_reader

    try:
        summary = make_reader(f).get_summary()
        return {} if summary is None else {cid: (c.topic, summary.schemas[c.schema_id].name if c.schema_id in
                                                 summary.schemas else "") for cid, c in summary.channels.items()}
    except Exception:   # no (intact) summary: the stream's own channel records serve
        return {}
    finally:
        f.seek(0)


def _sqlite_messages(file: Path) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, receive time ns, cdr) of a rosbag2 sqlite3 segment, in time order."""
    con = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
    try:
        yield from con.execute("SELECT topics.name, topics.type, messages.timestamp, messages.data FROM messages "
                               "JOIN topics ON messages.topic_id = topics.id ORDER BY messages.timestamp")
    finally:
        con.close()


def _read_segments(path: Path, info: dict, flight: Flight, rows: dict, only: set[str] | None,
                   rosbags_decode: bool = False) -> None:
    """Read a damaged bag one segment at a time, each as far as it is intact; record the gaps."""
    for topic, msgtype, _, raw in segment_messages(path, info, flight.gaps):
        _take(flight, rows, topic, msgtype, raw, only, rosbags_decode)


def segment_messages(path: Path, info: dict, gaps: list[dict]) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, t ns, cdr) of a bag read one segment at a time, each as far as it is
    intact (missing segments, cut ends and chunks failing their checksum are skipped); appends one
    gap per loss to ``gaps`` (see ``Flight.gaps``)."""
    files = {f["path"]: f for f in info.get("files") or []}
    recorded = sorted(t["topic_metadata"]["name"] for t in info.get("topics_with_message_count") or []
                      if t.get("message_count", 0) > 0)
    for rel in info.get("relative_file_paths") or []:
        entry = files.get(rel, {})
        start = int((entry.get("starting_time") or {}).get("nanoseconds_since_epoch", 0))
        end = start + int((entry.get("duration") or {}).get("nanoseconds", 0))
        expected = entry.get("message_count")
        file = path / rel
        name = Path(rel).name
        if not file.is_file():
            gaps.append(_gap(recorded, start, end, expected, f"segment {name} missing"))
            continue
        n, last, reason, damaged = 0, None, None, False
        messages = _mcap_messages(file) if file.suffix == ".mcap" else _sqlite_messages(file)
        while True:
            # only what the file's reader raises marks the segment's end; a bad message (CDR)
            # raises from the caller's decoding as it would for an intact bag
            try:
                topic, msgtype, t_ns, raw = next(messages)
            except StopIteration:
                break
            except sqlite3.Error as exc:
                reason = f"damaged: {exc}"
                break
            except Exception:   # the file ends inside a record: EndOfFile, a short read, a bad length
                reason = "truncated"
                break
            if topic == DAMAGED:   # raw: the chunk's last message time
                gaps.append(_gap(recorded, t_ns, raw, None, f"segment {name}: a chunk damaged (checksum mismatch), "
                                                            f"its messages skipped"))
                damaged = True
                continue
            yield topic, msgtype, t_ns, raw
            n, last = n + 1, t_ns
        if reason is None and expected is not None and n < expected and not damaged:
            reason = "truncated"   # ends cleanly at a record, short of what metadata.yaml counts
        if reason is not None:
            lost = None if expected is None else max(0, expected - n)
            why = f"segment {name} {reason} ({n} of {expected if expected is not None else '?'} messages intact)"
            gaps.append(_gap(recorded, last if last is not None else start, end, lost, why))


def bag_topics(path: str | Path) -> dict[str, tuple[str, int]]:
    """topic -> (msgtype, messages recorded) of a bag, from its metadata.yaml (ValueError naming a
    bag that is not one)."""
    path = Path(path)
    if not (path / "metadata.yaml").is_file():
        raise ValueError(f"{path} is not a rosbag2 bag (no metadata.yaml)")
    out = {}
    for t in bag_info(path).get("topics_with_message_count") or []:
        meta = t.get("topic_metadata") or {}
        out[meta.get("name", "")] = (meta.get("type", ""), int(t.get("message_count", 0)))
    return out


def raw_messages(path: str | Path, topics_: set[str], gaps: list[dict]) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, t ns, cdr) of ``topics_`` of a bag in time order, read around damage: an
    intact bag through rosbags; a damaged one (or one rosbags stops in) segment by segment, with
    one gap per loss appended to ``gaps``. After rosbags stops in a damaged file, messages stamped
    at or before the last one given are not given again."""
    path = Path(path)
    info = bag_info(path)
    last = -1
    if not _looks_damaged(path, info):
        try:
            with Reader(path) as reader:
                conns = [c for c in reader.connections if c.topic in topics_]
                for conn, t_ns, raw in reader.messages(connections=conns):
                    yield conn.topic, conn.msgtype, t_ns, raw
                    last = t_ns
            return
        except (ReaderError, ValueError, KeyError, IndexError, EOFError, OSError):
            pass   # damaged inside a file: on segment by segment from where rosbags stopped
    for topic, msgtype, t_ns, raw in segment_messages(path, info, gaps):
        if topic in topics_ and t_ns > last:
            yield topic, msgtype, t_ns, raw


def _gap(topics_: list[str], from_ns: int, to_ns: int, lost: int | None, why: str) -> dict:
    """One gap of a damaged bag: which topics, from when to when [s, bag receive time], why."""
    return {"topics": list(topics_), "from_s": round(from_ns * 1e-9, 6), "to_s": round(to_ns * 1e-9, 6),
            "messages_lost": lost, "why": why}


def read_flight(path: str | Path, only: set[str] | None = None, rosbags_decode: bool = False) -> Flight:
    """Decode the graph's topics of a bag (in any namespace) into a Flight.

    ``only``: the Flight fields to decode (e.g. {"truth", "cmd"}); events are always read.
    Decoding is most of the cost of reading, so analyses ask for what they use.
    ``rosbags_decode``: deserialize every message with rosbags instead of reading its fields in
    place (cdr_fields; a whole bag reads ~2x faster that way): the reference the fast way is tested against.
    """
    path = Path(path)
    if not (path / "metadata.yaml").is_file():
        raise FileNotFoundError(f"{path} is not a rosbag2 bag (no metadata.yaml)")
    info = bag_info(path)
    flight, rows = Flight(path), {}
    if not _looks_damaged(path, info):
        try:
            with Reader(path) as reader:
                for conn, _, raw in reader.messages():
                    _take(flight, rows, conn.topic, conn.msgtype, raw, only, rosbags_decode)
        except (ReaderError, ValueError, KeyError, IndexError, EOFError, OSError):
            # (a bad message raises again below, from the same place, naming itself)
            # damaged after all (inside a file: a checksum, a cut index): read segment by segment
            flight, rows = Flight(path), {}
            _read_segments(path, info, flight, rows, only, rosbags_decode)
    else:
        _read_segments(path, info, flight, rows, only, rosbags_decode)
    unsigned = rows.pop("cmd_unsigned", None)
    if unsigned is not None:
        if "cmd" in rows:
            flight.counts["rotor_cmd (unsigned, not the controller's)"] = len(unsigned[0])
        else:  # a graph without command signing (nodes started by hand): every command is the controller's
            rows["cmd"] = unsigned
    applied = rows.pop("applied", None)
    if applied is not None:
        # what the plant flew with: every figure (energy, saturation, laps) integrates these; the
        # rotor_cmd messages recorded (refused, repeated, late ones too) stay as cmd_recorded
        recorded = rows.pop("cmd", None)
        if recorded is not None:
            rows["cmd_recorded"] = recorded
        rows["cmd"] = applied
    kinds = {**dict(_FIELDS.values()), "cmd_unsigned": "rotors", "cmd_recorded": "rotors", "truth_world": "odom_world"}
    for attr, (ts, vs) in rows.items():
        order = np.argsort(np.asarray(ts), kind="stable")
        values = _finish(kinds[attr], np.asarray(vs, dtype=float)[order])
        setattr(flight, "truth" if attr == "truth_world" else attr, Series(np.asarray(ts)[order], values))
    return flight
