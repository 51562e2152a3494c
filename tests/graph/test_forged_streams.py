"""Every stream of the tick chain is the run's: an outsider on the domain (plain rclpy, none of the
project's helpers; it finds the domain in /proc, has no key, since none is left where it could
read one) forges and replays the streams a node acts on, and the flight flies as without it, bit
for bit in lockstep: the same commands applied, the same state/odom, the same end. What it sent
is refused at the gates (guard.StreamGate), counted per topic and reason, kept apart in the bag
and named in the summary's first lines.

The attacks: unsigned state/odom (the vehicle "1 m low"), imu and optitrack/pose for the coming
ticks; a genuine rotor_speeds with one byte changed (bad tag); a genuine state/odom replayed as
it was (replay) and restamped to the next tick (bad tag); a genuine rotor_cmd with two joint
names swapped (bad tag); a command and an odometry signed with a key of its own (bad tag); a
/clock 5 s ahead (never confirmed by a signed plant message: off-tick) and a genuine /clock
again (replay); and a flood of unsigned
imu at ten times the tick rate."""
from __future__ import annotations

import numpy as np
import pytest

from flight_analysis.bag_reader import read_flight
from flight_analysis.summary import format_summary
from flight_bringup.scenario import load_scenario

from outsider import clean_and_attacked

INTRUDER = r"""
import hashlib, os, struct, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu, JointState
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from builtin_interfaces.msg import Time
rclpy.init()
node = rclpy.create_node("intruder")
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)   # what the run's readers ask for
types = {"state/odom": Odometry, "rotor_speeds": JointState, "rotor_cmd": JointState, "imu": Imu,
         "optitrack/pose": PoseStamped, "clock": Clock}
got = {t: [] for t in types}
for t, T in types.items():
    node.create_subscription(T, "/" + t, lambda d, t=t: got[t].append(d), qos, raw=True)
pub = {t: node.create_publisher(T, "/" + t, qos) for t, T in types.items()}
while any(node.count_publishers("/" + t) < 2 for t in ("state/odom", "imu", "rotor_cmd")):   # the run's and its own
    rclpy.spin_once(node, timeout_sec=0.05)
# and until every reader of the run has matched these writers (for 0.5 s): what is sent then reaches
# all of them (discovery takes 0.07 s or ~2.6 s at random), so each forgery is counted where it lands
since, t_wait = None, time.time()
while time.time() - t_wait < 20:
    rclpy.spin_once(node, timeout_sec=0.05)
    if all(pub[t].get_subscription_count() >= node.count_subscribers("/" + t) - 1 for t in types):
        since = since or time.time()
        if time.time() - since > 0.5:
            break
    else:
        since = None
print("ready", flush=True)
t0 = time.time()
while len(got["state/odom"]) < 150 and time.time() - t0 < 60:   # the flight is on (0.3 s of it)
    rclpy.spin_once(node, timeout_sec=0.01)

def stamp_of(raw):
    sec, nsec = struct.unpack_from("<iI", raw, 4)
    return sec * 10**9 + nsec

def stamp(ns):
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)

def send(topic, data):
    pub[topic].publish(data)

now = stamp_of(got["state/odom"][-1])
sent = 0
for k in range(1, 21):   # unsigned lies for the coming ticks (2 ms apart)
    ns = now + k * 2_000_000
    o = Odometry(); o.header.stamp = stamp(ns); o.header.frame_id = "map_ned"; o.child_frame_id = "base_link_frd"
    o.pose.pose.position.z = -0.5; o.pose.pose.orientation.w = 1.0   # 1 m lower than the -1.5 m it holds
    send("state/odom", serialize_message(o))
    i = Imu(); i.header.stamp = stamp(ns); i.linear_acceleration.z = -30.0
    send("imu", serialize_message(i))
    p = PoseStamped(); p.header.stamp = stamp(ns); p.pose.position.z = -0.5; p.pose.orientation.w = 1.0
    send("optitrack/pose", serialize_message(p))
    sent += 3
bad = bytearray(got["rotor_speeds"][-1]); bad[60] ^= 0x40          # a genuine message, one byte changed
send("rotor_speeds", bytes(bad))
send("state/odom", got["state/odom"][-1])                            # replayed as it was
re = bytearray(got["state/odom"][-1]); struct.pack_into("<iI", re, 4, *divmod(now + 2_000_000, 10**9))
send("state/odom", bytes(re))                                        # restamped to the next tick
cmd = got["rotor_cmd"][-1]
i1, i2 = cmd.index(b"rotor_1"), cmd.index(b"rotor_2")
sw = bytearray(cmd); sw[i1:i1 + 7], sw[i2:i2 + 7] = b"rotor_2", b"rotor_1"
send("rotor_cmd", bytes(sw))                                         # joint names permuted
own = os.urandom(16)                                                 # signed with a key of its own
for topic, raw in (("rotor_cmd", cmd), ("state/odom", got["state/odom"][-1])):
    n = len(raw) - 16
    send(topic, raw[:n] + hashlib.blake2b(raw[:n], key=own, digest_size=16).digest())
c = Clock(); c.clock = stamp(now + 5 * 10**9)
send("clock", serialize_message(c))                                  # 5 s ahead
send("clock", got["clock"][-1])                                      # a genuine /clock again
sent += 8
flood = serialize_message(Imu())
t1 = time.perf_counter()
# 400 at 2000 a second (4x the ticks): within the readers' depth-1000 queues even while one stalls
# (a bigger flood overflows a stalled reader's keep-last queue and costs genuine messages too: a
# denial of service, not an injection; docs/security.md, "Not covered")
for k in range(400):
    send("imu", flood)
    while time.perf_counter() < t1 + (k + 1) / 2000:
        pass
print("sent", sent + 400, flush=True)
try:
    rclpy.spin(node)
except Exception:
    pass
"""


