"""The recorder's live view: the flight's messages streamed, as it flies, to Foxglove.

A second, optional sink beside ``bag_sink`` (the recorder starts it when its ``live_port`` > 0):
the recorder sends it the batches it sends the bag writer, and this process serves them on a
Foxglove WebSocket server (the foxglove-sdk) at ws://127.0.0.1:PORT, one channel per recorded
topic, message encoding ``cdr`` (the bytes as recorded) and schema encoding ``ros2msg`` (the
type's ROS 2 definition with its dependencies, as rosbag2's MCAP storage writes it), each
message at its log time in the bag. Open it in Foxglove with *Open connection*.

It is best-effort and off the tick's path: the recorder never waits for it. Its pipe is
non-blocking; when it is full (this process lags, or a viewer holds it up) the recorder drops
the live batch, never the bag's, and counts it (``LiveSink.dropped``); this process runs at a
lower priority (nice ``NICE``) so that it yields the cores to the flight. A viewer that reads
too slowly loses the oldest messages in the server (its per-client backlog), not the flight.

Latched topics (those the recorder takes with the latched QoS, ``flight_ros.qos.LATCHED_QOS``:
flight/events, and whatever else the graph latches) are latched here too: their last messages
(the QoS depth) are kept and sent again to each viewer that subscribes later, and the latched
messages of a dropped batch are not dropped but go with the next batch that goes through.

Frames on stdin, as bag_sink's: a 4-byte little-endian length and a pickle, first
``{"topics": [(name, msgtype, [qos]), ...], "latched": [name, ...]}`` (the bag's topics), then
lists of ``(topic, t_ns, cdr)``. The process answers one line on stdout: ``ok`` once the server
listens with every channel advertised, or ``error: <reason>`` (the port taken: ``error: live
view port PORT is in use``) and exits 1. It ends at end of input (the recorder closed the pipe,
or died), on SIGINT/SIGTERM, and with its parent (``flight_bringup.lifetime``).

    python -m flight_bringup.live_sink PORT
"""
from __future__ import annotations

import errno
import fcntl
import os
import pickle
import select
import signal
import socket
import subprocess
import sys
import time
from collections import deque

from . import pipe_frames
from .lifetime import die_with_parent, end_child, run_fds

HOST = "127.0.0.1"
DEFAULT_PORT = 8765
_F_SETPIPE_SZ = 1031
_PIPE_SIZE = 1 << 20        # ~0.5 s of a flight's messages
START_TIMEOUT_S = 30.0
CLOSE_TIMEOUT_S = 5.0
#: the live process's niceness: it yields the cores to the flight's processes
NICE = 10
SERVER_NAME = "gcnet-flight"
#: latched messages a dropped batch hands on to the next one, at most
CARRY_MAX = 1000


class LiveSinkError(OSError):
    """The live view cannot start; the message is the one line to show."""


def in_use_line(port: int) -> str:
    return f"live view port {port} is in use"


def url(port: int) -> str:
    return f"ws://{HOST}:{port}"


def banner(port: int) -> str:
    """The one line that says where the live view is."""
    return f"live view: {url(port)} (open it in Foxglove: Open connection)"


