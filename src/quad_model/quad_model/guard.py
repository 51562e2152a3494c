"""Who may fly the vehicle: rotor_cmd and flight/events signed with the run's key.

Our Fast DDS has no security plugins (no SROS2), so anyone on a run's domain could publish on any
topic. The launcher draws one random key per run and gives it to each process it starts on a pipe
the process inherits (``run_key``: read once at start, then closed; never a ROS parameter, an
argument, a file or an environment value). The controller puts a keyed BLAKE2b tag of each
command's stamp, rotor speeds and joint names into its ``header.frame_id`` (``sig:<16 hex>``), and
the plant obeys only commands whose tag checks out, for the tick in flight: a replayed genuine
command carries an old stamp and is refused for that. Every event carries its sender, session and
sequence number under a tag of its whole text (``sign_event``), and a subscriber acts only on
those its ``EventGate`` takes. docs/security.md gives the threat model. Pure: no rclpy.
"""
from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
import struct

PREFIX = "sig:"
#: the environment variable holding the number of the inherited descriptor the run's key comes on
KEY_FD_ENV = "FLIGHT_KEY_FD"
_run_key: bytes | None = None


def key_pipe(key: str) -> int:
    """A pipe's read end holding ``key`` (hex), for one child process to inherit (pass_fds); the
    caller closes its copy once the child has started."""
    r, w = os.pipe()
    os.write(w, key.encode())   # 32 bytes: far below a pipe's buffer, so this never blocks
    os.close(w)
    return r


def run_key() -> bytes:
    """This process's run key, read once from the descriptor KEY_FD_ENV names (which is then
    closed: nothing is left to read in /proc/<pid>/fd); b"" for a process started without one."""
    global _run_key
    if _run_key is None:
        fd = os.environ.pop(KEY_FD_ENV, "")   # popped: a child of this process has no such descriptor
        key = b""
        if fd.isdigit():
            chunks = []
            try:
                while chunk := os.read(int(fd), 64):
                    chunks.append(chunk)
                os.close(int(fd))
                key = bytes.fromhex(b"".join(chunks).decode().strip())
            except (OSError, ValueError) as exc:
                raise ValueError(f"the run key's descriptor {fd} ({KEY_FD_ENV}) cannot be read: {exc}") from None
        _run_key = key
    return _run_key


def new_key() -> str:
    """A fresh run key (hex)."""
    return secrets.token_hex(16)


def tag(key: bytes, ns: int, velocity, names) -> str:
    """The frame_id of a signed command: stamp ns, its 4 velocities [rad/s] and the joint names
    they belong to (so a genuine command with its names permuted is no longer genuine) under ``key``."""
    payload = struct.pack("<q4d", ns, *velocity) + "\0".join(names).encode()
    return PREFIX + hashlib.blake2b(payload, key=key, digest_size=8).hexdigest()


def verify(key: bytes, ns: int, velocity, frame_id: str, names) -> bool:
    """True when ``frame_id`` is the tag of (ns, velocity, names) under ``key``."""
    if len(velocity) != 4 or len(names) != 4 or not frame_id.startswith(PREFIX):
        return False
    return hmac.compare_digest(tag(key, ns, velocity, names), frame_id)


# -- flight/events: the same key, so that no outsider can end a flight or fake a node's death
_EVENTS = b"flight/events\0"
_SIG_ENTRY = ', "sig": "'
#: why an event was refused, in the order the checks run
EVENT_REFUSALS = ("unsigned", "bad tag", "malformed", "replay")


def _event_tag(key: bytes, body: str) -> str:
    return hashlib.blake2b(_EVENTS + body.encode(), key=key, digest_size=16).hexdigest()


def sign_event(key: bytes, body: str) -> str:
    """An event's JSON text (an object holding ``src``, ``session`` and ``seq``) -> the same text
    with a last entry ``"sig"``: the keyed BLAKE2b of the topic and the whole text before it (the
    text as it is: no re-serialization on either side). Without a key, the text unsigned."""
    if not key:
        return body
    return body[:-1] + _SIG_ENTRY + _event_tag(key, body) + '"}'


class EventGate:
    """One subscriber's check of flight/events: an event counts only when its tag is the run's and
    its (src, session, seq) comes after the last one taken from that sender (no replays, no
    reordering); ``refused`` counts the others by reason. Without a key every event counts."""

    def __init__(self, key: bytes):
        self.key = key
        self.refused: dict[str, int] = {}
        self._last: dict[tuple, int] = {}

    def check(self, data: str) -> str | None:
        """None when the event counts, else the reason it does not (one of EVENT_REFUSALS)."""
        if not self.key:
            return None
        i = data.rfind(_SIG_ENTRY)
        if i < 0 or not data.endswith('"}'):
            return self._refuse("unsigned")
        body = data[:i] + "}"
        if not hmac.compare_digest(_event_tag(self.key, body), data[i + len(_SIG_ENTRY):-2]):
            return self._refuse("bad tag")
        try:
            ev = json.loads(body)
            sender, seq = (str(ev["src"]), str(ev["session"])), ev["seq"]
        except (ValueError, KeyError, TypeError):
            return self._refuse("malformed")
        if not isinstance(seq, int) or seq <= self._last.get(sender, -1):
            return self._refuse("replay")
        self._last[sender] = seq
        return None

    def _refuse(self, why: str) -> str:
        self.refused[why] = self.refused.get(why, 0) + 1
        return why


