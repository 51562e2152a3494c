"""A run's processes live and die with it: parent-death signals and the descriptors every process
of a run holds.

``die_with_parent(sig)`` is a ``Popen`` ``preexec_fn``: the child gets ``sig`` when the process
that started it ends, even by SIGKILL (Linux ``prctl(PR_SET_PDEATHSIG)``), so no node flies on
orphaned. The kernel sends it when the *thread* that forked the child ends, so start children
from a thread that lives as long as they should (here: the main thread). A parent that died
before the child set the signal up is caught too: the child then exits at once.

``RUN_FDS_ENV`` names the descriptors that every process of a run inherits (the launcher's domain
lock, its lifeline pipe): a process that starts children of its own (the recorder's bag writer)
passes them on with ``pass_fds=run_fds()``, so that the run's domain stays taken, and the
launcher waits, until the last of them has ended.
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from typing import Callable

#: comma-separated descriptor numbers every process of the run holds (set by the launcher)
RUN_FDS_ENV = "FLIGHT_RUN_FDS"
_PR_SET_PDEATHSIG = 1

try:
    _prctl = ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith("linux") else None
except (OSError, AttributeError):
    _prctl = None


def die_with_parent(sig: int = signal.SIGTERM) -> Callable[[], None] | None:
    """A preexec_fn that makes the child get ``sig`` when its parent (the caller) ends; None
    where the platform has no such thing. Everything it calls is looked up here, before the
    fork: the child runs only a system call and two pid reads (no import, no dlopen)."""
    if _prctl is None:
        return None
    parent, prctl, getppid, exit_ = os.getpid(), _prctl, os.getppid, os._exit

    def preexec() -> None:
        prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
        if getppid() != parent:   # the parent died before the signal was set up: nobody will send it
            exit_(1)
    return preexec


def pool_worker_dies_with(parent: int) -> None:
    """A process pool's ``initializer`` (``initargs=(os.getpid(),)``): the worker gets SIGTERM when
    the pool's owner ``parent`` ends, even by SIGKILL, instead of computing on as an orphan (a
    sweep's worker outlives a killed sweep by its whole batch otherwise); it exits at once when
    the owner is already gone."""
    if _prctl is not None:
        _prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != parent:
        os._exit(1)


def run_fds() -> tuple[int, ...]:
    """The run's descriptors this process inherited (RUN_FDS_ENV), those still open, for pass_fds."""
    out = []
    for part in os.environ.get(RUN_FDS_ENV, "").split(","):
        try:
            fd = int(part)
            os.fstat(fd)
        except (ValueError, OSError):
            continue
        out.append(fd)
    return tuple(out)


def end_child(proc: subprocess.Popen, timeout: float) -> int:
    """End a child that reads our stdin pipe (the bag writer, the live view): close the pipe (its
    end of input), wait ``timeout`` s for it to exit, else kill it. -> its exit code."""
    try:
        proc.stdin.close()
    except OSError:
        pass
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()
