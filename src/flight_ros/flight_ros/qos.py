"""The QoS profiles of the graph: the one place they are chosen."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Streams: reliable, deep enough (2 s at 500 Hz) that a stalled reader (the recorder under
# load) never loses a message, and transient-local so that what was published before a pair
# of nodes matched (discovery takes 0.07 s or ~2.6 s at random) still arrives: a lockstep
# start never loses its first ticks.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Latched: a late joiner still gets the start signal and the events.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def qos_for(topic: str) -> QoSProfile:
    """The QoS the recorder and replay use for a topic (name with or without its leading /):
    latched for the events and the other latched topics (topics.LATCHED), the stream QoS for the rest."""
    from quad_model import topics

    name = topic.strip("/")
    return LATCHED_QOS if any(name == t.strip("/") for t in topics.LATCHED) else STREAM_QOS


def bag_qos(profile: QoSProfile):
    """An rclpy QoS profile -> the rosbags Qos that a bag records as the offered profile."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, profile.depth,
               QosReliability.RELIABLE if profile.reliability == ReliabilityPolicy.RELIABLE
               else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
               else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)
