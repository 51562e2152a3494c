"""``recorder``: writes every topic of the run to a rosbag2 bag (MCAP by default).

Messages are taken raw (serialized CDR, never deserialized) and stamped with the sim clock at
reception. The bag is crash-safe (see bag_writer). The recorder stops by itself once the plant's
``end`` event has arrived and no message has come for ``drain_seconds``, or on SIGINT/SIGTERM.
"""
from __future__ import annotations

import importlib
import json
import time

import rclpy
from rclpy.node import Node
from std_msgs.msg import String

from quad_model import topics
from quad_sim import ros_io

from .bag_writer import SegmentedBagWriter


def _msg_class(msgtype: str):
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _bag_qos(profile) -> "object":
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, profile.depth,
               QosReliability.RELIABLE if profile.reliability == ros_io.ReliabilityPolicy.RELIABLE
               else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if profile.durability == ros_io.DurabilityPolicy.TRANSIENT_LOCAL
               else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


class RecorderNode(Node):
    def __init__(self):
        super().__init__("recorder")
        d = self.declare_parameter
        path = d("bag_path", "bags/flight").value
        storage = d("storage", "mcap").value
        names = list(d("topics", [t for t in topics.TYPES]).value)
        self.drain = d("drain_seconds", 0.5).value
        self.stop_on_end = d("stop_on_end", True).value
        self.bag = SegmentedBagWriter(path, storage, d("segment_seconds", 1.0).value)
        self.end_seen_at: float | None = None
        self.last_msg_at = time.monotonic()
        for name in names:
            if name not in topics.TYPES:
                raise ValueError(f"recorder: no known type for topic {name!r}; known: {sorted(topics.TYPES)}")
            msgtype = topics.TYPES[name]
            qos = ros_io.LATCHED_QOS if name == topics.EVENTS else ros_io.STREAM_QOS
            resolved = self.resolve_topic_name(name)
            self.bag.add_topic(resolved, msgtype, [_bag_qos(qos)])
            self.create_subscription(_msg_class(msgtype), name, self._writer_for(resolved), qos, raw=True)
        if self.stop_on_end:
            self.create_subscription(String, topics.EVENTS, self._on_event, ros_io.LATCHED_QOS)
        ros_io.announce_ready_when_matched(self)

    def _writer_for(self, topic: str):
        def write(data: bytes) -> None:
            self.bag.write(topic, self.get_clock().now().nanoseconds, data)
            self.last_msg_at = time.monotonic()
        return write

    def _on_event(self, msg: String) -> None:
        try:
            if json.loads(msg.data).get("event") == "end" and self.end_seen_at is None:
                self.end_seen_at = time.monotonic()
        except json.JSONDecodeError:
            pass

    def run(self, executor) -> None:
        try:
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
                # after the end event, stop once the streams have been quiet for drain seconds
                if self.end_seen_at is not None and time.monotonic() - self.last_msg_at > self.drain:
                    break
        finally:
            self.bag.close()
            self.get_logger().info(f"bag {self.bag.path}: {self.bag.message_count} messages")


def main(args=None) -> int:
    return ros_io.node_main("recorder", RecorderNode, (ValueError, FileExistsError), args)


if __name__ == "__main__":
    raise SystemExit(main())
