"""Faults a flight can be given on purpose (a scenario's ``faults:`` list), and the node-death policy.

Pure (no rclpy): the scenario validates its entries with ``parse_faults``, the launcher applies
the process faults, and a publishing node applies the topic faults of its own topics at the
source (``TopicFaults``), keyed by each message's stamp, so a topic fault hits exactly the same
ticks in every run of a lockstep flight.

Kinds (times in sim seconds; ``at`` the start, ``duration`` how long):

- ``kill``    {node, at, signal: SIGKILL | SIGTERM}: the node's process is killed.
- ``freeze``  {node, at, duration}: SIGSTOP, then SIGCONT.
- ``starve``  {node, at, duration, share}: the node gets only ``share`` of each 20 ms of CPU
  (SIGSTOP/SIGCONT duty cycle, as a CPU quota would).
- ``drop``    {topic, at, duration}: its publisher publishes nothing stamped in the window.
- ``corrupt`` {topic, at, duration, how}: what it publishes in the window is corrupted:
  ``nan`` (every value NaN), ``short`` (3 rotor speeds instead of 4; JointState topics),
  ``past`` / ``future`` (stamped STAMP_SHIFT s before / after its tick).
- ``rogue``   {at, duration, rpm, signed}: another node publishes full-throttle rotor_cmd, stamped
  with the tick in flight (the ``rogue_commander`` executable); ``signed: true``: with the run's
  stream tag under its own name (a confused second controller of the run), else unsigned.

``on_death`` (a scenario key, node -> policy): ``end`` (default: the run ends with an error
naming the node), ``continue`` (fly on without it), ``respawn`` (start it again; it ignores what
was published before it came back).
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
from dataclasses import asdict, dataclass

PROCESS_KINDS = ("kill", "freeze", "starve")
TOPIC_KINDS = ("drop", "corrupt")
KINDS = (*PROCESS_KINDS, *TOPIC_KINDS, "rogue")
CORRUPTIONS = ("nan", "short", "past", "future")
SIGNALS = ("SIGKILL", "SIGTERM")
POLICIES = ("end", "continue", "respawn")
#: s, the stamp error of a ``past`` / ``future`` corruption
STAMP_SHIFT = 0.5
#: topics carrying sensor_msgs/JointState (the only ones a ``short`` corruption applies to)
JOINT_STATE_TOPICS = ("rotor_speeds", "rotor_cmd")
_KEYS = {"kind", "at", "duration", "node", "topic", "signal", "how", "share", "rpm", "signed"}


class FaultError(ValueError):
    """A fault entry is malformed; the message names the entry and the key."""


@dataclass(frozen=True)
class Fault:
    """One fault of a flight; ``index`` its place in the scenario's list."""

    index: int
    kind: str
    at: float
    duration: float = 0.0
    node: str = ""
    topic: str = ""
    signal: str = "SIGKILL"
    how: str = ""
    share: float = 0.2
    rpm: float = 0.0   # rogue: 0 means the plant's maximum rotor speed
    signed: bool = False   # rogue: its commands carry the run's stream tag (its own name as sender)

    @property
    def end(self) -> float:
        return self.at + self.duration

    def label(self) -> str:
        """Short human name: ``kill ekf (SIGKILL)``, ``corrupt state/odom (nan)``."""
        what = self.node or self.topic or "rotor_cmd"
        extra = (self.signal if self.kind == "kill" else self.how if self.kind == "corrupt"
                 else "signed" if self.kind == "rogue" and self.signed else "")
        return f"{self.kind} {what}" + (f" ({extra})" if extra else "")

    def event_fields(self) -> dict:
        """The fields of its ``fault`` event on flight/events (``fault``: the kind)."""
        d = self.to_dict()
        d["fault"] = d.pop("kind")
        return d

    @classmethod
    def from_event(cls, e: dict) -> "Fault":
        """The fault of a recorded ``fault`` event (``event_fields`` read back)."""
        names = {f.name for f in dataclasses.fields(cls)} - {"kind"}
        return cls(kind=str(e.get("fault")), **{k: e[k] for k in names if k in e})

    def to_dict(self) -> dict:
        """The fields that mean something for this kind (as a scenario entry, plus index)."""
        keep = {"index", "kind", "at", "duration", "node", "topic",
                *{"kill": ("signal",), "corrupt": ("how",), "starve": ("share",), "rogue": ("rpm", "signed")}.get(self.kind, ())}
        return {k: v for k, v in asdict(self).items() if k in keep and v != ""}


