"""``example_controller``: the template's controller node. state/odom -> rotor_cmd, each tick.

A thin shell around ``law.HoverLaw``: ``LockstepController`` (flight_ros.controller) joins the
inputs of each tick by stamp, answers every tick once (hover trim before the estimator has an
estimate, the failsafe when an input stops), signs the command with the run's key and publishes
the viewers' markers; this class turns a tick's state into rotor speeds.
"""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PointStamped

from flight_ros import view
from flight_ros.container import node_main
from flight_ros.controller import LockstepController
from flight_ros.messages import set_stamp
from flight_ros.params import Param
from quad_model import topics

from .law import HoverLaw


class ExampleNode(LockstepController):
    PARAMETERS = {
        "target": Param([0.0, 0.0, -1.5], "m, NED: the point to hold"),
        "yaw": Param(0.0, "rad, the heading to hold"),
        "rotor_limits": Param("hover", "the vehicle's rotor limits to command within (hover / waypoint)"),
    }
    # what it publishes beyond every controller's rotor_cmd, markers and events, and what it reads:
    # the bring-up wires the graph from these (a stream read here brings the node that publishes it)
    PUBLISHES = (*LockstepController.PUBLISHES, "example_controller/target")
    SUBSCRIBES = (topics.STATE,)
    # a topic of its own, outside quad_model.topics: its type, so that the recorder records it
    TYPES = {"example_controller/target": "geometry_msgs/msg/PointStamped"}

    def __init__(self):
        super().__init__("example_controller", ())   # inputs joined per tick besides the state: none
        P = self.params
        target = list(P["target"])
        if len(target) != 3 or not all(math.isfinite(v) for v in target):
            raise ValueError(f"parameter target must be three finite numbers, got {target}")
        self.law = HoverLaw(self.p, self.p.limits(P["rotor_limits"]), target, float(P["yaw"]))
        self.pub_target = self.stream_publisher(PointStamped, "example_controller/target")
        self.target_sent = False
        self.announce_ready()

    def _try(self, ns: int) -> None:
        if not self.join.complete(ns):
            return
        x = self.join.get(ns)["state"]
        if not np.all(np.isfinite(x)):
            self._failsafe(ns, "non-finite state")
            return
        self._clear_failsafe(ns)
        self._publish(ns, self.law.command(x))
        if not self.target_sent:   # once, with the first command computed (every reader is up by then)
            self.target_sent = True
            m = PointStamped()
            set_stamp(m.header, ns)
            m.header.frame_id = topics.WORLD_FRAME
            m.point.x, m.point.y, m.point.z = map(float, self.law.target)
            self.pub_target.publish(m)

    def markers(self, ns: int):
        """The point it holds."""
        return view.waypoint_markers(ns, self.law.target[None, :], closed=False, name="target")


def main(args=None) -> int:
    return node_main(ExampleNode, args, "example_controller")


if __name__ == "__main__":
    raise SystemExit(main())
