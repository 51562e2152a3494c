"""Moment estimator node: imu + rotor_speeds + state/odom of one tick -> moment_ext of that tick.

Thin shell over state_estimator.moment_estimator.MomentEstimator. A tick is computed when its
imu (gyro), rotor_speeds and state/odom (body velocity, the twist's linear part) with the SAME
stamp have all arrived, so the output never depends on arrival order. Output:
geometry_msgs/Vector3Stamped [N m], frame base_link_frd, stamp = that tick's stamp.
Parameters: the ``moment_estimator`` section of config/estimators.yaml, declared with those
defaults (``--ros-args -p`` / ``--params-file``).
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from quad_model import load_params, topics

from .config import MOMENT_SECTION, node_parameters
from .ekf import InputRejected
from .moment_estimator import MomentEstimator, MomentEstimatorConfig
from .ros_io import STREAM_QOS, announce_ready_when_matched, WarnLimiter, all_finite, declare_from_defaults, rotor_rpm, run_node, stamp_key

NODE_NAME = "moment_estimator"
# ticks waiting for their other messages; older ones can never be computed once a later tick was
_MAX_PENDING = 500


class MomentEstimatorNode(Node):
    """The ROS shell of MomentEstimator, with the per-stamp join of its three inputs."""

    def __init__(self):
        super().__init__(NODE_NAME)
        values = declare_from_defaults(self, node_parameters(MOMENT_SECTION))
        self.config = MomentEstimatorConfig.load(**values)
        self.estimator = MomentEstimator(load_params(), self.config)
        self._warn = WarnLimiter(self)
        # stamp [ns] -> {"stamp": Time, "gyro": (3,), "rpm": (4,), "vb": (3,)}
        self._pending: dict[int, dict] = {}
        self._last_done: int | None = None
        self._pub = self.create_publisher(Vector3Stamped, topics.MOMENT_EXT, STREAM_QOS)
        self.create_subscription(Imu, topics.IMU, self._on_imu, STREAM_QOS)
        self.create_subscription(JointState, topics.ROTOR_SPEEDS, self._on_rotors, STREAM_QOS)
        self.create_subscription(Odometry, topics.STATE, self._on_state, STREAM_QOS)
        announce_ready_when_matched(self)
        self.get_logger().info(f"moment estimator up: order-{self.config.filter_order} Butterworth "
                               f"{self.config.cutoff_hz} Hz at {self.config.rate_hz} Hz")

    def _on_imu(self, msg: Imu) -> None:
        w = msg.angular_velocity
        if not all_finite(w.x, w.y, w.z):
            self._warn("imu_nonfinite", f"non-finite gyro at stamp {msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}: "
                                        "tick skipped")
            return
        self._add(msg, "gyro", (w.x, w.y, w.z))

    def _on_rotors(self, msg: JointState) -> None:
        try:
            rpm = rotor_rpm(msg)
        except ValueError as exc:
            self._warn("rotors_malformed", f"{exc}: tick skipped")
            return
        if not all_finite(*rpm.tolist()):
            self._warn("rotors_nonfinite", f"non-finite rotor speeds {rpm}: tick skipped")
            return
        self._add(msg, "rpm", rpm)

    def _on_state(self, msg: Odometry) -> None:
        if msg.pose.covariance[0] < 0:  # uninitialised estimator: no body velocity for this tick
            self._pending.pop(stamp_key(msg.header.stamp), None)
            return
        v = msg.twist.twist.linear
        if not all_finite(v.x, v.y, v.z):
            self._warn("state_nonfinite", "non-finite body velocity in state/odom: tick skipped")
            return
        self._add(msg, "vb", (v.x, v.y, v.z))

    def _add(self, msg, kind: str, value) -> None:
        key = stamp_key(msg.header.stamp)
        if self._last_done is not None and key <= self._last_done:
            self._warn("stale", f"{kind} of tick {key} ns arrived after a later tick was computed: dropped")
            return
        entry = self._pending.setdefault(key, {"stamp": msg.header.stamp})
        entry[kind] = value
        if len(entry) == 4:
            self._compute(key)
        elif len(self._pending) > _MAX_PENDING:
            # e.g. imu and rotor_speeds before the EKF is initialized: no odometry will come for them
            for k in sorted(self._pending)[: len(self._pending) - _MAX_PENDING]:
                del self._pending[k]

    def _compute(self, key: int) -> None:
        entry = self._pending.pop(key)
        # older incomplete ticks can no longer be filtered in order: forget them
        for k in [k for k in self._pending if k < key]:
            del self._pending[k]
        self._last_done = key
        try:
            sample = self.estimator.update(key * 1e-9, entry["gyro"], entry["rpm"], entry["vb"])
        except InputRejected as exc:
            self._warn("rejected", str(exc))
            return
        m = Vector3Stamped()
        m.header.stamp = entry["stamp"]
        m.header.frame_id = topics.BODY_FRAME
        m.vector.x, m.vector.y, m.vector.z = sample.m_ext.tolist()
        self._pub.publish(m)


def main(args: list[str] | None = None) -> int:
    """Console script ``moment_estimator``."""
    return run_node(MomentEstimatorNode, args if args is not None else sys.argv)


if __name__ == "__main__":
    sys.exit(main())
