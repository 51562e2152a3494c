"""The EKF and moment estimator nodes as real processes: topics, frames, stamps, parameters, bad input.

The test process plays plant and mock OptiTrack in lockstep with the EKF (it publishes tick k and
waits for state/odom of tick k), so nothing depends on sleeps or on discovery timing after the
initial match.
"""
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import PoseStamped, Vector3Stamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402

from quad_model import hover_rpm, load_params, topics  # noqa: E402
from quad_model.units import rpm_to_rad_s  # noqa: E402

from flight_ros.qos import STREAM_QOS as QOS  # noqa: E402  (the graph's stream QoS)
BIN = Path(sys.executable).parent
T0_NS = 1_000_000_000           # first tick at 1 s of sim time
DT_NS = 2_000_000               # 500 Hz
N_TICKS = 250
NAN_TICK = 150
APPLY_DELAY = 0.03              # passed with -p, to see the override take effect
POSITION = (0.3, -0.2, -1.0)


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _sec(ns: int) -> float:
    # the nodes' own conversion, so the expected apply tick is computed with the same rounding
    return ns // 1_000_000_000 + 1e-9 * (ns % 1_000_000_000)


def _wait(executor, cond, timeout: float, what: str, procs) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        for name, p in procs.items():
            if p.poll() is not None:
                pytest.fail(f"node {name} died with exit code {p.returncode} while waiting for {what}")
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        executor.spin_once(timeout_sec=0.01)