@pytest.mark.parametrize("compose", ["separate", "all"])
def test_forged_streams_change_nothing_and_are_counted(tmp_path, compose):
    # one process per node (as ros2 run users start them), and composed (the default): there the
    # streams between the nodes never touch DDS, and the plant's DDS watch counts foreign commands
    # the flood on a loaded 2-core machine can hold a tick past the controller's 0.5 s input
    # watchdog, whose failsafe would change the commands for a reason other than a forgery: a longer
    # watchdog keeps the comparison about what the gates let through
    s = load_scenario("hover_point", {"duration": 1.5, "compose": compose, "record": {"refused_kept": 100},
                                      "controller": {"params": {"input_timeout": 5.0}}})
    clean, attacked, said = clean_and_attacked(s, tmp_path, INTRUDER, "ready")
    assert said == "sent 468"
    a, b = clean.summary, attacked.summary
    assert b["end"] == a["end"] == "duration" and b["timing"]["ticks"] == a["timing"]["ticks"]
    assert a["failsafes"] == b["failsafes"] == 0, (a["failsafes"], b["failsafes"])
    fa, fb = (read_flight(r.bag, only={"cmd", "state"}) for r in (clean, attacked))
    assert np.array_equal(fa.cmd.v, fb.cmd.v) and np.array_equal(fa.cmd.t, fb.cmd.t)
    assert np.array_equal(fa.state.v, fb.state.v) and np.array_equal(fa.state.t, fb.state.t)
    ends = [[e.get(k) for k in ("t", "ticks", "reason")] for f in (fa, fb) for e in f.events if e.get("event") == "end"]
    assert ends[0] == ends[1]
    assert not a["streams_refused"], a["streams_refused"]
    r = {t: e["reasons"] for t, e in b["streams_refused"].items()}
    if compose == "all":   # nothing reached the nodes; the plant counted both forged commands
        assert r == {"/rotor_cmd": {"bad tag": 2}}, r
        assert b["commands"]["refused"]["foreign"] == 2
        return
    assert r["/state/odom"].get("unsigned") == 20 and r["/state/odom"].get("replay") == 1, r
    assert r["/state/odom"].get("bad tag") == 2, r                  # restamped, own key
    assert r["/imu"].get("unsigned") == 420 and r["/optitrack/pose"].get("unsigned") == 20, r
    assert r["/rotor_speeds"].get("bad tag") == 1 and r["/rotor_cmd"].get("bad tag") == 2, r
    assert r["/clock"] == {"off-tick": 1, "replay": 1}, r
    assert "ekf" in b["streams_refused"]["/imu"]["by"] and "plant" in b["streams_refused"]["/rotor_cmd"]["by"]
    assert b["commands"]["refused"]["foreign"] == 2                 # the plant's own count of commands
    kept = fb.counts.get("/flight/refused")
    assert kept == 100 + 20 + 23 + 1 + 2 + 2, kept                  # the flood (420) counted, its first 100 kept
    head = format_summary(b).splitlines()[:10]
    assert any(ln.startswith("REFUSED /state/odom: 20 unsigned") for ln in head), head
