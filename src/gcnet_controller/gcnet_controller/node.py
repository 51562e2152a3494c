"""``gcnet_controller``: the G&CNet in the graph. state/odom + rotor_speeds (+ moment_ext for an
adaptive model) -> rotor_cmd, with no inner loop.

For each tick t_k it waits until every input stamped t_k has arrived, then publishes rotor_cmd
stamped t_k (the plant's lockstep key), so a flight does not depend on message arrival order.

Until the estimator has its first estimate (state/odom marked uninitialised) the node answers
each tick with hover trim. Failsafe (published as a ``failsafe`` event): when the state is
non-finite, or older than
``stale_after`` seconds when the tick's rotor speeds arrive (the estimator went quiet), the node
commands the hover-trim speed on all four rotors: thrust that carries the weight with no
attitude action, the least harmful open-loop command. Normal control resumes with the next good
state.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from quad_model import load_params, topics
from quad_model.frames import euler_to_quat
from quad_model.trim import hover_rpm
from quad_sim import ros_io
from quad_sim.controller_shell import LockstepControllerMixin

from .models import model_path
from .policy import GcnetPolicy, ModelError
from .targets import TargetTracker


class GcnetNode(LockstepControllerMixin, Node):
    def __init__(self):
        super().__init__("gcnet_controller")
        d = self.declare_parameter
        self.policy = GcnetPolicy.load(model_path(d("model", "hover_nominal").value))
        flat = list(d("targets", [0.0, 0.0, -1.5]).value)
        if len(flat) % 3:
            raise ValueError("parameter targets must hold x, y, z triples")
        mode = d("mode", "timed").value
        if mode == "gates" and self.policy.task != "waypoint":
            raise ModelError(f"gate mode needs a waypoint model, {self.policy.path} is a {self.policy.task} model")
        self.tracker = TargetTracker(np.reshape(flat, (-1, 3)), mode, d("switch_period", 4.0).value,
                                     d("switch_radius", 1.2).value)
        self.stale_after = d("stale_after", 0.004).value
        self.p = load_params()
        self.hover_cmd_rpm = np.full(4, hover_rpm(self.p))
        self.t0_ns: int | None = None
        self.states: dict[int, np.ndarray] = {}
        self.rotors: dict[int, np.ndarray] = {}
        self.moments: dict[int, np.ndarray] = {}
        self.last_state_ns = -1
        self.last_cmd_ns = -1
        self.failsafe_active = False
        q = ros_io.STREAM_QOS
        self.pub_cmd = self.create_publisher(JointState, topics.ROTOR_CMD, q)
        self.pub_target = self.create_publisher(PoseStamped, topics.TARGET, ros_io.LATCHED_QOS)
        self.pub_event = self.create_publisher(String, topics.EVENTS, ros_io.LATCHED_QOS)
        self.create_subscription(Odometry, topics.STATE, self._on_state, q)
        self.create_subscription(JointState, topics.ROTOR_SPEEDS, self._on_rotors, q)
        if self.policy.adaptive:
            self.create_subscription(Vector3Stamped, topics.MOMENT_EXT, self._on_moment, q)
        ros_io.announce_ready_when_matched(self)
        self.get_logger().info(f"model {self.policy.path} ({self.policy.variant} {self.policy.task}), "
                               f"{len(flat) // 3} targets, mode {mode}")

    # -- inputs: keyed by stamp so that a tick is computed once all of its inputs are in hand
    def _on_rotors(self, msg: JointState) -> None:
        ns = ros_io.stamp_ns(msg.header.stamp)
        try:
            self.rotors[ns] = ros_io.rotors_from_msg(msg)
        except ValueError as exc:
            self.get_logger().warning(f"rejected rotor_speeds: {exc}")
            return
        if ns not in self.states and self.last_state_ns >= 0 and (ns - self.last_state_ns) * 1e-9 > self.stale_after:
            self._failsafe(ns, f"state stale by {(ns - self.last_state_ns) * 1e-9:.3f} s")
            return
        self._try(ns)

    def _on_moment(self, msg: Vector3Stamped) -> None:
        ns = ros_io.stamp_ns(msg.header.stamp)
        self.moments[ns] = np.array([msg.vector.x, msg.vector.y, msg.vector.z])
        self._try(ns)

    def _try(self, ns: int) -> None:
        if ns <= self.last_cmd_ns or ns not in self.states or ns not in self.rotors:
            return
        if self.policy.adaptive and ns not in self.moments:
            return
        x = np.concatenate([self.states[ns], self.rotors[ns]])
        m = self.moments.get(ns, np.zeros(3))
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(m))):
            self._failsafe(ns, "non-finite state, rotor speeds or moment estimate")
            return
        if self.t0_ns is None:
            self.t0_ns = ns
            self._announce_target(ns)
        change = self.tracker.update((ns - self.t0_ns) * 1e-9, x)
        if change.index is not None:
            self._announce_target(ns, lap=change.lap)
        net_in = self.tracker.network_input(x)
        u = self.policy(np.concatenate([net_in, m]) if self.policy.adaptive else net_in)
        if self.failsafe_active:
            self.failsafe_active = False
            self.pub_event.publish(ros_io.event_msg("failsafe_cleared", ns * 1e-9))
        self._publish(ns, self.policy.limits.to_rpm(u))

    def _publish(self, ns: int, w_rpm: np.ndarray) -> None:
        self.pub_cmd.publish(ros_io.rotor_msg(ns, w_rpm))
        self.last_cmd_ns = ns
        # inputs of ticks already answered are never needed again
        for store in (self.states, self.rotors, self.moments):
            for key in [k for k in store if k <= ns]:
                del store[key]

    def _failsafe(self, ns: int, why: str) -> None:
        self._announce_failsafe(ns, why)
        self._publish(ns, self.hover_cmd_rpm)

    def _announce_target(self, ns: int, lap: int | None = None) -> None:
        tgt = self.tracker.target
        yaw = self.tracker.frame_yaw
        self.pub_target.publish(ros_io.pose_msg(ns, tgt, euler_to_quat(np.array([0.0, 0.0, yaw]))))
        fields = {"index": self.tracker.index, "position": [float(v) for v in tgt]}
        if lap is not None:
            fields["lap"] = lap
        self.pub_event.publish(ros_io.event_msg("target", ns * 1e-9, **fields))


def main(args=None) -> int:
    return ros_io.node_main("gcnet_controller", GcnetNode, (ModelError, FileNotFoundError, ValueError), args)


if __name__ == "__main__":
    raise SystemExit(main())