def _num(entry: dict, key: str, where: str, default: float | None = None) -> float:
    v = entry.get(key, default)
    if v is None:
        raise FaultError(f"{where}.{key}: is required")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise FaultError(f"{where}.{key}: must be a finite number, got {v!r}")
    return float(v)


def parse_faults(raw, duration: float, nodes: list[str], topic_publishers: dict[str, str],
                 key: str = "faults") -> list[Fault]:
    """Validate a scenario's ``faults`` list. ``nodes``: the graph's nodes; ``topic_publishers``:
    topic -> the node publishing it. Raises FaultError naming ``faults[i].key``."""
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise FaultError(f"{key}: must be a list of fault entries, got {type(raw).__name__}")
    out = []
    for i, e in enumerate(raw):
        where = f"{key}[{i}]"
        if not isinstance(e, dict):
            raise FaultError(f"{where}: must be a mapping with a kind, got {e!r}")
        extra = sorted(set(e) - _KEYS)
        if extra:
            raise FaultError(f"{where}: unknown key(s) {extra}; allowed: {sorted(_KEYS)}")
        kind = e.get("kind")
        if kind not in KINDS:
            raise FaultError(f"{where}.kind: must be one of {list(KINDS)}, got {kind!r}")
        at = _num(e, "at", where)
        if not 0.0 <= at < duration:
            raise FaultError(f"{where}.at: must lie in the flight, 0 <= at < {duration:g} s, got {at:g}")
        dur = _num(e, "duration", where, None if kind not in ("kill",) else 0.0)
        if kind != "kill" and dur <= 0:
            raise FaultError(f"{where}.duration: must be positive, got {dur:g}")
        f = {"index": i, "kind": kind, "at": at, "duration": dur}
        if kind in PROCESS_KINDS:
            node = e.get("node")
            allowed = [n for n in nodes if n != "plant"]
            if node not in allowed:
                raise FaultError(f"{where}.node: must be a node of this graph other than the plant (which owns "
                                 f"time), one of {allowed}, got {node!r}")
            f["node"] = node
        elif "node" in e:
            raise FaultError(f"{where}.node: a {kind} fault names a topic, not a node")
        if kind in TOPIC_KINDS:
            topic = e.get("topic")
            if topic not in topic_publishers:
                raise FaultError(f"{where}.topic: must be a topic published in this graph, one of "
                                 f"{sorted(topic_publishers)}, got {topic!r}")
            f["topic"] = topic
        if kind == "kill":
            sig = e.get("signal", "SIGKILL")
            if sig not in SIGNALS:
                raise FaultError(f"{where}.signal: must be one of {list(SIGNALS)}, got {sig!r}")
            f["signal"] = sig
        if kind == "corrupt":
            how = e.get("how")
            if how not in CORRUPTIONS:
                raise FaultError(f"{where}.how: must be one of {list(CORRUPTIONS)}, got {how!r}")
            if how == "short" and f["topic"] not in JOINT_STATE_TOPICS:
                raise FaultError(f"{where}.how: short applies to the JointState topics {list(JOINT_STATE_TOPICS)}, "
                                 f"not {f['topic']}")
            f["how"] = how
        if kind == "starve":
            share = _num(e, "share", where, 0.2)
            if not 0.0 < share < 1.0:
                raise FaultError(f"{where}.share: must lie in (0, 1), got {share:g}")
            f["share"] = share
        if kind == "rogue":
            rpm = _num(e, "rpm", where, 0.0)
            if rpm < 0:
                raise FaultError(f"{where}.rpm: must be >= 0 (0: the plant's maximum), got {rpm:g}")
            f["rpm"] = rpm
            signed = e.get("signed", False)
            if not isinstance(signed, bool):
                raise FaultError(f"{where}.signed: must be true or false, got {signed!r}")
            f["signed"] = signed
        out.append(Fault(**f))
    return out


