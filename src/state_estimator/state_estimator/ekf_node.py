"""EKF node: imu + optitrack/pose -> state/odom, one Odometry per imu sample once initialized.

Thin shell over state_estimator.ekf.MocapImuEkf. Parameters: every entry of the ``ekf`` section
of config/estimators.yaml, declared with those defaults (``--ros-args -p name:=value`` or
``--params-file``). Output: nav_msgs/Odometry, frame map_ned, child base_link_frd, pose in
world (covariance about the world axes), twist in the BODY frame (linear = body velocity,
angular = bias-corrected gyro); stamp = the stamp of the imu message it was computed at.
Nothing is published before the first mocap pose has been applied. For ROS viewers the estimate
also goes on /tf (map_ned -> base_link_frd, at ``tf_rate``) and base_link_frd -> base_link (FLU)
on /tf_static, with the first estimate (flight_ros.view).
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu
from tf2_msgs.msg import TFMessage

from flight_ros import view

from flight_ros.container import node_main
from flight_ros.messages import all_finite, set_stamp, stamp_ns, stamp_seconds, uninitialised_odometry
from flight_ros.node import FlightNode
from flight_ros.params import VEHICLE_PARAMETERS, Param, load_vehicle, table_from_params_file
from flight_ros.qos import LATCHED_QOS
from quad_model import topics

from .config import EKF_SECTION, default_config_path
from .ekf import EkfConfig, EkfEstimate, InputRejected, MocapImuEkf

NODE_NAME = "ekf"


class EkfNode(FlightNode):
    PUBLISHES = (topics.STATE, topics.EVENTS, topics.TF, topics.TF_STATIC)
    EXECUTABLE = "ekf_node"
    SUBSCRIBES = (topics.IMU, topics.MOCAP_POSE)

    @classmethod
    def parameter_table(cls) -> dict[str, Param]:
        # the one source of the defaults: config/estimators.yaml (its comments give the units)
        return {**table_from_params_file(default_config_path(), EKF_SECTION),
                "tf_rate": Param(topics.TF_RATE, "Hz (sim) of the estimate's transform on /tf; 0: none"),
                **VEHICLE_PARAMETERS}
    """The ROS shell of MocapImuEkf."""

    def __init__(self):
        super().__init__(NODE_NAME)
        settings = dict(self.params)
        tf_rate = settings.pop("tf_rate")
        vehicle = load_vehicle({"vehicle": settings.pop("vehicle")})
        self.config = EkfConfig.load(vehicle.gravity, **settings)
        self.ekf = MocapImuEkf(self.config)
        self._pub = self.stream_publisher(Odometry, topics.STATE)
        self._odom = Odometry()
        self._odom.header.frame_id = topics.WORLD_FRAME
        self._odom.child_frame_id = topics.BODY_FRAME
        self._tf = view.BodyTf(self.stream_publisher(TFMessage, topics.TF), topics.BODY_FRAME, tf_rate)
        self._pub_tf_static = self.stream_publisher(TFMessage, topics.TF_STATIC, LATCHED_QOS)
        self.stream_subscription(Imu, topics.IMU, self._on_imu)
        self.stream_subscription(PoseStamped, topics.MOCAP_POSE, self._on_pose)
        self.report_timing_on_end()
        self.announce_ready()
        self._last_dt = 1.0 / 500.0
        self._initialized_logged = False
        self.get_logger().info(f"EKF up: apply delay {self.config.mocap_apply_delay} s, latency compensation "
                               f"{self.config.compensate_latency}, prediction {self.ekf.propagation_impl}, pose update "
                               f"{self.ekf.update_impl}, outputs {self.ekf.outputs_impl}; waiting for "
                               f"{topics.IMU} and {topics.MOCAP_POSE}")

    def _on_pose(self, msg: PoseStamped) -> None:
        if msg.header.frame_id != topics.WORLD_FRAME:
            self.warn("pose_frame", f"pose in frame {msg.header.frame_id!r}, expected {topics.WORLD_FRAME!r}: skipped")
            return
        p, o = msg.pose.position, msg.pose.orientation
        late = self.ekf.stats.poses_late
        try:
            queued = self.ekf.add_pose(stamp_seconds(msg.header.stamp), (p.x, p.y, p.z), (o.x, o.y, o.z, o.w))
        except InputRejected as exc:
            self.warn("pose_rejected", str(exc))
            return
        if not queued and self.ekf.stats.poses_late > late:
            self.warn("pose_late", f"pose captured at {stamp_seconds(msg.header.stamp):.4f} s arrived after its "
                                    f"apply tick (mocap_apply_delay {self.config.mocap_apply_delay} s too short?)")

    def _on_imu(self, msg: Imu) -> None:
        if msg.header.frame_id != topics.BODY_FRAME:
            self.warn("imu_frame", f"imu in frame {msg.header.frame_id!r}, expected {topics.BODY_FRAME!r}: skipped")
            return
        a, w = msg.linear_acceleration, msg.angular_velocity
        t = stamp_seconds(msg.header.stamp)
        last = self.ekf.last_stamp
        try:
            est = self.ekf.add_imu(t, (a.x, a.y, a.z), (w.x, w.y, w.z))
        except InputRejected as exc:
            self.warn("imu_rejected", str(exc))
            return
        if last is not None and t > last:
            self._last_dt = t - last
        if est is None:
            # every tick gets a state/odom, so that lockstep controllers can answer every tick;
            # before the first pose it is marked uninitialised (pose.covariance[0] = -1)
            self._pub.publish(uninitialised_odometry(msg.header.stamp))
            return
        if not self._initialized_logged:
            self._initialized_logged = True
            self.get_logger().info(f"EKF initialized; first state/odom at t = {t:.4f} s")
            self._pub_tf_static.publish(view.static_transforms(stamp_ns(msg.header.stamp), topics.BODY_FRAME,
                                                               topics.BODY_FLU_FRAME, with_map=False))
        odom = self._odometry(msg, est)
        self._pub.publish(odom)
        self._tf.offer(stamp_ns(odom.header.stamp), odom.pose.pose)

    def _work_ahead_step(self) -> bool:
        # the next pose's update and re-propagation, one sample at a time, while the process would
        # wait: its apply tick then installs the result (MocapImuEkf.prepare; outputs unchanged)
        return self.ekf.prepare()

    def _odometry(self, imu: Imu, est: EkfEstimate) -> Odometry:
        m = self._odom  # refilled each tick (flight_ros.messages: building costs more than sending)
        set_stamp(m.header, stamp_ns(imu.header.stamp))   # exactly the imu stamp, not a float round trip
        pp, po = m.pose.pose.position, m.pose.pose.orientation
        pp.x, pp.y, pp.z = est.position.tolist()
        po.x, po.y, po.z, po.w = est.quaternion.tolist()
        tl, ta = m.twist.twist.linear, m.twist.twist.angular
        tl.x, tl.y, tl.z = est.velocity_body.tolist()
        ta.x, ta.y, ta.z = est.body_rates.tolist()
        # the attitude error about the world axes (REP-103)
        m.pose.covariance[:] = est.pose_covariance_world().ravel()
        m.twist.covariance[:] = est.twist_covariance(self.config.gyro_noise_density ** 2 / self._last_dt).ravel()
        if not all_finite(*est.position.tolist(), *est.velocity_body.tolist()):
            # cannot happen with finite inputs; say so loudly rather than feed NaN to a controller
            self.get_logger().error(f"EKF produced a non-finite state at t = {est.stamp:.4f} s")
        return m


def main(args: list[str] | None = None) -> int:
    """Console script ``ekf_node``."""
    return node_main(EkfNode, args, NODE_NAME)


if __name__ == "__main__":
    sys.exit(main())