# -- every stream: a trailer after the CDR payload (rclpy and DDS readers ignore trailing bytes;
# the recorder strips it, so that the bag holds the plain message every tool reads)
#: why a stream message was refused, in the order the checks run
STREAM_REFUSALS = ("unsigned", "bad tag", "unknown sender", "replay", "off-tick")
_MAGIC = b"SG1"
_TAG = 16
_FIXED = 4 + 8 + 4 + 1 + len(_MAGIC) + _TAG   # session, seq, payload length, role length, magic, tag
_SEQ_LEN = struct.Struct("<QI")


def _pad4(n: int) -> int:
    return -n % 4


def _stream_hasher(key: bytes, topic: str):
    """A keyed BLAKE2b primed with the topic (each message's hasher is a copy: the key schedule
    and the topic are hashed once per publisher, not per message)."""
    h = hashlib.blake2b(key=key, digest_size=_TAG)
    h.update(b"stream\0" + topic.encode() + b"\0")
    return h


class StreamSigner:
    """One publisher's signing of its CDR payloads. The trailer, after the payload padded to 4 bytes:
    role (NUL-padded to 4), session (4 random bytes), seq (u64), the payload's length (u32), the
    role's length (u8), magic ``SG1`` and the tag: a keyed BLAKE2b (16 bytes) of the topic and of
    everything before it (stamp, names, every field). Every part is a multiple of 4 bytes long, as
    DDS pads payloads to 4 (a trailer read from the end must not move). ``role``: the publishing
    node's name; ``seq``: this publisher's message count (from 1), so that a subscriber refuses
    replays and reorderings."""

    def __init__(self, key: bytes, topic: str, role: str):
        if not key:
            raise ValueError("a stream signer needs the run's key")
        role_b = role.encode()
        if not 0 < len(role_b) < 256:
            raise ValueError(f"a sender's role must be 1..255 bytes, got {role!r}")
        self._h = _stream_hasher(key, topic)
        self._role = role_b + b"\0" * _pad4(len(role_b)) + secrets.token_bytes(4)
        self._tail = bytes((len(role_b),)) + _MAGIC
        self.seq = 0

    def sign(self, payload: bytes) -> bytes:
        """CDR bytes -> the same bytes with this publisher's signed trailer."""
        self.seq += 1
        n = len(payload)
        signed = b"".join((payload, b"\0" * _pad4(n), self._role, _SEQ_LEN.pack(self.seq, n), self._tail))
        h = self._h.copy()
        h.update(signed)
        return signed + h.digest()


class StreamGate:
    """One subscription's check of a signed stream: a message counts only when its tag is the run's
    for this topic, its role is one of ``senders`` (empty: any signed role) and its sequence number
    comes after the last one taken from that sender (role and session). ``check`` -> the payload
    without the trailer, or None; ``refused`` counts the others by reason (STREAM_REFUSALS)."""

    def __init__(self, key: bytes, topic: str, senders=()):
        self._h = _stream_hasher(key, topic)
        self.topic = topic
        self.senders = frozenset(s.encode() for s in senders)
        self.refused: dict[str, int] = {}
        self.last_reason: str | None = None
        self._last: dict[bytes, int] = {}

    def check(self, data: bytes) -> bytes | None:
        n = len(data)
        end = n - _TAG
        if n < _FIXED + 8 or data[end - len(_MAGIC):end] != _MAGIC:
            return self._refuse("unsigned")
        rl = data[end - len(_MAGIC) - 1]
        fixed = end - (_FIXED - _TAG)        # where session, seq and the lengths begin
        start = fixed - rl - _pad4(rl)        # where the trailer (the role first) begins
        seq, plen = _SEQ_LEN.unpack_from(data, fixed + 4)
        if rl == 0 or start < 4 or not 4 <= plen <= start:
            return self._refuse("unsigned")
        h = self._h.copy()
        h.update(memoryview(data)[:end])   # a view: no copy of the payload
        if not hmac.compare_digest(h.digest(), data[end:]):
            return self._refuse("bad tag")
        role = data[start:start + rl]
        if self.senders and role not in self.senders:
            return self._refuse("unknown sender")
        sender = data[start:fixed + 4]   # role and session
        if seq <= self._last.get(sender, 0):
            return self._refuse("replay")
        self._last[sender] = seq
        return data[:plen]

    def _refuse(self, why: str) -> None:
        self.refused[why] = self.refused.get(why, 0) + 1
        self.last_reason = why
        return None
