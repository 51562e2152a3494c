"""The recorder's writer process: serialized messages in over a pipe, a crash-safe bag out.

The recorder node (in whatever process) takes raw CDR and sends it here in batches, so that bag
writing runs on another core and never holds the flight's interpreter lock. Frames on stdin are
a 4-byte little-endian length and a pickle: first ``{"topics": [(name, msgtype, qos), ...]}``,
then lists of ``(topic, t_ns, data)``, optionally ``{"custom_data": {...}}``; end of input (the
recorder closed the pipe, or died) closes the bag: every message sent is in it, in one indexed
file in place of the segments (``SegmentedBagWriter.finish``).

The process answers on stdout, one line each: ``ok`` once the bag exists (its first
metadata.yaml written), and ``error: <reason>`` when the storage fails (a full disk, a
read-only directory, a file-size limit), after which it exits 1; the segments closed before the
fault stay in the bag, readable. So a recorder refuses an unwritable bag at start and reports a
fault later in one line (``BagSink.failed``), never with the writer's traceback.

SIGINT or SIGTERM to the writer (or its parent's death, which sends SIGTERM: see
``flight_bringup.lifetime``) ends the bag after STOP_GRACE_S more seconds of what the recorder
sends, or at end of input if that comes first (a Ctrl-C to a terminal's process group reaches
the recorder too, which then closes the pipe after its last batch: nothing is cut short); a
stop before end of input is told as ``error: ... stopped by SIGTERM`` and exit 1. A writer
killed outright (SIGKILL) leaves its open segment to ``BagSink.close``, which makes its whole
chunks readable (``bag_writer.repair_open_segments``).

    python -m flight_bringup.bag_sink BAG_PATH STORAGE SEGMENT_SECONDS
"""
from __future__ import annotations

import fcntl
import os
import pickle
import signal
import select
import subprocess
import sys
from pathlib import Path

from . import pipe_frames
from .lifetime import die_with_parent, end_child, run_fds

_F_SETPIPE_SZ = 1031        # Linux: a 1 MiB pipe holds ~0.5 s of a flight's messages
_PIPE_SIZE = 1 << 20
START_TIMEOUT_S = 30.0      # the writer process's start (an interpreter and rosbags: ~0.5 s)
#: s a signalled writer goes on writing what comes before it closes the bag (see the module doc)
STOP_GRACE_S = 1.0


class BagSinkError(OSError):
    """The recorder cannot write its bag; the message is the one line to show."""


