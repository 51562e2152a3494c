"""The G&CNet node alone, driven by the test: failsafe on a NaN state, model checks at start-up."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from gcnet_controller.models import MODEL_DIR
from quad_model import load_params, topics
from quad_model.trim import hover_rpm, hover_state
from quad_model.units import rpm_to_rad_s
from flight_ros import messages as ros_io
from flight_ros.qos import LATCHED_QOS, STREAM_QOS

BIN = Path(sys.executable).parent


@pytest.fixture
def domain(ros_domain):
    return ros_domain


def test_nan_state_triggers_the_failsafe(domain):
    if not (MODEL_DIR / "hover_nominal.onnx").is_file():
        pytest.fail("shipped model hover_nominal.onnx is missing")
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    node_proc = subprocess.Popen([BIN / "gcnet_controller", "--ros-args", "-p", "model:=hover_nominal",
                                  "-p", "targets:=[0.0, 0.0, -1.5]"], env=env)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    cmds, events = [], []
    node.create_subscription(ros_io.JointState, topics.ROTOR_CMD,
                             lambda m: cmds.append((ros_io.stamp_ns(m.header.stamp), np.array(m.velocity))),
                             STREAM_QOS)
    node.create_subscription(ros_io.String, topics.EVENTS, lambda m: events.append(json.loads(m.data)),
                             LATCHED_QOS)
    pub_state = node.create_publisher(ros_io.Odometry, topics.STATE, STREAM_QOS)
    pub_rot = node.create_publisher(ros_io.JointState, topics.ROTOR_SPEEDS, STREAM_QOS)
    try:
        deadline = time.monotonic() + 30
        while (pub_state.get_subscription_count() < 1 or pub_rot.get_subscription_count() < 1
               or len(node.get_publishers_info_by_topic("/" + topics.ROTOR_CMD)) < 1):
            assert time.monotonic() < deadline, "controller did not come up"
            ex.spin_once(timeout_sec=0.05)
        p = load_params()
        x = hover_state(p, (0.0, 0.0, -1.5))
        for k in range(10):
            ns = k * 2_000_000
            xs = x.copy()
            if k >= 5:
                xs[0] = np.nan
            pub_rot.publish(ros_io.rotor_msg(ns, x[12:16]))
            pub_state.publish(ros_io.odom_msg(ns, xs, twist_body=True))
        deadline = time.monotonic() + 10
        while len(cmds) < 10 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert len(cmds) == 10, f"{len(cmds)} commands for 10 ticks"
        assert node_proc.poll() is None, "the controller died on a NaN state"
        trim = rpm_to_rad_s(hover_rpm(p))
        for _ns, w in cmds[5:]:
            np.testing.assert_allclose(w, trim, rtol=1e-9)
        assert all(np.all(np.isfinite(w)) for _, w in cmds)
        assert any(e.get("event") == "failsafe" for e in events)
    finally:
        node_proc.send_signal(signal.SIGINT)
        node_proc.wait(10)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_wrong_model_is_refused_at_start(tmp_path, domain):
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not an onnx file")
    r = subprocess.run([BIN / "gcnet_controller", "--ros-args", "-p", f"model:={bad}"], env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "bad.onnx" in r.stdout + r.stderr
    r = subprocess.run([BIN / "gcnet_controller", "--ros-args", "-p", "model:=no_such_model"], env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "no shipped model" in r.stdout + r.stderr
    # a model made for other rotor limits than the plant's, named with both sides
    r = subprocess.run([BIN / "gcnet_controller", "--ros-args", "-p", "model:=waypoint_adaptive",
                        "-p", "rotor_limits:=hover", "-p", "mode:=gates"], env=env, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "3000..12000" in r.stderr and "5000..10000" in r.stderr, r.stderr
    # a model made for another vehicle than the node's (the shipped ones are the Bebop's), in one line
    r = subprocess.run([BIN / "gcnet_controller", "--ros-args", "-p", "model:=hover_nominal",
                        "-p", "vehicle:=crazyflie"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and ("model hover_nominal.onnx was made for vehicle bebop (hash unknown), this flight "
                                  "flies crazyflie (hash ") in r.stderr, r.stderr
