"""The ROS layer: stamp join, per-tick timing, intra-process routing (pure), and batched DDS
subscriptions (one node pair in this process)."""
import itertools
import time

import numpy as np
import pytest
from rclpy.serialization import deserialize_message

from flight_ros import messages as m
from flight_ros.intra import IntraProcessBus
from flight_ros.join import StampJoin
from flight_ros.timing import CommandLatency, TickTimer, stats_ms
from sensor_msgs.msg import JointState


def test_join_completes_a_tick_whatever_the_order_of_its_inputs():
    for order in itertools.permutations(["state", "rotors", "moment"]):
        j = StampJoin(("state", "rotors", "moment"))
        done = []
        for kind in order:
            assert j.add(10, kind, kind.upper())
            if j.complete(10):
                done.append(j.done(10))
        assert done == [{"state": "STATE", "rotors": "ROTORS", "moment": "MOMENT"}]


def test_join_forgets_answered_and_older_ticks_and_caps_what_waits():
    j = StampJoin(("a", "b"), max_pending=3)
    j.add(1, "a", 0)
    j.add(2, "a", 0)
    j.add(3, "a", 0)
    j.add(3, "b", 0)
    assert j.complete(3) and not j.complete(2)
    j.done(3)
    assert not j.add(2, "b", 0) and not j.add(3, "a", 0)   # answered: refused
    assert not j.has(1, "a") and not j.has(2, "a")          # older than an answered tick: forgotten
    for k in range(10, 16):
        j.add(k, "a", 0)
    assert [k for k in range(10, 16) if j.has(k, "a")] == [13, 14, 15]


def test_tick_timer_sums_callbacks_per_tick():
    t = TickTimer()
    for key, s in [(0, 1e-3), (0, 2e-3), (None, 1e-3), (2, 5e-3), (1, 1e-3), (4, 1e-3)]:
        t.add(key, s)
    # tick 0: 1 + 2 + 1 (no stamp: the tick in progress) ms; tick 2: 5 + 1 (late input of tick 1) ms
    assert t.samples.n == 2 and t.samples.total == pytest.approx(0.010) and t.samples.max == pytest.approx(0.006)
    s = t.summary()
    assert s["n"] == 3 and s["max_ms"] == pytest.approx(6.0) and s["total_s"] == pytest.approx(0.011)
    assert stats_ms([])["p50_ms"] is None


def test_command_latency_counts_late_answers_once_and_forgets_old_ticks():
    lat = CommandLatency(window=3)
    for k in range(4):
        lat.sent(k, 10.0 + 0.002 * k)
    assert lat.answer(1, 10.0035) == pytest.approx(0.0015)   # in time
    assert lat.answer(2, 10.0090) == pytest.approx(0.0050)   # 2.5 periods late: still its true latency
    assert lat.answer(2, 10.0100) is None                    # a repeat
    assert lat.answer(0, 10.0100) is None                    # beyond the window (3 ticks): forgotten
    assert lat.answer(9, 10.0100) is None                    # never sent
    s = lat.hist.stats()
    assert s["n"] == 2 and s["max_ms"] == pytest.approx(5.0)


def test_timing_histogram_reads_quantiles_within_a_bin_in_constant_memory():
    """300,000 ticks of timing (a 10-minute flight) in the same few kilobytes as 10; p50 and p99
    within 1 % of the exact ones, count, mean and max exact."""
    from flight_ros.timing import TimingHistogram

    rng = np.random.default_rng(3)
    x = rng.lognormal(np.log(4e-4), 0.6, 300_000)
    h = TimingHistogram()
    size = h.counts.nbytes
    for v in x:
        h.add(float(v))
    assert h.counts.nbytes == size < 20_000
    s, exact = h.stats(), stats_ms(x)
    assert s["n"] == exact["n"] and s["max_ms"] == exact["max_ms"]
    assert s["mean_ms"] == pytest.approx(exact["mean_ms"], rel=1e-9)
    for k in ("p50_ms", "p99_ms"):
        assert s[k] == pytest.approx(exact[k], rel=0.01)


