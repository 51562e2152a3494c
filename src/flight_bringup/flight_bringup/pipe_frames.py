"""The frames a recorder sends its child processes (the bag writer, the live view) on their stdin:
a 4-byte little-endian length, then a pickle of that many bytes."""
from __future__ import annotations

import pickle
import struct

_LEN = struct.Struct("<I")


def encode(obj) -> bytes:
    """One frame of ``obj``."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    return _LEN.pack(len(data)) + data


def read_body(f) -> bytes | None:
    """The next frame's pickled body from binary stream f; None at end of input (a frame cut short too)."""
    head = _read_exact(f, _LEN.size)
    return None if head is None else _read_exact(f, _LEN.unpack(head)[0])


def _read_exact(f, n: int) -> bytes | None:
    buf = b""
    while len(buf) < n:
        chunk = f.read(n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return buf
