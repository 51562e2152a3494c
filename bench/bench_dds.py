"""What one message costs between processes over DDS on this machine: the floor under `separate`.

Starts N subscriber processes (raw stream subscriptions with the graph's QoS, a callback that only
counts, spun as the node runner spins) and one publisher that sends an Odometry's CDR bytes at
~500 Hz, each process an rclpy node in a ROS domain of its own with the graph's Fast DDS profile.
Prints the publish call's wall time per message and each side's CPU per message (the
subscriber's counted from its first message to its last, so that start-up is left out).

Figures only; never pass/fail.
Run: .venv/bin/python bench/bench_dds.py [--messages 5000] [--subscribers 1,3]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

_PROFILE = Path(__file__).resolve().parents[1] / "src/flight_bringup/config/fastdds_profiles.xml"


def _subscriber(expect: int, timeout: float) -> None:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from flight_ros.qos import STREAM_QOS

    rclpy.init()
    node = Node(f"bench_sub_{os.getpid()}")
    count, first_cpu = [0], [0.0]

    def on_message(_data: bytes) -> None:
        if not count[0]:
            t = os.times()
            first_cpu[0] = t.user + t.system
        count[0] += 1

    node.create_subscription(Odometry, "bench_odom", on_message, STREAM_QOS, raw=True)
    ex = EventsExecutor()
    ex.add_node(node)
    t_end = time.monotonic() + timeout
    while count[0] < expect and time.monotonic() < t_end:
        ex.spin_once(0.1)
    t = os.times()
    per = (t.user + t.system - first_cpu[0]) / max(count[0] - 1, 1)
    print(f"{count[0]} {per * 1e6:.1f}", flush=True)
    node.destroy_node()
    rclpy.shutdown()


def _publisher(n_subs: int, messages: int, period: float) -> tuple[float, float]:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.serialization import serialize_message

    from flight_ros.qos import STREAM_QOS

    rclpy.init()
    node = Node("bench_pub")
    pub = node.create_publisher(Odometry, "bench_odom", STREAM_QOS)
    t_end = time.monotonic() + 30.0
    while pub.get_subscription_count() < n_subs:
        if time.monotonic() > t_end:
            raise SystemExit(f"bench_dds: only {pub.get_subscription_count()} of {n_subs} subscribers matched")
        time.sleep(0.05)
    time.sleep(0.5)
    data = serialize_message(Odometry())
    spent = 0.0
    t0 = os.times()
    for _ in range(messages):
        t = time.perf_counter()
        pub.publish(data)
        spent += time.perf_counter() - t
        time.sleep(period)
    t1 = os.times()
    cpu = (t1.user + t1.system - t0.user - t0.system) / messages
    node.destroy_node()
    rclpy.shutdown()
    return spent / messages, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=5000)
    ap.add_argument("--subscribers", default="1,3", help="comma-separated subscriber counts, one run each")
    ap.add_argument("--role", default="", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.role == "sub":
        _subscriber(a.messages, 60.0 + a.messages * 0.01)
        return
    if a.role.startswith("pub"):
        mean, cpu = _publisher(int(a.role[3:]), a.messages, 0.0015)
        print(f"{mean * 1e6:.1f} {cpu * 1e6:.1f}", flush=True)
        return
    from flight_bringup.launcher import DomainLease

    print(f"== DDS between processes: an Odometry ({a.messages} messages at ~500 Hz), reliable, "
          "transient-local, depth 1000")
    print(f"{'subscribers':>11} {'publish [us]':>13} {'publisher CPU [us/msg]':>23} {'subscriber CPU [us/msg]':>24}")
    for n in [int(x) for x in a.subscribers.split(",")]:
        lease = DomainLease()
        env = {**os.environ, "ROS_DOMAIN_ID": str(lease.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
               "FASTRTPS_DEFAULT_PROFILES_FILE": str(_PROFILE), "FASTDDS_DEFAULT_PROFILES_FILE": str(_PROFILE),
               "OPENBLAS_NUM_THREADS": "1"}
        try:
            cmd = [sys.executable, __file__, "--messages", str(a.messages), "--role"]
            subs = [subprocess.Popen([*cmd, "sub"], env=env, stdout=subprocess.PIPE, text=True) for _ in range(n)]
            pub = subprocess.run([*cmd, f"pub{n}"], env=env, stdout=subprocess.PIPE, text=True, check=True)
            outs = [p.communicate(timeout=120)[0].split() for p in subs]
        finally:
            lease.release()
        mean, cpu = pub.stdout.split()
        sub_cpu = "/".join(o[1] for o in outs)
        got = min(int(o[0]) for o in outs)
        print(f"{n:>11} {mean:>13} {cpu:>23} {sub_cpu:>24}" + ("" if got == a.messages else f"  (lost: got {got})"))


if __name__ == "__main__":
    main()
