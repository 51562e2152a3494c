"""The recorder's writer process: serialized messages in over a pipe, a crash-safe bag out.

The recorder node (in whatever process) takes raw CDR and sends it here in batches, so that bag
writing runs on another core and never holds the flight's interpreter lock. Frames on stdin are
a 4-byte little-endian length and a pickle: first ``{"topics": [(name, msgtype, qos), ...]}``,
then lists of ``(topic, t_ns, data)``, optionally ``{"custom_data": {...}}``; end of input (the
recorder closed the pipe, or died) closes the bag: every message sent is in it.

    python -m flight_bringup.bag_sink BAG_PATH STORAGE SEGMENT_SECONDS
"""
from __future__ import annotations

import fcntl
import os
import pickle
import signal
import struct
import subprocess
import sys
from pathlib import Path

_LEN = struct.Struct("<I")
_F_SETPIPE_SZ = 1031        # Linux: a 1 MiB pipe holds ~0.5 s of a flight's messages
_PIPE_SIZE = 1 << 20


class BagSink:
    """The recorder's end: ``send(batch)`` hands a list of (topic, t_ns, cdr) to the writer process."""

    def __init__(self, path: str | Path, storage: str, segment_seconds: float, topics: list[tuple]):
        path = Path(path)
        if path.exists():
            raise FileExistsError(f"bag {path} exists already; not overwriting")
        self.path = path
        self.proc = subprocess.Popen([sys.executable, "-m", "flight_bringup.bag_sink", str(path), storage,
                                      str(segment_seconds)], stdin=subprocess.PIPE, stdout=None, stderr=None)
        try:
            fcntl.fcntl(self.proc.stdin.fileno(), _F_SETPIPE_SZ, _PIPE_SIZE)
        except OSError:
            pass  # the default 64 KiB pipe works too, with less slack
        self.sent = 0
        self.failed: str | None = None
        self._frame({"topics": topics})

    def _frame(self, obj) -> None:
        if self.failed:
            return
        data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
        try:
            self.proc.stdin.write(_LEN.pack(len(data)) + data)
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError) as exc:
            rc = self.proc.poll()
            self.failed = f"bag writer process for {self.path} ended (exit code {rc}): {exc}"

    def send(self, batch: list[tuple[str, int, bytes]]) -> None:
        if batch:
            self._frame(batch)
            self.sent += len(batch)

    def close(self, custom_data: dict[str, str] | None = None, timeout: float = 60.0) -> int:
        """Send the last frames, close the pipe, wait for the bag to be closed; -> exit code."""
        if custom_data:
            self._frame({"custom_data": custom_data})
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()


def _read_exact(f, n: int) -> bytes | None:
    buf = b""
    while len(buf) < n:
        chunk = f.read(n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return buf


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    # the recorder ends this process by closing the pipe, after its last message: a Ctrl-C
    # reaching the whole process group must not cut the bag short
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from .bag_writer import SegmentedBagWriter

    path, storage, segment_seconds = argv[0], argv[1], float(argv[2])
    stdin = os.fdopen(sys.stdin.fileno(), "rb", buffering=1 << 16)
    bag = None
    try:
        while True:
            head = _read_exact(stdin, _LEN.size)
            if head is None:
                break
            body = _read_exact(stdin, _LEN.unpack(head)[0])
            if body is None:
                break
            frame = pickle.loads(body)
            if isinstance(frame, list):
                write = bag.write
                for topic, t_ns, data in frame:
                    write(topic, t_ns, data)
            elif "topics" in frame:
                bag = SegmentedBagWriter(path, storage, segment_seconds)
                for name, msgtype, qos in frame["topics"]:
                    bag.add_topic(name, msgtype, qos)
            elif "custom_data" in frame:
                bag.custom_data.update(frame["custom_data"])
    except OSError as exc:
        print(f"bag writer: {path}: {exc.strerror or exc}; closed segments are kept", file=sys.stderr)
        return 1
    finally:
        if bag is not None:
            bag.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
