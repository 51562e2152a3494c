"""flight/events is the run's: an outsider on the domain who publishes a forged end, a forged node
death, a bad tag, and replays of the run's own genuine events changes nothing of the flight (the
same ticks, end and commands as without it, bit for bit in lockstep); the recorder keeps the
refused messages apart and the summary counts them."""
from __future__ import annotations

import numpy as np
import pytest

from flight_analysis.bag_reader import read_flight
from flight_analysis.summary import format_summary
from flight_bringup.scenario import load_scenario

from outsider import clean_and_attacked

# written from scratch, as an attacker would: it finds the domain in /proc, captures the run's
# events (latched: it gets the history), and once the flight is on sends its forgeries
FORGER = r"""
import json, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("forger")
qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
pub = node.create_publisher(String, "flight/events", qos)
captured = []
node.create_subscription(String, "flight/events", lambda m: captured.append(m.data), qos)
while node.count_subscribers("/flight/events") < 4:   # its own, the plant's, the recorder's, the launcher's
    rclpy.spin_once(node, timeout_sec=0.05)
print("ready", flush=True)
t0 = time.time()
while not any('"start"' in c for c in captured) and time.time() - t0 < 30:
    rclpy.spin_once(node, timeout_sec=0.01)
for _ in range(20):
    rclpy.spin_once(node, timeout_sec=0.01)
start = next(c for c in captured if '"start"' in c)
forged = [json.dumps({"event": "end", "t": 0.4, "reason": "duration", "ticks": 200}),                   # unsigned
          json.dumps({"event": "node_died", "t": 0.4, "node": "ekf", "policy": "respawn"}),            # unsigned
          start[:-3] + 'ff"}',                                                                          # bad tag
          start, start]                                                                                # replays
for data in forged:
    pub.publish(String(data=data))
    rclpy.spin_once(node, timeout_sec=0.02)
print("sent", len(forged), flush=True)
try:
    rclpy.spin(node)
except Exception:
    pass
"""


@pytest.mark.parametrize("compose", ["all", "separate"])
def test_forged_and_replayed_events_change_nothing_and_are_counted(tmp_path, compose):
    # composed (events go over DDS there too) and one process per node, as ros2 run users start them
    s = load_scenario("hover_point", {"duration": 2.0, "compose": compose})
    clean, attacked, said = clean_and_attacked(s, tmp_path, FORGER, "ready")
    assert said == "sent 5"
    a, b = clean.summary, attacked.summary
    assert b["end"] == "duration" and b["sim_time_s"] == a["sim_time_s"] == 2.0
    assert b["timing"]["ticks"] == a["timing"]["ticks"] == 1000
    assert b["wall_s"] < 30   # no stall waiting for a respawn that never comes
    fa, fb = read_flight(clean.bag, only={"cmd"}), read_flight(attacked.bag, only={"cmd"})
    assert np.array_equal(fa.cmd.v, fb.cmd.v)
    assert [e for e in fb.events if e.get("event") in ("end", "node_died")] == \
        [e for e in fb.events if e.get("event") == "end" and e.get("src") == "plant"]
    refused = b["events_refused"]
    assert refused.get("unsigned") == 2 and refused.get("bad tag") == 1 and refused.get("replay") == 2, refused
    assert fb.counts.get("/flight/events_refused") == 5
    head = format_summary(b).splitlines()[:4]   # said in the first lines of the summary
    assert any(ln.startswith("REFUSED flight/events") and "2 unsigned" in ln for ln in head), head
