"""Every way a flight can end early, flown for real: a signal (SIGINT, SIGTERM, SIGKILL) to
flight-run, to the container that holds every node, or to the recorder's bag writer; a node's
death (``on_death: end``); a file-size limit (``ulimit -f``).

Each must give a non-zero exit status, the summary saying ``interrupted: <reason>`` (flight-run's
output; the bag's own summary where flight-run itself was killed), an ``end`` event with its
reason in the bag, a bag that plain rosbags reads to its last tick, and no process of the run
alive 5 s later. A SIGKILLed flight-run's domain stays locked as long as any of its processes
lives. Also: run directories (one line for an output directory that cannot be made, no run
overwriting another's files), the domain locks shared with a second user, and
``flight-experiment`` interrupted mid-flight and resumed.

Each class is one xdist scope (``--dist loadscope``), so that the flights spread over the workers.
"""
from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from flight_analysis.bag_reader import read_flight
from flight_analysis.experiment_reports import _flights
from flight_analysis.summary import ended_by_rule, summarize_bag
from flight_bringup.launcher import DomainLease, lock_dir

BIN = Path(sys.executable).parent
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
PERIOD = 0.002
#: bytes of the open segment's file that say the flight is on (~0.25 s of sim time)
FLYING_BYTES = 300_000


