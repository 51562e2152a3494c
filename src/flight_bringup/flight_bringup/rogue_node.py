"""``rogue_commander``: a fault for tests and the reliability report, not part of a flight stack.

Another node on the run's domain publishing full-throttle rotor_cmd (every rotor at ``rpm``,
default the plant's maximum) for each tick it sees on /clock between ``at`` and ``at +
duration`` (sim s), stamped with that tick, as a confused or hostile second controller would.
With ``signed`` its commands carry the run's stream tag (guard.StreamSigner) under its own name,
as a second controller of the run would: the plant's gate refuses them as 'unknown sender'
(rotor_cmd's one sender is the run's controller).
The plant must refuse every one (``quad_model.guard``). It announces itself with a ``fault``
event on flight/events when it starts, and says how many it sent with a ``fault_end`` event
once it sees the first tick past its window.
"""
from __future__ import annotations

import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from flight_ros.container import node_main
from flight_ros.messages import rotor_msg, stamp_ns
from flight_ros.node import FlightNode, SignedPublisher
from flight_ros.params import Param
from flight_ros.qos import STREAM_QOS
from quad_model import load_params, topics


class RogueCommander(FlightNode):
    PARAMETERS = {
        "at": Param(0.0, "s (sim), first tick to command"),
        "duration": Param(1.0, "s (sim) of commands"),
        "rpm": Param(0.0, "rpm on every rotor; 0: the maximum of rotor_limits"),
        "rotor_limits": Param("hover", "rotor limits of bebop.yaml for the default rpm"),
        "signed": Param(False, "sign its commands with the run's stream tag, as itself"),
        "index": Param(-1, "its place in the scenario's faults list (for the fault event)"),
    }
    PUBLISHES = (topics.ROTOR_CMD, topics.EVENTS)
    SUBSCRIBES = (topics.CLOCK,)

    def __init__(self):
        super().__init__("rogue_commander")
        P = self.params
        rpm = P["rpm"] or load_params().limits(P["rotor_limits"]).w_max
        self.w = np.full(4, float(rpm))
        self.t0_ns, self.t1_ns = round(P["at"] * 1e9), round((P["at"] + P["duration"]) * 1e9)
        self.index = P["index"]
        self.signed = bool(P["signed"])
        self.sent = 0
        self.last_ns = -1
        self._msg = rotor_msg(0, self.w)
        self.pub = (SignedPublisher(self, JointState, topics.ROTOR_CMD, STREAM_QOS, self._event_key.hex())
                    if P["signed"] else self.create_publisher(JointState, topics.ROTOR_CMD, STREAM_QOS))
        self.declare_event_publisher()
        self.create_subscription(Clock, topics.CLOCK, self._on_clock, STREAM_QOS)
        self.announce_ready()
        self.get_logger().info(f"rogue: {rpm:g} rpm on rotor_cmd from t = {P['at']:g} s for {P['duration']:g} s"
                               + (" (signed, as itself)" if P["signed"] else ""))

    def _on_clock(self, msg: Clock) -> None:
        ns = stamp_ns(msg.clock)
        if ns >= self.t1_ns and self.sent >= 0:
            self.event("fault_end", ns * 1e-9, index=self.index, fault="rogue", sent=self.sent, by=self.get_name())
            self.sent = -1   # reported: done
        if not self.t0_ns <= ns < self.t1_ns or self.sent < 0 or ns <= self.last_ns:
            return  # outside the window, or a tick seen already (one command per tick)
        self.last_ns = ns
        if self.sent == 0:
            self.event("fault", ns * 1e-9, index=self.index, fault="rogue", at=self.t0_ns * 1e-9,
                       duration=(self.t1_ns - self.t0_ns) * 1e-9, rpm=float(self.w[0]), signed=self.signed,
                       by=self.get_name())
        self.pub.publish(rotor_msg(ns, self.w, self._msg))
        self.sent += 1


def main(args=None) -> int:
    return node_main(RogueCommander, args, "rogue_commander")


if __name__ == "__main__":
    raise SystemExit(main())