def parse_on_death(raw, nodes: list[str], key: str = "on_death") -> dict[str, str]:
    """Validate ``on_death`` (node -> end | continue | respawn); -> the policy of every node named."""
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise FaultError(f"{key}: must map node names to one of {list(POLICIES)}")
    allowed = [n for n in nodes if n != "plant"]
    for node, policy in raw.items():
        if node not in allowed:
            raise FaultError(f"{key}.{node}: not a node of this graph other than the plant; one of {allowed}")
        if policy not in POLICIES:
            raise FaultError(f"{key}.{node}: must be one of {list(POLICIES)}, got {policy!r}")
    return dict(raw)


def encode(faults: list[Fault]) -> str:
    """Topic faults -> the JSON string of a node's ``faults`` parameter ('' for none)."""
    return json.dumps([f.to_dict() for f in faults]) if faults else ""


def decode(text: str) -> list[Fault]:
    """A node's ``faults`` parameter -> its faults (raises FaultError on malformed JSON)."""
    if not text:
        return []
    try:
        return [Fault(**d) for d in json.loads(text)]
    except (ValueError, TypeError) as exc:
        raise FaultError(f"parameter faults: not a fault list ({exc})") from None


class TopicFaults:
    """The drop / corrupt faults of one published topic, applied by message stamp.

    ``apply(msg, ns)`` -> the message to publish (``msg`` itself, a corrupted copy) or None
    (dropped); ``started`` holds the faults whose window has begun (for the node's events)."""

    def __init__(self, faults: list[Fault]):
        self.faults = [(f, round(f.at * 1e9), round(f.end * 1e9)) for f in faults]
        self.started: set[int] = set()
        self.hits = 0

    def active(self, ns: int) -> Fault | None:
        for f, t0, t1 in self.faults:
            if t0 <= ns < t1:
                return f
        return None

    def apply(self, msg, ns: int):
        f = self.active(ns)
        if f is None:
            return msg
        self.hits += 1
        if f.kind == "drop":
            return None
        return corrupt(msg, f.how)


def _shift(stamp, seconds: float) -> None:
    ns = max(0, stamp.sec * 1_000_000_000 + stamp.nanosec + round(seconds * 1e9))
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


def corrupt(msg, how: str):
    """A corrupted deep copy of a graph message (the original is reused by its publisher)."""
    m = copy.deepcopy(msg)
    if how in ("past", "future"):
        _shift(m.header.stamp, -STAMP_SHIFT if how == "past" else STAMP_SHIFT)
        return m
    if how == "short":
        m.velocity = m.velocity[:3]
        return m
    nan = float("nan")
    for obj in _vectors(m):
        for axis in ("x", "y", "z"):
            setattr(obj, axis, nan)
    if hasattr(m, "velocity"):
        m.velocity = [nan] * len(m.velocity)
    return m


def _vectors(m) -> list:
    """The Point / Vector3 / Quaternion parts of a message, whatever its type."""
    out = []
    for path in ("pose.pose.position", "pose.pose.orientation", "twist.twist.linear", "twist.twist.angular",
                 "pose.position", "pose.orientation", "linear_acceleration", "angular_velocity", "vector"):
        obj = m
        try:
            for part in path.split("."):
                obj = getattr(obj, part)
        except AttributeError:
            continue
        out.append(obj)
    return out


def process_actions(faults: list[Fault]) -> list[tuple[float, Fault, str]]:
    """The launcher's actions of the process faults, in time order: (sim s, fault, action), action
    one of kill, stop, cont, starve, unstarve. The plant holds before each of these ticks."""
    acts = []
    for f in faults:
        if f.kind == "kill":
            acts.append((f.at, f, "kill"))
        elif f.kind == "freeze":
            acts += [(f.at, f, "stop"), (f.end, f, "cont")]
        elif f.kind == "starve":
            acts += [(f.at, f, "starve"), (f.end, f, "unstarve")]
    return sorted(acts, key=lambda a: a[0])


def isolated_nodes(faults: list[Fault], on_death: dict[str, str]) -> list[str]:
    """Nodes that need a process of their own: a process fault's target, or one that may die
    without ending the run."""
    names = {f.node for f in faults if f.kind in PROCESS_KINDS}
    names |= {n for n, policy in on_death.items() if policy != "end"}
    return sorted(names)
