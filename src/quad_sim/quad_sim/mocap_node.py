"""``mock_optitrack``: optitrack/pose from ground_truth/odom at a capture rate, with latency,
noise and dropouts (the same core the plant can host inline, see plant_node)."""
from __future__ import annotations

import numpy as np
from flight_ros import messages as msgs
from flight_ros.container import node_main
from flight_ros.node import FlightNode
from flight_ros.params import Param
from quad_model import topics
from quad_model.frames import quat_to_euler

from .mocap import MocapCore
from .plant_node import MOCAP_PARAMETERS, SCHEMA_CHECKED, mocap_config


class MockOptitrackNode(FlightNode):
    PARAMETERS = {"seed": Param(0, "seed of the mocap noise and drops"), **MOCAP_PARAMETERS,
                  "schema_checked": SCHEMA_CHECKED}
    PUBLISHES = (topics.MOCAP_POSE,)
    SUBSCRIBES = (topics.GROUND_TRUTH,)

    def __init__(self):
        super().__init__("mock_optitrack")
        self.core = MocapCore(mocap_config(self.params), np.random.default_rng([self.params["seed"], 2]))
        self.pub = self.stream_publisher(msgs.PoseStamped, topics.MOCAP_POSE)
        self.stream_subscription(msgs.Odometry, topics.GROUND_TRUTH, self._on_truth)
        self.report_timing_on_end()
        self.announce_ready()
        self.get_logger().info(f"mock OptiTrack up: {self.core.cfg.rate:g} Hz, waiting for {topics.GROUND_TRUTH}")

    def _on_truth(self, msg) -> None:
        t = msgs.stamp_ns(msg.header.stamp) * 1e-9
        p = msg.pose.pose.position
        o = msg.pose.pose.orientation
        euler = quat_to_euler(np.array([o.x, o.y, o.z, o.w]))
        for pose in self.core.tick(t, np.array([p.x, p.y, p.z]), euler):
            self.pub.publish(msgs.pose_msg(int(round(pose.stamp * 1e9)), pose.position, pose.quaternion))


def main(args=None) -> int:
    return node_main(MockOptitrackNode, args, "mock_optitrack")


if __name__ == "__main__":
    raise SystemExit(main())
