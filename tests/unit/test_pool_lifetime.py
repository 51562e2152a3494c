"""A campaign's worker processes end with the campaign (flight_bringup.lifetime.pool_worker_dies_with):
a sweep killed by SIGKILL leaves no worker computing on as an orphan."""
import os
import signal
import subprocess
import sys
import time

import pytest

OWNER = r"""
import concurrent.futures as cf, multiprocessing as mp, os, sys, time
from flight_bringup.lifetime import pool_worker_dies_with

def work(_):
    time.sleep(60)            # a long batch
if __name__ == "__main__":
    guarded = sys.argv[1] == "guarded"
    kw = {"initializer": pool_worker_dies_with, "initargs": (os.getpid(),)} if guarded else {}
    pool = cf.ProcessPoolExecutor(2, mp_context=mp.get_context("spawn"), **kw)
    futs = [pool.submit(work, i) for i in range(2)]
    time.sleep(0.5)
    while len(pool._processes) < 2:
        time.sleep(0.05)
    print(" ".join(str(p) for p in pool._processes), flush=True)
    time.sleep(60)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.parametrize("mode", ["guarded", "plain"])
def test_pool_workers_end_with_a_killed_owner(tmp_path, mode):
    script = tmp_path / "owner.py"   # a file: spawned workers import the owner's main module
    script.write_text(OWNER)
    owner = subprocess.Popen([sys.executable, str(script), mode], stdout=subprocess.PIPE, text=True, cwd=tmp_path)
    workers = [int(p) for p in owner.stdout.readline().split()]
    assert len(workers) == 2 and all(_alive(p) for p in workers)
    owner.send_signal(signal.SIGKILL)
    owner.wait()
    deadline = time.monotonic() + (10 if mode == "guarded" else 2)
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [p for p in workers if _alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    # the guard is what ends them: without it both compute on (the case it exists for)
    assert (left == []) if mode == "guarded" else (len(left) == 2)
