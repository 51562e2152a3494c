"""The pipes between a recorder and its child processes (the bag writer, the live view): frames on
the child's stdin (a 4-byte little-endian length, then a pickle of that many bytes), answer lines
on its stdout."""
from __future__ import annotations

import pickle
import struct
import sys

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


def say(line: str) -> None:
    """One answer line to the recorder (a child's stdout is its pipe; a closed one is no reason for a
    traceback)."""
    try:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()
    except OSError:
        pass
