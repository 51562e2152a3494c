"""``replay``: play a recorded bag back onto the graph, with /clock, so that a recorded flight
drives the estimators or a controller again.

    replay --ros-args -p bag:=bags/hover -p topics:="['imu', 'optitrack/pose']" -p rate:=1.0

Messages go out raw (the recorded CDR bytes), in bag order, paced by their recorded sim time
divided by ``rate`` (0 = as fast as the subscribers keep up: it waits until each topic's
subscribers have matched, then publishes without pacing). /clock is published from the bag's
timestamps when it is not among the replayed topics.

A damaged bag (a segment missing, cut short, or a chunk failing its checksum) is played around
the damage (flight_analysis.bag_reader.raw_messages): one warning line per loss names the segment
and the time span lost, and the process exits 3 instead of 0.
"""
from __future__ import annotations

import time

import rclpy
from rclpy.duration import Duration
from rosgraph_msgs.msg import Clock

from flight_analysis.bag_reader import bag_topics, raw_messages

from flight_ros.container import node_main
from flight_ros.messages import to_stamp
from flight_ros.node import FlightNode
from flight_ros.params import Param
from flight_ros.qos import STREAM_QOS, qos_for
from quad_model import topics

from .recorder_node import msg_class


class ReplayNode(FlightNode):
    """Publishes with plain DDS publishers (raw bytes), also when composed."""

    PARAMETERS = {
        "bag": Param("", "the rosbag2 directory to play (required)"),
        "topics": Param([""], "topics to play; ['']: every topic of the bag but /clock"),
        "rate": Param(1.0, "playback speed (x recorded sim time); 0: as fast as the subscribers take it"),
        "wait_for_subscribers": Param(1, "subscribers each played topic must have before playing starts"),
        "wait_timeout": Param(10.0, "s to wait for them; then it plays anyway"),
    }
    PUBLISHES = ("(the bag's topics)", topics.CLOCK)

    def __init__(self):
        super().__init__("replay")
        P = self.params
        self.bag = P["bag"]
        if not self.bag:
            raise ValueError("parameter 'bag' (a rosbag2 directory) is required: replay --ros-args -p bag:=DIR")
        wanted = [t.strip("/") for t in P["topics"] if t]
        self.rate = float(P["rate"])
        self.wait_for = int(P["wait_for_subscribers"])
        self.wait_timeout = float(P["wait_timeout"])
        available = {t.strip("/"): (t, msgtype, n) for t, (msgtype, n) in bag_topics(self.bag).items()}
        names = wanted or [t for t in available if t != topics.CLOCK.strip("/")]
        missing = [t for t in names if t not in available]
        if missing:
            raise ValueError(f"bag {self.bag} has no topic(s) {missing}; it has {sorted(available)}")
        self.conns = [available[t] for t in names]   # (recorded topic name, msgtype, messages)
        self.pubs = {}
        for topic, msgtype, _ in self.conns:
            self.pubs[topic] = self.create_publisher(msg_class(msgtype), topic.strip("/"), qos_for(topic))
        self.clock_pub = None if topics.CLOCK.strip("/") in names else \
            self.create_publisher(Clock, topics.CLOCK, STREAM_QOS)
        self.count = 0

    def run(self, spinner) -> None:
        self.get_logger().info(f"replaying {len(self.pubs)} topics of {self.bag} at rate {self.rate:g}; waiting up to "
                               f"{self.wait_timeout:g} s for {self.wait_for} subscriber(s) on each of "
                               f"{', '.join(c[0] for c in self.conns)}")
        deadline = time.monotonic() + self.wait_timeout
        while rclpy.ok() and time.monotonic() < deadline and \
                any(p.get_subscription_count() < self.wait_for for p in self.pubs.values()):
            spinner.spin_once(0.05)
        wall0, t0 = time.monotonic(), None
        last_clock = -1
        total = sum(c[2] for c in self.conns)
        next_report = 0.1
        gaps: list[dict] = []
        for topic, _, t_ns, raw in raw_messages(self.bag, set(self.pubs), gaps):
            if not rclpy.ok():
                break
            if total and self.count >= next_report * total:  # progress, a line per 10 %
                self.get_logger().info(f"replayed {self.count} of {total} messages ({100 * next_report:.0f} %)")
                next_report += 0.1
            t0 = t_ns if t0 is None else t0
            if self.rate > 0:
                delay = wall0 + (t_ns - t0) * 1e-9 / self.rate - time.monotonic()
                if delay > 0:
                    spinner.spin_once(delay)
            if self.clock_pub is not None and t_ns > last_clock:
                self.clock_pub.publish(Clock(clock=to_stamp(t_ns)))
                last_clock = t_ns
            self.pubs[topic].publish(raw)  # raw CDR bytes: rclpy publishes them as they are
            self.count += 1
        for g in gaps:
            lost = "" if g["messages_lost"] is None else f", {g['messages_lost']} messages lost"
            self.get_logger().warning(f"bag {self.bag} damaged: {g['why']}; nothing replayed from "
                                      f"{g['from_s']:.3f} to {g['to_s']:.3f} s{lost}")
        self.exit_code = 3 if gaps else 0
        self.get_logger().info(f"replayed {self.count} of {total} messages from {self.bag}"
                               + (f" (damaged bag: {len(gaps)} gap(s) above)" if gaps else ""))
        # a process that ends loses what its subscribers have not yet taken: stay until every
        # reliable reader has acknowledged everything (a loaded subscriber can lag by seconds)
        pubs = [*self.pubs.values(), *([self.clock_pub] if self.clock_pub else [])]
        end = time.monotonic() + self.wait_timeout
        while rclpy.ok() and not all(p.wait_for_all_acked(Duration(seconds=0)) for p in pubs):
            if time.monotonic() > end:
                self.get_logger().warning(f"subscribers had not acknowledged every message {self.wait_timeout:g} s "
                                          f"after the last one; ending anyway")
                break
            spinner.spin_once(0.05)


def main(args=None) -> int:
    return node_main(ReplayNode, args, "replay")


if __name__ == "__main__":
    raise SystemExit(main())
