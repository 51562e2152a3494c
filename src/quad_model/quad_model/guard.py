"""Who may command the rotors: rotor_cmd messages signed with the run's key.

Our Fast DDS has no security plugins (no SROS2), so anyone on a run's domain could publish
rotor_cmd. The launcher gives the plant and the controller it started one random key per run
(the ``command_key`` parameter, hex); the controller puts a keyed BLAKE2b tag of the command's
stamp and rotor speeds into the message's ``header.frame_id`` (``sig:<16 hex>``), and the plant
obeys only commands whose tag checks out, for the tick in flight. A replayed genuine command
carries an old stamp and is refused for that. Pure: no rclpy.
"""
from __future__ import annotations

import hashlib
import hmac
import secrets
import struct

PREFIX = "sig:"


def new_key() -> str:
    """A fresh run key (hex)."""
    return secrets.token_hex(16)


def tag(key: bytes, ns: int, velocity) -> str:
    """The frame_id of a signed command: stamp ns and its 4 velocities [rad/s] under ``key``."""
    digest = hashlib.blake2b(struct.pack("<q4d", ns, *velocity), key=key, digest_size=8).hexdigest()
    return PREFIX + digest


def verify(key: bytes, ns: int, velocity, frame_id: str) -> bool:
    """True when ``frame_id`` is the tag of (ns, velocity) under ``key``."""
    if len(velocity) != 4 or not frame_id.startswith(PREFIX):
        return False
    return hmac.compare_digest(tag(key, ns, velocity), frame_id)
