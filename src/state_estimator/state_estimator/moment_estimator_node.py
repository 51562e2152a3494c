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
from sensor_msgs.msg import Imu, JointState

from flight_ros.container import node_main
from flight_ros.join import StampJoin
from flight_ros.messages import all_finite, rotors_from_msg, stamp_ns, vector_msg
from flight_ros.node import FlightNode
from flight_ros.params import VEHICLE_PARAMETERS, Param, load_vehicle, table_from_params_file
from quad_model import topics

from .config import MOMENT_SECTION, default_config_path
from .ekf import InputRejected
from .moment_estimator import MomentEstimator, MomentEstimatorConfig

NODE_NAME = "moment_estimator"


class MomentEstimatorNode(FlightNode):
    PUBLISHES = (topics.MOMENT_EXT, topics.EVENTS)
    SUBSCRIBES = (topics.IMU, topics.ROTOR_SPEEDS, topics.STATE)

    @classmethod
    def parameter_table(cls) -> dict[str, Param]:
        # the one source of the defaults: config/estimators.yaml (its comments give the units)
        return {**table_from_params_file(default_config_path(), MOMENT_SECTION), **VEHICLE_PARAMETERS}
    """The ROS shell of MomentEstimator, with the per-stamp join of its three inputs."""

    def __init__(self):
        super().__init__(NODE_NAME)
        settings = dict(self.params)
        vehicle = load_vehicle({"vehicle": settings.pop("vehicle")})
        self.config = MomentEstimatorConfig.load(**settings)
        self.estimator = MomentEstimator(vehicle, self.config)
        self._join = StampJoin(("gyro", "rpm", "vb"))
        self._pub = self.stream_publisher(Vector3Stamped, topics.MOMENT_EXT)
        self._out = vector_msg(0, (0.0, 0.0, 0.0))  # refilled each tick
        self.stream_subscription(Imu, topics.IMU, self._on_imu)
        self.stream_subscription(JointState, topics.ROTOR_SPEEDS, self._on_rotors)
        self.stream_subscription(Odometry, topics.STATE, self._on_state)
        self.report_timing_on_end()
        self.announce_ready()
        self.get_logger().info(f"moment estimator up: order-{self.config.filter_order} Butterworth "
                               f"{self.config.cutoff_hz} Hz at {self.config.rate_hz} Hz, each sample "
                               f"{self.estimator.step_impl}; waiting for "
                               f"{topics.IMU}, {topics.ROTOR_SPEEDS} and {topics.STATE} of each tick")

    def _on_imu(self, msg: Imu) -> None:
        w = msg.angular_velocity
        if not all_finite(w.x, w.y, w.z):
            self.warn("imu_nonfinite", f"non-finite gyro at stamp {msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}: "
                                        "tick skipped")
            return
        self._add(msg, "gyro", (w.x, w.y, w.z))

    def _on_rotors(self, msg: JointState) -> None:
        try:
            rpm = rotors_from_msg(msg)
        except ValueError as exc:
            self.warn("rotors_malformed", f"{exc}: tick skipped")
            return
        if not all_finite(*rpm.tolist()):
            self.warn("rotors_nonfinite", f"non-finite rotor speeds {rpm}: tick skipped")
            return
        self._add(msg, "rpm", rpm)

    def _on_state(self, msg: Odometry) -> None:
        if msg.pose.covariance[0] < 0:  # uninitialised estimator: no body velocity for this tick
            self._join.discard(stamp_ns(msg.header.stamp))
            return
        v = msg.twist.twist.linear
        if not all_finite(v.x, v.y, v.z):
            self.warn("state_nonfinite", "non-finite body velocity in state/odom: tick skipped")
            return
        self._add(msg, "vb", (v.x, v.y, v.z))

    def _add(self, msg, kind: str, value) -> None:
        key = stamp_ns(msg.header.stamp)
        if not self._join.add(key, kind, value):
            self.warn("stale", f"{kind} of tick {key} ns arrived after a later tick was computed: dropped")
            return
        if self._join.complete(key):
            self._compute(key)

    def _compute(self, key: int) -> None:
        # older incomplete ticks can no longer be filtered in order: done() forgets them
        entry = self._join.done(key)
        try:
            sample = self.estimator.update(key * 1e-9, entry["gyro"], entry["rpm"], entry["vb"])
        except InputRejected as exc:
            self.warn("rejected", str(exc))
            return
        self._pub.publish(vector_msg(key, sample.m_ext, out=self._out))


def main(args: list[str] | None = None) -> int:
    """Console script ``moment_estimator``."""
    return node_main(MomentEstimatorNode, args, NODE_NAME)


if __name__ == "__main__":
    sys.exit(main())
