"""``mock_optitrack``: optitrack/pose from ground_truth/odom at a capture rate, with latency,
noise and dropouts (the same core the plant can host inline, see plant_node)."""
from __future__ import annotations

import numpy as np
from rclpy.node import Node

from quad_model import topics
from quad_model.frames import quat_to_euler

from . import ros_io
from .disturbances import ConfigError
from .mocap import MocapCore
from .plant_node import declare_mocap_parameters


class MockOptitrackNode(Node):
    def __init__(self):
        super().__init__("mock_optitrack")
        seed = self.declare_parameter("seed", 0).value
        self.core = MocapCore(declare_mocap_parameters(self), np.random.default_rng([seed, 2]))
        self.pub = self.create_publisher(ros_io.PoseStamped, topics.MOCAP_POSE, ros_io.STREAM_QOS)
        self.create_subscription(ros_io.Odometry, topics.GROUND_TRUTH, self._on_truth, ros_io.STREAM_QOS)
        ros_io.announce_ready_when_matched(self)

    def _on_truth(self, msg) -> None:
        t = ros_io.stamp_ns(msg.header.stamp) * 1e-9
        p = msg.pose.pose.position
        o = msg.pose.pose.orientation
        euler = quat_to_euler(np.array([o.x, o.y, o.z, o.w]))
        for pose in self.core.tick(t, np.array([p.x, p.y, p.z]), euler):
            self.pub.publish(ros_io.pose_msg(int(round(pose.stamp * 1e9)), pose.position, pose.quaternion))


def main(args=None) -> int:
    return ros_io.node_main("mock_optitrack", MockOptitrackNode, (ConfigError,), args)


if __name__ == "__main__":
    raise SystemExit(main())