def port_in_use(port: int) -> bool:
    """True when a server could not listen on HOST:port now (another one listens there). The
    probe binds as the live server does (SO_REUSEADDR), so a port left in TIME_WAIT counts free."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((HOST, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return True
            raise
    return False


class LiveSink:
    """The recorder's end: ``send(batch)`` offers a list of (topic, t_ns, cdr) to the live process,
    never waiting: a batch that does not fit is dropped and counted."""

    def __init__(self, port: int, topics: list[tuple[str, str, list]], latched=()):
        """Start the live process and wait until its server listens; ``topics``: the bag's
        (name, msgtype, [rosbags Qos]); ``latched``: the names of those that are latched. Raises
        LiveSinkError (one line: "recorder: live view port PORT is in use") when it cannot."""
        self.port = port
        self._latched = set(latched)
        self._carry: list[tuple[str, int, bytes]] = []   # latched messages of dropped batches
        self.batches = 0            # batches handed over whole
        self.messages = 0
        self.dropped = 0            # batches dropped (the pipe full, or the live process gone)
        self.dropped_messages = 0
        #: why the live view ended before the flight (one line); None while it runs
        self.failed: str | None = None
        self._pending = memoryview(b"")   # the rest of a frame the pipe took only in part
        self._pending_n = 0                # the messages of that frame
        self.proc = subprocess.Popen([sys.executable, "-m", "flight_bringup.live_sink", str(port)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=None, bufsize=0,
                                     pass_fds=run_fds(), preexec_fn=die_with_parent(signal.SIGTERM))
        self._fd = self.proc.stdin.fileno()
        try:
            fcntl.fcntl(self._fd, _F_SETPIPE_SZ, _PIPE_SIZE)
        except OSError:
            pass
        try:
            # blocking: the process reads it first
            self.proc.stdin.write(pipe_frames.encode({"topics": list(topics), "latched": sorted(self._latched)}))
        except OSError:
            pass   # it ended: its answer says why
        answer = self._answer(START_TIMEOUT_S)
        if answer != "ok":
            self._end(1.0)
            why = answer.removeprefix("error: ") if answer else "the live view process did not start"
            raise LiveSinkError(f"recorder: {why}")
        os.set_blocking(self._fd, False)

    def _answer(self, timeout: float) -> str:
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        return self.proc.stdout.readline().decode(errors="replace").strip() if ready else ""

    def send(self, batch: list[tuple[str, int, bytes]]) -> None:
        """Offer a batch; returns at once. Dropped (counted) while a frame before it is not
        through yet, or once the live process is gone."""
        if not batch:
            return
        if self._pending:
            self._push()
        if self._pending or self.failed:
            self.dropped += 1
            self.dropped_messages += len(batch)
            if self._latched and len(self._carry) < CARRY_MAX:
                self._carry.extend(m for m in batch if m[0] in self._latched)
            return
        if self._carry:
            batch, self._carry = self._carry + batch, []
        self._pending, self._pending_n = memoryview(pipe_frames.encode(batch)), len(batch)
        self.batches += 1
        self.messages += len(batch)
        self._push()

    def _push(self) -> None:
        try:
            n = os.write(self._fd, self._pending)
        except BlockingIOError:
            return
        except OSError as exc:   # the live process ended (a broken pipe): the flight goes on without it
            self._lose_pending()
            rc = self.proc.poll()
            self.failed = (f"the live view process ended (exit code {rc})" if rc is not None
                           else f"cannot send to the live view process: {exc.strerror or exc}")
            return
        self._pending = self._pending[n:]

    def close(self, timeout: float = CLOSE_TIMEOUT_S) -> int:
        """Hand over what is pending (for up to 1 s), close the pipe, wait for the process; -> exit code."""
        deadline = time.monotonic() + 1.0
        while self._pending and not self.failed and time.monotonic() < deadline:
            select.select([], [self._fd], [], 0.05)
            self._push()
        if self._pending:   # cut short: that batch never reached the viewer
            self._lose_pending()
        return self._end(timeout)

    def _lose_pending(self) -> None:
        """The frame being written will not get through: its batch counts as dropped."""
        self._pending = memoryview(b"")
        self.batches -= 1
        self.messages -= self._pending_n
        self.dropped += 1
        self.dropped_messages += self._pending_n

    def _end(self, timeout: float) -> int:
        rc = end_child(self.proc, timeout)
        self.proc.stdout.close()
        return rc

    def summary(self) -> str:
        """The live view's words for the recorder's last log line."""
        words = f"live view {url(self.port)}: {self.batches} batches streamed, {self.dropped} dropped"
        if self.dropped:
            words += f" ({self.dropped_messages} messages)"
        return words + (f"; {self.failed}" if self.failed else "")


class _Stopped(Exception):
    """SIGINT or SIGTERM: the live view ends now."""


def schemas(msgtypes) -> dict[str, bytes]:
    """msgtype -> its ROS 2 message definition with its dependencies' (rosbag2 MCAP's schema data)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    return {t: store.generate_msgdef(t, ros_version=2)[0].encode() for t in set(msgtypes)}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or not argv[0].isdigit():
        print(__doc__, file=sys.stderr)
        return 2
    port = int(argv[0])

    def on_stop(_signum, _frame) -> None:
        raise _Stopped

    signal.signal(signal.SIGINT, on_stop)
    signal.signal(signal.SIGTERM, on_stop)
    try:
        os.nice(NICE)   # before the server's threads start: they inherit it
    except OSError:
        pass
    stdin = os.fdopen(sys.stdin.fileno(), "rb", buffering=1 << 16)
    server = None
    try:
        body = pipe_frames.read_body(stdin)
        if body is None:
            return 0
        start = pickle.loads(body)
        topics, latched = start["topics"], set(start.get("latched", ()))
        import foxglove

        foxglove.set_log_level("WARN")
        from foxglove.websocket import ServerListener

        subscribed: deque[str] = deque()   # topics a viewer subscribed to (the server's threads append)

        class Listener(ServerListener):
            def on_subscribe(self, client, channel) -> None:
                subscribed.append(channel.topic)

        # every channel before the server: a viewer that connects gets them all in its first advertise
        defs = schemas(t for _, t, _ in topics)
        channels = {name: foxglove.Channel(name, schema=foxglove.Schema(name=t, encoding="ros2msg", data=defs[t]),
                                           message_encoding="cdr") for name, t, _ in topics}
        try:
            server = foxglove.start_server(name=SERVER_NAME, host=HOST, port=port, server_listener=Listener())
        except RuntimeError as exc:
            pipe_frames.say(f"error: {in_use_line(port)}" if "in use" in str(exc)
                 else f"error: live view cannot serve on {url(port)}: {str(exc).removeprefix('FoxgloveError: ')}")
            return 1
        # latched topics: their last messages (the QoS depth), for viewers that subscribe later
        kept = {name: deque(maxlen=max(1, max((q.depth for q in qos), default=1)))
                for name, _, qos in topics if name in latched}
        pipe_frames.say("ok")
        while True:
            body = pipe_frames.read_body(stdin)
            if body is None:
                return 0   # the recorder closed the pipe (or died)
            while subscribed:   # a viewer came since the last batch: it gets what is latched
                topic = subscribed.popleft()
                for t_ns, data in kept.get(topic, ()):
                    channels[topic].log(data, log_time=t_ns)
            for topic, t_ns, data in pickle.loads(body):
                ch = channels.get(topic)
                if ch is None:
                    continue
                if topic in kept:
                    kept[topic].append((t_ns, data))
                if ch.has_sinks():
                    ch.log(data, log_time=t_ns)
    except _Stopped:
        return 0
    except OSError as exc:   # our stdin: one line, no traceback
        print(f"live view: {exc.strerror or exc}", file=sys.stderr)
        return 1
    finally:
        if server is not None:
            server.stop()


if __name__ == "__main__":
    raise SystemExit(main())