def test_bus_routes_local_topics_fifo_and_serializes_once_for_raw_subscribers():
    bus = IntraProcessBus()
    got, dds = [], []
    bus.add_publisher("/rotor_cmd")
    bus.request_subscription("/rotor_cmd", lambda msg: got.append(("obj", msg)), False, lambda: dds.append("cmd"))
    bus.request_subscription("/rotor_cmd", lambda data: got.append(("raw", data)), True, lambda: dds.append("raw"))
    bus.request_subscription("/imu", lambda msg: got.append(("imu", msg)), False, lambda: dds.append("imu"))
    bus.finalize()
    assert dds == ["imu"]   # no local publisher of imu: that one is a DDS subscription
    first, second = m.rotor_msg(2, np.full(4, 7000.0)), m.rotor_msg(4, np.full(4, 8000.0))
    bus.deliver("/rotor_cmd", first)
    bus.deliver("/rotor_cmd", second)
    assert got == [] and bus.drain() == 4
    assert [k for k, _ in got] == ["obj", "raw", "obj", "raw"] and got[0][1] is first
    back = deserialize_message(got[3][1], JointState)
    assert m.stamp_ns(back.header.stamp) == 4 and m.rotors_from_msg(back) == pytest.approx(np.full(4, 8000.0))


def test_a_respawned_node_is_told_how_many_subscribers_each_of_its_streams_has():
    """The EKF apart (a kill fault), the rest composed: its state/odom goes to the controller and
    the recorder in the container, two DDS readers; as separate processes, to each subscriber."""
    from flight_bringup.launcher import _remote_subscribers, processes
    from flight_bringup.scenario import load_scenario
    from flight_ros.params import format_counts, parse_counts

    s = load_scenario("hover_point", {"faults": [{"kind": "kill", "node": "ekf", "at": 1.0}],
                                      "on_death": {"ekf": "respawn"}})
    for compose, want in (("all", {"/state/odom": 2}), ("separate", {"/state/odom": 2})):
        procs = processes(s, compose)
        proc_of = {n: p for p, ns in procs.items() for n in ns}
        assert {"/" + t: len(r) for t, (pub, r) in _remote_subscribers(s, proc_of).items()
                if proc_of[pub] == proc_of["ekf"]} == want
        assert parse_counts(format_counts(want)) == want
    adaptive = load_scenario("hover_square_adaptive_roll", {"faults": [{"kind": "kill", "node": "ekf", "at": 1.0}]})
    procs = processes(adaptive, "all")
    proc_of = {n: p for p, ns in procs.items() for n in ns}
    pub, remote = _remote_subscribers(adaptive, proc_of)["state/odom"]
    assert pub == "ekf" and sorted(remote) == ["gcnet_controller", "moment_estimator", "recorder"]
    assert parse_counts("") == {}
    with pytest.raises(ValueError, match="not topic=count"):
        parse_counts("/state/odom=two")


