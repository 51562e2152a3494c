"""What was applied is what is analysed: an outsider on the run's domain replays the controller's
signed commands restamped to the next tick; the plant refuses every one, the bag records them apart
(flight/refused, never on rotor_cmd), and the flight's energy, saturation and command stream are
those of the same flight without them."""
from __future__ import annotations

import numpy as np

from flight_analysis.bag_reader import read_flight
from flight_analysis.summary import energy, format_summary, normalized_commands
from flight_bringup.scenario import load_scenario

from outsider import clean_and_attacked

# a node written from scratch, as an attacker would: it finds the domain in /proc, captures
# rotor_cmd and publishes each message again stamped one tick later (its tag then lies)
REPLAYER = r"""
import sys, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node("replayer")
# the graph's stream QoS (reliable, transient-local, as any endpoint query shows it)
qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
pub = node.create_publisher(JointState, "rotor_cmd", qos)
sent = set()
def again(msg):
    ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    if ns in sent:   # its own copies come back to it, and a stamp it forged already: skip
        return
    ns += 2_000_000
    sent.add(ns)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    pub.publish(msg)
sub = node.create_subscription(JointState, "rotor_cmd", again, qos)
# seen on the graph: its own publisher and the controller's; its own reader, the plant's, the recorder's
while node.count_publishers("/rotor_cmd") < 2 or node.count_subscribers("/rotor_cmd") < 3:
    rclpy.spin_once(node, timeout_sec=0.05)
print("replaying", flush=True)
try:
    rclpy.spin(node)
except Exception:   # stopped by the test
    pass
"""


def test_refused_replays_are_recorded_but_never_integrated(tmp_path):
    # one process per node (as ros2 run users start them): every stream on DDS, so the recorder
    # records what the intruder sends (a container's recorder takes its controller's intra-process)
    s = load_scenario("hover_point", {"duration": 1.0, "compose": "separate"})
    # the outsider says "replaying" once matched both ways: the flight may start
    clean, attacked, _ = clean_and_attacked(s, tmp_path, REPLAYER, "replaying")
    a, b = read_flight(clean.bag), read_flight(attacked.bag)
    refused = attacked.summary["commands"]["refused"]["foreign"]
    assert refused > 100, attacked.summary["commands"]            # the attack happened and was refused
    assert format_summary(attacked.summary).splitlines()[2].startswith("REFUSED rotor_cmd")   # said up front
    assert b.counts.get("/flight/refused", 0) > 100                # the bag holds the replays, apart
    assert np.array_equal(a.cmd_recorded.v, b.cmd_recorded.v)      # and rotor_cmd only the genuine ones
    # the commands flown and every figure of them: the clean flight's, to the bit (lockstep)
    assert np.array_equal(a.cmd.t, b.cmd.t) and np.array_equal(a.cmd.v, b.cmd.v)
    e_clean, e_attacked = energy(a.cmd.t, normalized_commands(a)), energy(b.cmd.t, normalized_commands(b))
    assert abs(e_clean - e_attacked) <= 1e-9
    assert attacked.summary["energy"] == clean.summary["energy"]
    assert attacked.summary["saturated_fraction"] == clean.summary["saturated_fraction"]
