"""``plant``: the simulated Bebop as a node. Owns time: publishes /clock, imu, rotor_speeds,
ground_truth/odom (and, inline, optitrack/pose) each tick; takes rotor_cmd.

Lockstep (default): publish tick k, wait for the rotor_cmd stamped t_k (``cmd_timeout`` wall
seconds; a miss is counted and the last command held), then step. Reproducible, and as fast as
the graph allows. Free-running (``lockstep:=false``): ticks paced to the wall clock, latest
command applied. Every tick waits, from the first: until the estimator has its first pose, it
publishes uninitialised states and the controllers answer with hover trim. ``init_hold`` [s]
optionally holds trim without waiting for commands at the start.
"""
from __future__ import annotations

import time

import numpy as np
import rclpy
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, String

from quad_model import load_params, topics
from quad_model.crash import CrashRules
from quad_model.trim import hover_command, hover_state

from . import ros_io
from .disturbances import ConfigError, DisturbanceConfig
from .mocap import MocapConfig, MocapCore
from .plant import PlantCore
from .sensors import SensorConfig


def declare_mocap_parameters(node: Node) -> MocapConfig:
    """Declare mocap.* parameters on a node and return the validated configuration."""
    d = node.declare_parameter
    raw = {"rate": d("mocap.rate", 120.0).value, "latency": d("mocap.latency", 0.01).value,
           "position_noise": d("mocap.position_noise", 0.0).value,
           "attitude_noise_deg": d("mocap.attitude_noise_deg", 0.0).value,
           "drop_probability": d("mocap.drop_probability", 0.0).value}
    flat = list(d("mocap.dropouts", [0.0]).value)  # [t0, t1, t0, t1, ...]; [0.0] means none
    if len(flat) % 2 == 1 and flat != [0.0]:
        raise ConfigError("mocap.dropouts must hold pairs t_start, t_end")
    raw["dropouts"] = [flat[i:i + 2] for i in range(0, len(flat) - 1, 2)]
    return MocapConfig.from_mapping(raw)