def _start(tmp: Path, *args: str, pre: str = "") -> subprocess.Popen:
    """flight-run of a hover long enough to be cut short (60 sim s), under bash for ``pre`` (a ulimit)."""
    cmd = [str(BIN / "flight-run"), "hover_point", "--set", "duration=60.0", "--out", str(tmp), "--name", "run", *args]
    return subprocess.Popen(["bash", "-c", f'{pre}exec "$@"', "bash", *cmd], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_flying(bag: Path, p: subprocess.Popen, timeout: float = 90.0) -> None:
    """Until the bag holds a few ticks of the flight (its open segment has grown, or one closed)."""
    deadline = time.monotonic() + timeout
    while True:
        assert p.poll() is None, f"flight-run ended before the flight was on:\n{p.stderr.read()}"
        assert time.monotonic() < deadline, "the flight did not start"
        opened = [f.stat().st_size for f in bag.glob(".open_*/*.mcap")]
        if list(bag.glob("*.mcap")) or (opened and max(opened) > FLYING_BYTES):
            return
        time.sleep(0.02)


def _process(p: subprocess.Popen, what: str) -> psutil.Process:
    """flight-run's process, its container, or the container's bag writer."""
    if what == "launcher":
        return psutil.Process(p.pid)
    word = {"container": "flight_container", "writer": "flight_bringup.bag_sink"}[what]
    return next(c for c in psutil.Process(p.pid).children(recursive=True) if word in " ".join(c.cmdline()))


def _alive(tmp: Path) -> str:
    return subprocess.run(["pgrep", "-af", str(tmp)], capture_output=True, text=True).stdout


def _none_alive_within(tmp: Path, seconds: float = 5.0) -> None:
    deadline = time.monotonic() + seconds
    while (left := _alive(tmp)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert left == "", f"processes of the run alive {seconds} s after its end:\n{left}"


def _check_bag(bag: Path, reason: str) -> dict:
    """The bag reads with plain rosbags, whole, holds one end event whose reason contains
    ``reason``, and its ticks run without a gap from the first to the last; -> that event."""
    with Reader(bag) as r:
        ends, n = [], 0
        for conn, _, raw in r.messages():
            n += 1
            if conn.topic == "/flight/events":
                ev = json.loads(TYPESTORE.deserialize_cdr(raw, conn.msgtype).data)
                if ev.get("event") == "end":
                    ends.append(ev)
        assert n == r.message_count
    assert len(ends) == 1, ends
    end = ends[0]
    assert end["reason"].startswith("interrupted: ") and reason in end["reason"], end
    t = read_flight(bag, only={"truth"}).truth.t
    assert t[0] == 0.0 and np.allclose(np.diff(t), PERIOD, atol=1e-6), "the ticks have a gap"
    assert t[-1] > 0.1 and end["t"] >= t[-1] - 1e-9     # flown a while; the end comes after the last tick
    sm = summarize_bag(bag)
    assert not ended_by_rule(sm) and reason in sm["interrupted"]
    return end


def _finish(p: subprocess.Popen, tmp: Path, rc: int, said: str | None, in_bag: str) -> None:
    out, err = p.communicate(timeout=90)
    assert p.returncode == rc, f"rc {p.returncode}\n{out}\n{err}"
    assert "Traceback" not in err, err
    if said is not None:   # flight-run lived to say it
        assert f"end: interrupted: {said}" in out, out
        assert err.strip().splitlines()[-1].startswith("flight-run: "), err
        assert not ended_by_rule(json.loads((tmp / "run.run" / "summary.json").read_text()))
    _check_bag(tmp / "run", in_bag)
    _none_alive_within(tmp)


class TestLauncherSignals:
    @pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
    def test_a_signal_to_flight_run_stops_the_plant_first(self, tmp_path, sig):
        p = _start(tmp_path)
        _wait_flying(tmp_path / "run", p)
        p.send_signal(getattr(signal, sig))
        # the plant's own end event, for the launcher's SIGINT, made it into the bag
        _finish(p, tmp_path, 128 + getattr(signal, sig), f"{sig} to the launcher", "SIGINT to the plant's process")

    def test_a_sigkilled_flight_run_takes_its_processes_and_keeps_its_domain_until_they_end(self, tmp_path):
        p = _start(tmp_path)
        _wait_flying(tmp_path / "run", p)
        domain = _process(p, "container").environ()["ROS_DOMAIN_ID"]
        lock = lock_dir() / f"{domain}.lock"
        p.kill()
        p.wait()
        held_while_alive = 0
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            fd = os.open(lock, os.O_RDONLY)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                free = True
            except BlockingIOError:
                free = False
            finally:
                os.close(fd)
            left = _alive(tmp_path)   # after the try: a free lock means they had all ended before it
            if free:
                assert left == "", f"domain {domain} free while processes of its run live:\n{left}"
                break
            held_while_alive += bool(left)
            time.sleep(0.02)
        assert free, f"domain {domain} still locked 10 s after flight-run was killed"
        assert held_while_alive > 0    # the children's shutdown was seen with the domain held
        _none_alive_within(tmp_path)
        # the container got its parent's death signal and ended the flight itself, in the bag
        _check_bag(tmp_path / "run", "SIGTERM to the plant's process")

    def test_an_output_directory_that_cannot_be_made_is_one_line(self, tmp_path):
        (tmp_path / "file").write_text("")
        res = subprocess.run([str(BIN / "flight-run"), "hover_point", "--out", str(tmp_path / "file" / "out")],
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 2
        assert res.stderr.strip().splitlines() == [
            f"flight-run: cannot create output directory {tmp_path / 'file' / 'out'}: Not a directory"]

    def test_a_run_name_taken_is_refused_and_its_files_kept(self, tmp_path):
        (tmp_path / "run.run").mkdir()
        (tmp_path / "run.run" / "container.log").write_text("the first run's log\n")
        res = subprocess.run([str(BIN / "flight-run"), "hover_point", "--out", str(tmp_path), "--name", "run"],
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 2
        assert res.stderr.strip().splitlines()[-1] == (
            f"flight-run: run 'run' exists already in {tmp_path} ({tmp_path / 'run.run'}); choose another run "
            "name or delete it")
        assert (tmp_path / "run.run" / "container.log").read_text() == "the first run's log\n"
        assert sorted(os.listdir(tmp_path / "run.run")) == ["container.log"] and not (tmp_path / "run").exists()

    @pytest.mark.skipif(os.geteuid() != 0, reason="needs root to act as a second user")
    def test_a_second_user_gets_a_free_domain_from_the_shared_lock_directory(self):
        """Root's lock files: all unreadable (0600) but two; root holds one of those: the second
        user (nobody) gets the other, without a traceback; no lock file it cannot open is taken."""
        base = Path(tempfile.mkdtemp(dir="/tmp"))
        try:
            base.chmod(0o755)
            locks = base / "locks"
            held = DomainLease(locks)
            assert (locks.stat().st_mode & 0o7777) == 0o1777
            free = next(d for d in range(20, 221) if d != held.domain)
            for d in range(20, 221):
                f = locks / f"{d}.lock"
                f.touch()
                f.chmod(0o644 if d in (held.domain, free) else 0o600)
            # a forked child turned into nobody (it need not exec this venv's interpreter, which
            # another user may not be allowed to run)
            r, w = os.pipe()
            pid = os.fork()
            if pid == 0:
                try:
                    os.setgid(65534)
                    os.setuid(65534)
                    os.write(w, str(DomainLease(locks).domain).encode())
                    os._exit(0)
                except BaseException as exc:   # whatever it is, the test reads it
                    os.write(w, f"{type(exc).__name__}: {exc}".encode())
                    os._exit(1)
            os.close(w)
            _, status = os.waitpid(pid, 0)
            said = os.read(r, 1000).decode()
            os.close(r)
            assert os.waitstatus_to_exitcode(status) == 0, said
            assert int(said) == free
            held.release()
        finally:
            shutil.rmtree(base, ignore_errors=True)


class TestEarlyEnds:
    @pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGKILL"])
    def test_a_signal_to_the_container(self, tmp_path, sig):
        p = _start(tmp_path)
        _wait_flying(tmp_path / "run", p)
        _process(p, "container").send_signal(getattr(signal, sig))
        words = (f"{sig} to the plant's process" if sig != "SIGKILL"
                 else "process 'container' (the plant) was killed by SIGKILL")
        _finish(p, tmp_path, 3, words, words)

    @pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGKILL"])
    def test_a_signal_to_the_bag_writer(self, tmp_path, sig):
        p = _start(tmp_path)
        _wait_flying(tmp_path / "run", p)
        _process(p, "writer").send_signal(getattr(signal, sig))
        words = (f"the writer process was stopped by {sig}" if sig != "SIGKILL"
                 else "the writer process was killed by SIGKILL")
        _finish(p, tmp_path, 3, f"cannot write bag {tmp_path / 'run'}: {words}", words)

    def test_a_node_death_with_on_death_end(self, tmp_path):
        p = _start(tmp_path, "--set", "faults=[{kind: kill, node: ekf, at: 0.5}]")
        _finish(p, tmp_path, 3, "node 'ekf' died (exit code -9)", "SIGINT to the plant's process")

    def test_a_file_size_limit(self, tmp_path):
        """One growing segment file (segment_seconds 0) under a 3000 KiB limit: EFBIG at ~2.5 sim s."""
        p = _start(tmp_path, "--set", "record={segment_seconds: 0.0}", pre="ulimit -f 3000; ")
        words = f"cannot write bag {tmp_path / 'run'}: File too large"
        _finish(p, tmp_path, 3, words, words)


class TestExperimentResume:
    def test_an_interrupted_experiment_flies_the_damaged_flight_again(self, tmp_path):
        exps = tmp_path / "experiments.yaml"
        exps.write_text("experiments:\n  altitude:\n    description: two short hovers\n    flights:\n"
                        "      a: {scenario: hover_point, set: {duration: 1.0}}\n"
                        "      b: {scenario: hover_point, set: {duration: 3.0}}\n")
        bags = tmp_path / "bags"
        cmd = [str(BIN / "flight-experiment"), "run", "altitude", "--experiments", str(exps), "--out", str(bags),
               "--reports", str(tmp_path / "reports"), "--jobs", "1"]
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait_flying(bags / "altitude" / "b", p)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=90)
        assert p.returncode == 130 and "Traceback" not in err, err
        b_summary = json.loads((bags / "altitude" / "b.run" / "summary.json").read_text())
        assert b_summary["interrupted"] == "SIGINT to the launcher"
        assert list(_flights(bags, "altitude")) == ["a"]       # what a report would be made of
        a_written = (bags / "altitude" / "a" / "metadata.yaml").stat().st_mtime_ns

        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stdout + res.stderr
        lines = {ln.split()[0]: ln for ln in res.stdout.splitlines() if ln.strip().startswith("altitude/")}
        assert "(recorded earlier)" in lines["altitude/a"] and "finished" in lines["altitude/b"], res.stdout
        assert (bags / "altitude" / "a" / "metadata.yaml").stat().st_mtime_ns == a_written
        b_summary = json.loads((bags / "altitude" / "b.run" / "summary.json").read_text())
        assert ended_by_rule(b_summary) and b_summary["sim_time_s"] == 3.0
        assert list(_flights(bags, "altitude")) == ["a", "b"]
        _none_alive_within(tmp_path)
        # the same experiment flown without an interruption gives the same report, byte for byte
        fresh = [*cmd[:cmd.index("--out")], "--out", str(tmp_path / "fresh"), "--reports", str(tmp_path / "fresh_reports"),
                 "--jobs", "1"]
        res = subprocess.run(fresh, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stdout + res.stderr
        resumed = sorted(p.relative_to(tmp_path / "reports") for p in (tmp_path / "reports").rglob("*") if p.is_file())
        assert resumed == sorted(p.relative_to(tmp_path / "fresh_reports")
                                 for p in (tmp_path / "fresh_reports").rglob("*") if p.is_file())
        assert Path("altitude.md") in resumed
        for rel in resumed:
            a, b = (tmp_path / "reports" / rel).read_bytes(), (tmp_path / "fresh_reports" / rel).read_bytes()
            if rel.suffix == ".md":   # the pages name the bag folders they were made from
                a = a.replace(str(bags).encode(), b"BAGS")
                b = b.replace(str(tmp_path / "fresh").encode(), b"BAGS")
            assert a == b, f"report {rel} differs between the resumed and the uninterrupted run"
