"""Replay of a recorded flight into a fresh EKF, and the recorder's crash safety."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from flight_analysis.bag_reader import read_flight
from flight_bringup.launcher import run_scenario
from flight_bringup.scenario import load_scenario

BIN = Path(sys.executable).parent


def _env(domain: int) -> dict:
    return {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def _wait_graph(domain: int, counts: dict[str, tuple[int, int]], timeout: float = 30.0) -> None:
    """Wait until each topic has at least (publishers, subscribers) in the domain."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("test_probe", context=ctx)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(node.count_publishers(t) >= p and node.count_subscribers(t) >= s for t, (p, s) in counts.items()):
                return
            time.sleep(0.05)
        raise AssertionError(f"graph not matched: {counts}")
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_replay_reproduces_the_recorded_estimator_output(tmp_path, ros_domain):
    res = run_scenario(load_scenario("track_dfbc", {"duration": 2.0}), tmp_path, "flight", progress=False)
    recorded = read_flight(res.bag)
    domain = ros_domain
    env = _env(domain)
    out = tmp_path / "replayed"
    rec = subprocess.Popen([BIN / "recorder", "--ros-args", "-p", f"bag:={out}", "-p", "use_sim_time:=true",
                            "-p", "stop_on_end:=false", "-p", "topics:=['state/odom']"], env=env)
    ekf = subprocess.Popen([BIN / "ekf_node", "--ros-args", "-r", "__node:=ekf", "-p", "use_sim_time:=true"], env=env)
    try:
        _wait_graph(domain, {"/state/odom": (1, 1)})
        rep = subprocess.run([BIN / "replay", "--ros-args", "-p", f"bag:={res.bag}", "-p", "rate:=1.0",
                              "-p", "topics:=['imu', 'optitrack/pose']"], env=env, timeout=60)
        assert rep.returncode == 0
        time.sleep(1.0)
    finally:
        for p in (rec, ekf):
            p.send_signal(signal.SIGINT)
        for p in (rec, ekf):
            p.wait(10)
    replayed = read_flight(out)
    assert len(replayed.state) >= 0.95 * len(recorded.state)
    common, i_rec, i_rep = np.intersect1d(recorded.state.t, replayed.state.t, return_indices=True)
    assert len(common) >= 0.95 * len(recorded.state)
    np.testing.assert_allclose(replayed.state.v[i_rep], recorded.state.v[i_rec], atol=1e-9)


@pytest.mark.parametrize("compose, victim", [("chain", "recorder"), ("all", "container")])
def test_killed_recorder_leaves_a_readable_bag(tmp_path, compose, victim):
    """SIGKILL the recorder's process (alone, or the container of every node) in the middle of a
    flight: the bag opens with what it had written."""
    res_holder = {}

    def kill_recorder(procs):
        res_holder["rec"] = procs[victim]

    s = load_scenario("track_dfbc", {"duration": 6.0, "record": {"segment_seconds": 0.5}})
    import threading

    def killer():
        while "rec" not in res_holder:
            time.sleep(0.05)
        time.sleep(2.0)
        res_holder["rec"].kill()

    threading.Thread(target=killer, daemon=True).start()
    try:
        run_scenario(s, tmp_path, "killed", progress=False, on_started=kill_recorder, compose=compose)
    except Exception as exc:  # the launcher reports the dead process by name
        assert victim in str(exc)
    with Reader(tmp_path / "killed") as r:
        n = r.message_count
        assert n > 1000
        assert sum(1 for _ in r.messages()) == n