class PlantNode(Node):
    def __init__(self):
        super().__init__("plant")
        d = self.declare_parameter
        params_file = d("params_file", "").value
        self.p = load_params(params_file or None)
        self.lim = self.p.limits(d("rotor_limits", "hover").value)
        physics_rate = d("physics_rate", 1000.0).value
        control_rate = d("control_rate", 500.0).value
        substeps = int(round(physics_rate / control_rate))
        if substeps < 1 or abs(substeps * control_rate - physics_rate) > 1e-6:
            raise ConfigError("physics_rate must be an integer multiple of control_rate")
        self.lockstep = d("lockstep", True).value
        self.duration = d("duration", 10.0).value
        self.cmd_timeout = d("cmd_timeout", 1.0).value
        self.init_hold = d("init_hold", 0.0).value
        self.wait_for_start = d("wait_for_start", True).value
        seed = d("seed", 0).value
        pos = list(d("initial_position", [0.0, 0.0, -1.5]).value)
        yaw = d("initial_yaw", 0.0).value
        scale_keys = list(d("disturbances.model_scale_keys", [""]).value)
        scale_values = list(d("disturbances.model_scale_values", [1.0]).value)
        if len(scale_keys) != len(scale_values):
            raise ConfigError("disturbances.model_scale_keys and model_scale_values must have equal lengths")
        dist = DisturbanceConfig.from_mapping({
            "constant_moment": list(d("disturbances.constant_moment", [0.0, 0.0, 0.0]).value),
            "side_weight": {"moment": list(d("disturbances.side_weight_moment", [0.0, 0.0, 0.0]).value),
                            "mass": d("disturbances.side_weight_mass", 0.0).value},
            "forward_pitch": {"gain": d("disturbances.forward_pitch_gain", 0.0).value,
                              "cutoff_hz": d("disturbances.forward_pitch_cutoff_hz", 1.0).value},
            "model_scale": {k: v for k, v in zip(scale_keys, scale_values) if k},
        })
        sensors = SensorConfig.from_mapping({
            "accel_noise": d("sensors.accel_noise", 0.0).value, "gyro_noise": d("sensors.gyro_noise", 0.0).value,
            "rotor_noise": d("sensors.rotor_noise", 0.0).value,
            "accel_bias": list(d("sensors.accel_bias", [0.0, 0.0, 0.0]).value),
            "gyro_bias": list(d("sensors.gyro_bias", [0.0, 0.0, 0.0]).value)})
        crash = CrashRules(ground_z=d("crash.ground_z", 0.0).value,
                           arena_half_size=d("crash.arena_half_size", 5.0).value)
        self.core = PlantCore(self.p, self.lim, hover_state(self.p, pos, yaw), 1.0 / physics_rate, substeps,
                              dist, sensors, crash, seed)
        self.mocap = MocapCore(declare_mocap_parameters(self), np.random.default_rng([seed, 2])) \
            if d("mocap_inline", True).value else None
        self.tick_ns = int(round(1e9 / control_rate))
        self.u = np.full(4, hover_command(self.p, self.lim))
        self.cmd_ns = -1
        self.timeouts = 0
        self.bad_cmds = 0
        self.started = not self.wait_for_start
        q = ros_io.STREAM_QOS
        self.pub_clock = self.create_publisher(Clock, topics.CLOCK, q)
        self.pub_imu = self.create_publisher(ros_io.Imu, topics.IMU, q)
        self.pub_rotors = self.create_publisher(JointState, topics.ROTOR_SPEEDS, q)
        self.pub_truth = self.create_publisher(ros_io.Odometry, topics.GROUND_TRUTH, q)
        self.pub_pose = self.create_publisher(ros_io.PoseStamped, topics.MOCAP_POSE, q) if self.mocap else None
        self.pub_event = self.create_publisher(String, topics.EVENTS, ros_io.LATCHED_QOS)
        self.create_subscription(JointState, topics.ROTOR_CMD, self._on_cmd, q)
        self.create_subscription(Empty, ros_io.START_TOPIC, self._on_start, ros_io.LATCHED_QOS)
        ros_io.announce_ready_when_matched(self)

    def _on_start(self, _msg: Empty) -> None:
        self.started = True

    def _on_cmd(self, msg: JointState) -> None:
        try:
            w = ros_io.rotors_from_msg(msg)
        except ValueError as exc:
            self.bad_cmds += 1
            self.get_logger().warning(f"rejected rotor_cmd: {exc}")
            return
        if not np.all(np.isfinite(w)):
            self.bad_cmds += 1
            self.get_logger().warning("rejected non-finite rotor_cmd; holding the last command")
            return
        self.u = self.lim.to_u(w)
        self.cmd_ns = ros_io.stamp_ns(msg.header.stamp)

    def _publish_tick(self) -> None:
        ns = self.core.tick_index * self.tick_ns
        r = self.core.readings()
        self.pub_clock.publish(Clock(clock=ros_io.to_stamp(ns)))
        if self.mocap is not None:
            # released before the tick's imu so the estimator has it in hand (see the EKF's apply rule)
            for pose in self.mocap.tick(r.t, r.truth[0:3], r.truth[6:9]):
                self.pub_pose.publish(ros_io.pose_msg(int(round(pose.stamp * 1e9)), pose.position, pose.quaternion))
        # what the estimators and controllers wait for first; the ground truth (recorder only)
        # goes out while they compute (each publish costs ~0.2-0.3 ms here)
        self.pub_imu.publish(ros_io.imu_msg(ns, r.accel, r.gyro))
        self.pub_rotors.publish(ros_io.rotor_msg(ns, r.rotors))
        self.pub_truth.publish(ros_io.odom_msg(ns, r.truth, twist_body=False))

    def run(self, executor) -> None:
        while rclpy.ok() and not self.started:
            executor.spin_once(timeout_sec=0.05)
        self.pub_event.publish(ros_io.event_msg("start", 0.0, lockstep=self.lockstep, w_min=self.lim.w_min,
                                                w_max=self.lim.w_max, control_rate=1e9 / self.tick_ns))
        n_ticks = int(round(self.duration * 1e9 / self.tick_ns))
        wall0 = time.monotonic()
        end_reason = "duration"
        while rclpy.ok() and self.core.tick_index < n_ticks:
            k = self.core.tick_index
            ns = k * self.tick_ns
            self._publish_tick()
            if self.lockstep:
                if ns * 1e-9 >= self.init_hold:
                    deadline = time.monotonic() + self.cmd_timeout
                    while self.cmd_ns < ns and rclpy.ok():
                        remaining = deadline - time.monotonic()
                        if remaining <= 0:
                            self.timeouts += 1
                            self.get_logger().warning(
                                f"no rotor_cmd for t = {ns * 1e-9:.3f} s within {self.cmd_timeout} s "
                                f"(last command stamped {self.cmd_ns * 1e-9:.3f} s); holding it")
                            break
                        executor.spin_once(timeout_sec=min(remaining, 0.1))
                else:
                    executor.spin_once(timeout_sec=0.0)
            else:
                executor.spin_once(timeout_sec=max(0.0, wall0 + ns * 1e-9 - time.monotonic()))
            u = self.u if (not self.lockstep or ns * 1e-9 >= self.init_hold) else \
                np.full(4, hover_command(self.p, self.lim))
            if self.core.step(u):
                end_reason = "crash"
                self._publish_tick()
                self.pub_event.publish(ros_io.event_msg(
                    "crash", self.core.t, reason=self.core.crash_reason,
                    position=[round(float(v), 4) for v in self.core.x[0:3]]))
                self.get_logger().error(f"crash ({self.core.crash_reason}) at t = {self.core.t:.3f} s")
                break
        wall = time.monotonic() - wall0
        self.pub_event.publish(ros_io.event_msg(
            "end", self.core.t, reason=end_reason, ticks=self.core.tick_index, cmd_timeouts=self.timeouts,
            rejected_cmds=self.bad_cmds, wall_s=round(wall, 3),
            real_time_factor=round(self.core.t / wall, 3) if wall > 0 else None))
        self.get_logger().info(f"end ({end_reason}) at t = {self.core.t:.3f} s, {self.timeouts} command timeouts, "
                               f"{self.core.t / max(wall, 1e-9):.2f}x real time")
        # let the latched events reach late subscribers (the recorder) before the process ends
        t_end = time.monotonic() + 0.3
        while time.monotonic() < t_end:
            executor.spin_once(timeout_sec=0.05)


def main(args=None) -> int:
    return ros_io.node_main("plant", PlantNode, (ConfigError,), args)


if __name__ == "__main__":
    raise SystemExit(main())