class BagSink:
    """The recorder's end: ``send(batch)`` hands a list of (topic, t_ns, cdr) to the writer process."""

    def __init__(self, path: str | Path, storage: str, segment_seconds: float, topics: list[tuple]):
        """Start the writer process and wait until it has made the bag.

        Raises BagSinkError (one line: "recorder: cannot write bag PATH: REASON") when the bag
        cannot be made (a read-only or full directory), FileExistsError when it exists."""
        path = Path(path)
        if path.exists():
            raise FileExistsError(f"bag {path} exists already; not overwriting")
        self.path = path
        # the writer dies with its recorder's process (SIGTERM: it closes the bag), and holds the
        # run's descriptors (its domain lock) as every process of the run does
        self.proc = subprocess.Popen([sys.executable, "-m", "flight_bringup.bag_sink", str(path), storage,
                                      str(segment_seconds)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=None, pass_fds=run_fds(), preexec_fn=die_with_parent(signal.SIGTERM))
        try:
            fcntl.fcntl(self.proc.stdin.fileno(), _F_SETPIPE_SZ, _PIPE_SIZE)
        except OSError:
            pass  # the default 64 KiB pipe works too, with less slack
        self.sent = 0
        #: the one line saying why the bag cannot be written any more; None while it is healthy
        self.failed: str | None = None
        self._frame({"topics": topics})
        # wait for the bag to exist: an unwritable directory is refused now, before the flight
        answer = self._answer(START_TIMEOUT_S)
        if answer != "ok":
            self.proc.stdin.close()
            self.proc.wait(5)
            raise BagSinkError(self.failed or f"recorder: cannot write bag {path}: writer process said {answer!r}")

    def _answer(self, timeout: float | None) -> str:
        """The writer's next line ('' when it ended without one); sets ``failed`` on an error line."""
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        line = self.proc.stdout.readline().decode(errors="replace").strip() if ready else ""
        if line.startswith("error: "):
            self.failed = f"recorder: {line[len('error: '):]}"
        elif not line and not self.failed:
            rc = self.proc.poll()
            if rc is None:
                why = f"the writer process did not answer in {timeout} s"
            elif rc < 0:
                why = f"the writer process was killed by {_signame(-rc)}"
            else:
                why = f"the writer process ended (exit code {rc})"
            self.failed = f"recorder: cannot write bag {self.path}: {why}"
        return line

    def _frame(self, obj) -> None:
        if self.failed:
            return
        data = pipe_frames.encode(obj)
        try:
            self.proc.stdin.write(data)
            self.proc.stdin.flush()
        except OSError:
            # the writer ended: its stdout says why (a storage fault), or it died without a word
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                pass
            self._answer(0.0)

    def send(self, batch: list[tuple[str, int, bytes]]) -> None:
        """Hand a batch to the writer; after a fault (``failed`` set) batches are dropped."""
        if batch:
            self._frame(batch)
            self.sent += len(batch)

    def close(self, custom_data: dict[str, str] | None = None, timeout: float = 60.0) -> int:
        """Send the last frames, close the pipe, wait for the bag to be closed; -> exit code."""
        if custom_data:
            self._frame({"custom_data": custom_data})
        rc = end_child(self.proc, timeout)
        if rc != 0 and not self.failed:
            self._answer(0.0)   # a fault while closing the last segment is told on stdout, like any other
        self.proc.stdout.close()
        if rc != 0:
            self.repair()
        return rc

    def repair(self) -> None:
        """After the writer died: its open segment's whole chunks become a closed segment."""
        from flight_analysis.bag_writer import BagWriteError, repair_open_segments

        try:
            if repair_open_segments(self.path) and self.failed and "killed" in self.failed:
                self.failed += "; the bag keeps what reached its file"
        except (BagWriteError, ValueError) as exc:
            self.failed = f"{self.failed}; {exc}" if self.failed else f"recorder: {exc}"


def _signame(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class _Stopped(Exception):
    """The writer's stop grace (after SIGINT/SIGTERM) is over."""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    # the recorder ends this process by closing the pipe, after its last message: a SIGINT (a
    # Ctrl-C reaching the whole process group) or SIGTERM (also our parent's death) ends the bag
    # only after STOP_GRACE_S, or at that end of input if it comes first
    stop = {"signal": None, "due": False, "reading": False}

    def on_stop(signum, _frame) -> None:
        if stop["signal"] is None:
            stop["signal"] = _signame(signum)
            signal.setitimer(signal.ITIMER_REAL, STOP_GRACE_S)

    def on_grace_over(_signum, _frame) -> None:
        stop["due"] = True
        if stop["reading"]:   # waiting for input: stop now (between frames the loop checks)
            raise _Stopped

    signal.signal(signal.SIGINT, on_stop)
    signal.signal(signal.SIGTERM, on_stop)
    signal.signal(signal.SIGALRM, on_grace_over)
    # a file-size limit (RLIMIT_FSIZE) must end the bag like a full disk (EFBIG), not kill us
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    from flight_analysis.bag_writer import BagWriteError, SegmentedBagWriter, kept_segments

    path, storage, segment_seconds = argv[0], argv[1], float(argv[2])
    stdin = os.fdopen(sys.stdin.fileno(), "rb", buffering=1 << 16)
    bag = None
    try:
        try:
            while True:
                if stop["due"]:
                    raise _Stopped
                stop["reading"] = True
                try:
                    body = pipe_frames.read_body(stdin)
                finally:
                    stop["reading"] = False
                if body is None:   # the recorder closed its pipe: the bag is done, one file
                    if bag is not None:
                        bag.finish()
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
                    bag.write_metadata()   # the topics listed from the start: a bag of a killed writer reads
                    pipe_frames.say("ok")
                elif "custom_data" in frame:
                    bag.custom_data.update(frame["custom_data"])
        except _Stopped:
            if bag is not None:
                bag.close()
                pipe_frames.say(f"error: cannot write bag {path}: the writer process was stopped by {stop['signal']} "
                     f"({kept_segments(bag.published)})")
            return 1
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            if bag is not None:
                bag.close()   # whatever ended the loop; a no-op once a storage fault ended the bag
    except BagWriteError as exc:
        # one line for the recorder to show; the bag keeps every segment closed before the fault
        pipe_frames.say(f"error: {exc}")
        return 1
    except OSError as exc:   # not the bag's storage (e.g. our stdin): still one line, no traceback
        pipe_frames.say(f"error: cannot write bag {path}: {exc.strerror or exc}")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