def test_batched_subscriptions_take_every_message_in_the_order_it_came(ros_domain):
    """A batched stream subscription (the recorder's) is taken every few ms, not by the executor:
    every message of every topic arrives once, in publish order across topics, as a view of
    the stream type (or bytes when raw); the node shows its subscriptions in the graph."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu

    from flight_ros.node import FlightNode
    from flight_ros.qos import STREAM_QOS

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        got: list = []
        sub_node = FlightNode("batched_test", context=ctx)
        sub_node.stream_subscription(Imu, "/imu_b", lambda v: got.append(("imu", m.stamp_ns(v.header.stamp))),
                                     batched=True)
        sub_node.stream_subscription(Clock, "/clock_b", lambda b: got.append(("clock", b)), raw=True, batched=True)
        pub_node = Node("batched_pub", context=ctx)
        pub_imu = pub_node.create_publisher(Imu, "/imu_b", STREAM_QOS)
        pub_clock = pub_node.create_publisher(Clock, "/clock_b", STREAM_QOS)
        ex = EventsExecutor(context=ctx)
        ex.add_node(sub_node)
        ex.add_node(pub_node)
        deadline = time.monotonic() + 10.0
        while (pub_imu.get_subscription_count() < 1 or pub_clock.get_subscription_count() < 1
               or sub_node.count_publishers("/imu_b") < 1):
            assert time.monotonic() < deadline, "the batched subscriptions never matched"
            ex.spin_once(0.01)
        sent = []
        for k in range(40):
            if k % 3:
                pub_imu.publish(m.imu_msg(k, np.zeros(3), np.ones(3)))
                sent.append(("imu", k))
            else:
                clock = Clock(clock=m.to_stamp(k))
                pub_clock.publish(clock)
                sent.append(("clock", k))
            time.sleep(0.0005)   # distinct receive times: their order is the publish order
        while len(got) < len(sent) and time.monotonic() < deadline:
            ex.spin_once(0.01)
        t_end = time.monotonic() + 0.1   # and no duplicates come after
        while time.monotonic() < t_end:
            ex.spin_once(0.01)
        decoded = [(kind, v if kind == "imu" else m.stamp_ns(deserialize_message(v, Clock).clock)) for kind, v in got]
        assert decoded == sent
        assert pub_imu.get_subscription_count() == 1   # the graph sees it as the node's subscription
        ex.shutdown()
        sub_node.destroy_node()
        pub_node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_work_ahead_runs_while_the_process_would_wait_and_yields_to_messages(ros_domain):
    """The spinner runs a node's work ahead one step a turn, only in turns that would wait (never
    in a poll, spin_once(0)), serves a message that comes between two steps before the next
    step, and counts the steps' time to the node's tick."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import Imu

    from flight_ros.container import Spinner
    from flight_ros.node import FlightNode
    from flight_ros.qos import STREAM_QOS

    log: list = []

    class Ahead(FlightNode):
        left = 0

        def _work_ahead_step(self) -> bool:
            if not self.left:
                return False
            self.left -= 1
            log.append("step")
            time.sleep(0.001)
            return True

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        node = Ahead("ahead_test", context=ctx)
        node.stream_subscription(Imu, "/imu_w", lambda v: log.append("imu"))
        pub_node = Node("ahead_pub", context=ctx)
        pub = pub_node.create_publisher(Imu, "/imu_w", STREAM_QOS)
        ex = EventsExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(pub_node)
        plain = FlightNode("plain_test", context=ctx)
        assert node.has_work_ahead() and not plain.has_work_ahead()
        plain.destroy_node()
        spinner = Spinner(ex, None, [node.work_ahead])
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, "never matched"
            spinner.spin_once(0.01)
        node.left = 5
        for _ in range(3):
            spinner.spin_once(0.0)
        assert log == []                      # a poll does no work ahead
        spinner.spin_once(0.05)
        spinner.spin_once(0.05)
        assert log == ["step", "step"]        # one step a turn that would wait
        pub.publish(m.imu_msg(2_000_000, np.zeros(3), np.ones(3)))
        time.sleep(0.2)                       # it is in the reader now, waiting
        spinner.spin_once(0.05)
        assert log == ["step"] * 3 + ["imu"]  # one more step, then the message, before the next step
        t_end = time.monotonic() + 5.0
        while node.left and time.monotonic() < t_end:
            spinner.spin_once(0.05)
        assert log.count("step") == 5 and node.left == 0
        t0 = time.monotonic()
        spinner.spin_once(0.05)               # nothing left: the turn waits again
        assert time.monotonic() - t0 > 0.03
        assert node.tick_timer.total_s >= 0.005   # five steps of >= 1 ms, counted as compute
        ex.shutdown()
        node.destroy_node()
        pub_node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
