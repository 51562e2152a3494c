"""An outsider on a run's domain, for the tests that attack a flight: a process written from
scratch (plain rclpy, none of the project's helpers) that finds the run's domain the way an
attacker of the same user would, in /proc."""
from __future__ import annotations

import contextlib
import os
import subprocess
import sys

from flight_bringup.launcher import RunResult, run_scenario


def run_domain(pid: int) -> int:
    """The ROS domain a run's process flies on, read from its /proc environ."""
    env = open(f"/proc/{pid}/environ", "rb").read().split(b"\0")
    return int(next(e for e in env if e.startswith(b"ROS_DOMAIN_ID=")).split(b"=", 1)[1])


@contextlib.contextmanager
def outsider(code: str, ready: str):
    """Yields ``start(procs)``, an ``on_started`` for run_scenario: it starts ``code`` (Python) on
    the run's domain and waits until it prints ``ready``; the process is stopped on leaving: SIGTERM,
    then SIGKILL after 5 s (one left alive on a domain that a later run draws would attack that run
    too, and its forgeries would be counted there)."""
    started: list[subprocess.Popen] = []

    def start(procs: dict) -> None:
        env = {**os.environ, "ROS_DOMAIN_ID": str(run_domain(next(iter(procs.values())).pid)),
               "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        p = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
        started.append(p)
        assert p.stdout.readline().strip() == ready
    start.processes = started
    try:
        yield start
    finally:
        for p in started:
            p.terminate()
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def clean_and_attacked(s, tmp_path, code: str, ready: str) -> tuple[RunResult, RunResult, str]:
    """Fly scenario ``s`` once alone ("clean") and once with the outsider ``code`` on its domain
    ("attacked") -> both results and the line the outsider printed after ``ready`` ("" if none)."""
    clean = run_scenario(s, tmp_path, "clean", progress=False)
    with outsider(code, ready) as start:
        attacked = run_scenario(s, tmp_path, "attacked", progress=False, on_started=start)
    # read once it is stopped: what it printed stays in the pipe, and one that prints no more
    # gives "" instead of blocking
    return clean, attacked, start.processes[0].stdout.readline().strip()