@pytest.mark.timeout(180)
def test_estimator_nodes(tmp_path, monkeypatch, ros_domain):
    domain = ros_domain
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env = dict(os.environ)
    params_file = tmp_path / "moment.yaml"
    params_file.write_text("moment_estimator:\n  ros__parameters:\n    cutoff_hz: 6.0\n")
    logs = {n: tmp_path / f"{n}.log" for n in ("ekf", "moment_estimator")}
    procs = {
        "ekf": subprocess.Popen([str(BIN / "ekf_node"), "--ros-args", "-p", "use_sim_time:=true",
                                 "-p", f"mocap_apply_delay:={APPLY_DELAY}"],
                                env=env, stdout=logs["ekf"].open("w"), stderr=subprocess.STDOUT),
        "moment_estimator": subprocess.Popen([str(BIN / "moment_estimator"), "--ros-args", "-p", "use_sim_time:=true",
                                              "--params-file", str(params_file)],
                                             env=env, stdout=logs["moment_estimator"].open("w"),
                                             stderr=subprocess.STDOUT),
    }
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("estimator_nodes_test", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    odom, moments, uninit = {}, {}, {}
    try:
        pub_imu = node.create_publisher(Imu, topics.IMU, QOS)
        pub_pose = node.create_publisher(PoseStamped, topics.MOCAP_POSE, QOS)
        pub_rot = node.create_publisher(JointState, topics.ROTOR_SPEEDS, QOS)
        # uninitialised states (no estimate before the first pose: pose.covariance[0] = -1) apart
        sub_odom = node.create_subscription(
            Odometry, topics.STATE,
            lambda m: (odom if m.pose.covariance[0] >= 0 else uninit).__setitem__(
                m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec, m), QOS)
        sub_mom = node.create_subscription(Vector3Stamped, topics.MOMENT_EXT,
                                           lambda m: moments.__setitem__(m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec, m), QOS)

        def matched():
            # the moment estimator's own state/odom subscription shows in the graph as a second reader
            return (pub_imu.get_subscription_count() >= 2 and pub_pose.get_subscription_count() >= 1
                    and pub_rot.get_subscription_count() >= 1 and sub_odom.get_publisher_count() >= 1
                    and sub_mom.get_publisher_count() >= 1 and node.count_subscribers(topics.STATE) >= 2)

        _wait(executor, matched, 90.0, "publishers and subscriptions to match", procs)

        p = load_params()
        g = p.gravity
        w_rad = float(rpm_to_rad_s(hover_rpm(p)))
        # mocap: captured at multiples of 1/120 s (on the 1 ms grid), published 10 ms later
        poses = [T0_NS + int(round(j / 120.0 * 1000)) * 1_000_000 for j in range(int(N_TICKS * 0.002 * 120))]
        next_pose = 0
        first_pose_s = _sec(poses[0])
        ticks = [T0_NS + k * DT_NS for k in range(N_TICKS)]
        expected_first = next(t for t in ticks if _sec(t) >= first_pose_s + APPLY_DELAY)
        for k, t in enumerate(ticks):
            while next_pose < len(poses) and poses[next_pose] + 10_000_000 <= t:
                m = PoseStamped()
                m.header.stamp = _stamp(poses[next_pose])
                m.header.frame_id = topics.WORLD_FRAME
                m.pose.position.x, m.pose.position.y, m.pose.position.z = POSITION
                m.pose.orientation.w = 1.0
                pub_pose.publish(m)
                next_pose += 1
            imu = Imu()
            imu.header.stamp = _stamp(t)
            imu.header.frame_id = topics.BODY_FRAME
            imu.orientation_covariance[0] = -1.0
            imu.linear_acceleration.z = -g
            if k == NAN_TICK:
                imu.linear_acceleration.x = math.nan
                imu.angular_velocity.y = math.nan
            rot = JointState()
            rot.header.stamp = _stamp(t)
            rot.name = list(topics.ROTOR_JOINTS)
            rot.velocity = [w_rad] * 4
            pub_rot.publish(rot)
            pub_imu.publish(imu)
            if k != NAN_TICK:  # lockstep, as the plant runs it: each tick answered before the next
                _wait(executor, lambda: t in odom or t in uninit, 30.0, f"state/odom of tick {k}", procs)
        last = ticks[-1]
        _wait(executor, lambda: last in moments, 30.0, "moment_ext of the last tick", procs)

        # state/odom: from the first tick at or after first pose + apply delay, every tick but the NaN
        # one; every tick before it is answered with an uninitialised state
        assert min(odom) == expected_first
        assert set(uninit) == {t for t in ticks if t < expected_first}
        expected = {t for t in ticks if t >= expected_first} - {ticks[NAN_TICK]}
        assert set(odom) == expected
        for m in odom.values():
            assert m.header.frame_id == topics.WORLD_FRAME and m.child_frame_id == topics.BODY_FRAME
            pos = np.array([m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z])
            assert np.allclose(pos, POSITION, atol=2e-3)
            vb = np.array([m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z])
            assert np.all(np.abs(vb) < 0.05)
            assert abs(m.pose.pose.orientation.w) > 0.9999
            cov = np.array(m.pose.covariance).reshape(6, 6)
            assert np.all(np.isfinite(cov)) and np.all(np.diag(cov) > 0)
        # moment_ext: stamps are ticks with odometry, frames body, hover without mismatch -> ~0
        assert set(moments) <= expected and last in moments
        assert ticks[NAN_TICK] not in moments and ticks[NAN_TICK + 1] in moments
        for m in moments.values():
            assert m.header.frame_id == topics.BODY_FRAME
            assert np.all(np.abs([m.vector.x, m.vector.y, m.vector.z]) < 1e-3)
        # both nodes survived the NaN sample and said why they skipped it
        assert all(pp.poll() is None for pp in procs.values())
        ekf_log = logs["ekf"].read_text()
        assert "non-finite" in ekf_log and f"apply delay {APPLY_DELAY} s" in ekf_log
        me_log = logs["moment_estimator"].read_text()
        assert "non-finite gyro" in me_log and "6.0 Hz" in me_log  # --params-file took effect
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        procs["ekf"].send_signal(signal.SIGINT)
        procs["moment_estimator"].send_signal(signal.SIGTERM)
        codes = {}
        for name, pp in procs.items():
            try:
                codes[name] = pp.wait(15)
            except subprocess.TimeoutExpired:
                pp.kill()
                pp.wait()
                codes[name] = "hung"
    assert codes == {"ekf": 0, "moment_estimator": 0}, f"nodes did not exit cleanly: {codes}"
