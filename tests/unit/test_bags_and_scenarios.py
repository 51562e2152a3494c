"""Crash-safe bag writing, bag summaries, and scenario validation."""

import numpy as np
import pytest
import yaml
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader

from flight_analysis.bag_reader import deserialize, read_flight
from flight_analysis.summary import energy, format_summary, summarize_bag
from flight_analysis.bag_writer import SegmentedBagWriter
from flight_bringup.scenario import ScenarioError, load_scenario
from quad_model import topics
from flight_ros import messages as ros_io


def _write_cmds(writer, n, u_rpm, t0=0):
    for k in range(n):
        ns = t0 + k * 2_000_000
        writer.write("/rotor_cmd", ns, serialize_message(ros_io.rotor_msg(ns, np.full(4, u_rpm))))


def test_unclosed_bag_is_readable_up_to_its_last_segment(tmp_path):
    bag = tmp_path / "bag"
    # segments rotate by wall time: a long period and one explicit rotation keep the test
    # independent of how fast a loaded machine writes
    w = SegmentedBagWriter(bag, segment_seconds=3600.0)
    w.add_topic("/rotor_cmd", topics.TYPES[topics.ROTOR_CMD])
    _write_cmds(w, 51, 7000.0)
    w.flush()                                    # closes the first segment, as the period would
    _write_cmds(w, 30, 7000.0, t0=200_000_000)   # still open: lost if the process dies now
    with Reader(bag) as r:                       # no close(): as after a SIGKILL
        assert r.message_count == 51
        msgs = [deserialize(raw, c.msgtype) for c, _, raw in r.messages()]
    assert len(msgs) == 51 and list(msgs[0].name) == list(topics.ROTOR_JOINTS)
    w.close()
    with Reader(bag) as r:
        assert r.message_count == 81


def test_sqlite_storage_and_refusals(tmp_path):
    w = SegmentedBagWriter(tmp_path / "b", storage="sqlite3")
    w.add_topic("/rotor_cmd", topics.TYPES[topics.ROTOR_CMD])
    _write_cmds(w, 5, 6000.0)
    w.close()
    with Reader(tmp_path / "b") as r:
        assert r.message_count == 5
    with pytest.raises(FileExistsError):
        SegmentedBagWriter(tmp_path / "b")
    with pytest.raises(ValueError, match="storage"):
        SegmentedBagWriter(tmp_path / "c", storage="rosbag1")
    w = SegmentedBagWriter(tmp_path / "d")
    with pytest.raises(ValueError, match="unknown"):
        w.add_topic("/x", "my_msgs/msg/Nope")


def test_summary_energy_of_a_constant_command(tmp_path):
    """Hover-level u = 0.5 on four rotors for 1 s costs E = 4 * 0.25 * 1 = 1; rotors that reach only
    u = 0.4 (u_max, battery sag) turn at it: E from their speeds 4 * 0.16 * 1 = 0.64, every command at
    the reachable limit."""
    bag = tmp_path / "bag"
    w = SegmentedBagWriter(bag)
    w.add_topic("/rotor_cmd", topics.TYPES[topics.ROTOR_CMD])
    w.add_topic("/rotor_speeds", topics.TYPES[topics.ROTOR_SPEEDS])
    w.add_topic("/flight/events", topics.TYPES[topics.EVENTS])
    w.write("/flight/events", 0, serialize_message(ros_io.event_msg("start", 0.0, w_min=5000.0, w_max=10000.0,
                                                                     u_max=0.4)))
    _write_cmds(w, 501, 7500.0)  # 0..1 s at 500 Hz
    for k in range(501):
        w.write("/rotor_speeds", k * 2_000_000, serialize_message(ros_io.rotor_msg(k * 2_000_000, np.full(4, 7000.0))))
    w.write("/flight/events", 10**9, serialize_message(ros_io.event_msg("end", 1.0, reason="duration")))
    w.close()
    s = summarize_bag(bag)
    assert s["energy"] == pytest.approx(1.0, rel=1e-9)
    assert s["energy_from_rotor_speeds"] == pytest.approx(0.64, rel=1e-9)
    assert s["at_rotor_limit_fraction"] == 1.0 and s["saturated_fraction"] == 0.0
    assert s["end"] == "duration" and not s["crashed"]
    assert energy(np.array([0.0]), np.zeros((1, 4))) == 0.0
    f = read_flight(bag)
    assert f.rotor_limits() == (5000.0, 10000.0)


@pytest.mark.parametrize("misses, hint", [(3, False), (100, True)])
def test_summary_reports_missed_deadlines_of_all_ticks_and_says_when_the_graph_fell_behind(tmp_path, misses, hint):
    bag = tmp_path / "bag"
    w = SegmentedBagWriter(bag)
    w.add_topic("/rotor_cmd", topics.TYPES[topics.ROTOR_CMD])
    w.add_topic("/flight/events", topics.TYPES[topics.EVENTS])
    w.write("/flight/events", 0, serialize_message(ros_io.event_msg("start", 0.0, w_min=5000.0, w_max=10000.0)))
    _write_cmds(w, 501, 7500.0)
    lat = {"n": 480, "p50_ms": 1.2, "p99_ms": 9.5, "max_ms": 20.0, "mean_ms": 1.5}
    w.write("/flight/events", 10**9, serialize_message(ros_io.event_msg(
        "end", 1.0, reason="duration", ticks=500, lockstep=False, cmd_latency=lat, deadline_misses=misses)))
    w.close()
    s = summarize_bag(bag)
    assert s["timing"]["ticks"] == 500 and s["timing"]["mode"] == "free-running"
    text = format_summary(s)
    assert f"{misses} of 500 ticks past one control period" in text
    assert ("did not keep up with the wall clock" in text) == hint


def _scenario(tmp_path, text):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return p


GOOD = """
duration: 2.0
controller: {type: gcnet, model: hover_nominal, targets: [[0, 0, -1.5]]}
"""


def test_scenario_loads_and_makes_node_parameters(tmp_path):
    s = load_scenario(_scenario(tmp_path, GOOD + "disturbances: {side_weight: {moment: [-0.06, 0, 0], mass: 0.04}}\n"
                                "mocap: {dropouts: [[1.0, 1.5]]}\n"))
    assert s.nodes == ["plant", "ekf", "gcnet_controller"]
    p = s.node_parameters()
    assert p["plant"]["disturbances"]["side_weight_moment"] == [-0.06, 0.0, 0.0]
    assert p["plant"]["mocap"]["dropouts"] == [1.0, 1.5]
    assert p["gcnet_controller"]["targets"] == [0.0, 0.0, -1.5]
    # no node reads the ROS clock: each takes time from its input stamps (the recorder from /clock)
    assert not any("use_sim_time" in p[n] for n in [*s.nodes, "recorder"])
    yaml.safe_dump(p)  # a params file can hold it
    adaptive = load_scenario(_scenario(tmp_path, GOOD.replace("hover_nominal", "hover_adaptive")))
    assert "moment_estimator" in adaptive.nodes


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match="no scenario"):
        load_scenario("no_such_scenario")


def test_writer_process_makes_one_indexed_file_and_keeps_every_message(tmp_path):
    """BagSink -> the bag_sink process: with segment_seconds 0 a bag of one closed MCAP file holding
    every message sent, the recorder's figures in metadata custom_data; an existing path is refused."""
    from flight_bringup.bag_sink import BagSink

    sink = BagSink(tmp_path / "one", "mcap", 0.0, [("/rotor_cmd", topics.TYPES[topics.ROTOR_CMD], [])])
    for b in range(20):
        sink.send([("/rotor_cmd", (50 * b + i) * 2_000_000, serialize_message(ros_io.rotor_msg(i, np.full(4, 7000.0))))
                   for i in range(50)])
    assert sink.close({"recorder_dropped": "0"}) == 0
    files = sorted(p.name for p in (tmp_path / "one").iterdir())
    assert files == ["metadata.yaml", "one.mcap"]
    with Reader(tmp_path / "one") as r:
        assert r.message_count == 1000 == sum(1 for _ in r.messages())
    assert "recorder_dropped" in (tmp_path / "one" / "metadata.yaml").read_text()
    with pytest.raises(FileExistsError):
        BagSink(tmp_path / "one", "mcap", 0.0, [])


def test_nodes_page_is_made_from_the_nodes_tables():
    """docs/nodes.md is what flight_ros.node_docs renders from the code (rebuild it when this fails)."""
    from pathlib import Path

    from flight_ros.node_docs import render

    page = Path(__file__).resolve().parents[2] / "docs" / "nodes.md"
    assert page.read_text() == render(), "docs/nodes.md is stale: python -m flight_ros.node_docs docs/nodes.md"


def test_a_model_that_does_not_fit_the_scenario_is_refused(tmp_path):
    """Contracts from the model's metadata: rotor limits against the plant's, task against the
    target mode; whether the moment estimator runs follows the metadata, not the file name."""
    from flight_bringup.scenario import ScenarioError

    wp = GOOD.replace("hover_nominal", "waypoint_adaptive")
    with pytest.raises(ScenarioError, match=r"controller.model: model waypoint_adaptive commands 3000..12000 rpm, "
                                            r"the plant of this scenario \(rotor_limits: hover\) 5000..10000 rpm"):
        load_scenario(_scenario(tmp_path, wp))
    with pytest.raises(ScenarioError, match="controller.mode: .*waypoint model, which flies mode gates"):
        load_scenario(_scenario(tmp_path, wp + "rotor_limits: waypoint\n"))
    s = load_scenario(_scenario(tmp_path, wp.replace("targets:", "mode: gates, targets:") + "rotor_limits: waypoint\n"))
    assert s.adaptive and "moment_estimator" in s.nodes
    assert s.node_parameters()["gcnet_controller"]["rotor_limits"] == "waypoint"
    assert not load_scenario(_scenario(tmp_path, GOOD)).adaptive


def test_reading_fields_in_place_equals_rosbags_deserialization(tmp_path):
    """flight_analysis.cdr_fields against rosbags on every decoded type, both byte orders, with the
    odd messages a bag can hold: an EKF state before its first pose, a NaN quaternion, a rotor
    message without the rotor names, signed and unsigned commands."""
    from flight_analysis.bag_reader import TYPESTORE
    from flight_ros import cdr
    from quad_model import guard

    bag = tmp_path / "bag"
    w = SegmentedBagWriter(bag)
    names = [topics.GROUND_TRUTH, topics.STATE, topics.IMU, topics.ROTOR_SPEEDS, topics.ROTOR_CMD,
             topics.MOMENT_EXT, topics.TARGET, topics.REFERENCE, topics.EVENTS]
    for ns_ in ("", "/be"):   # the same messages big-endian, in a namespace
        for name in names:
            w.add_topic(f"{ns_}/{name}", topics.TYPES[name])
    rng = np.random.default_rng(3)
    key = guard.new_key()
    for k in range(12):
        ns = 2_000_000 * k + 7
        x = rng.standard_normal(16)
        msgs = {topics.GROUND_TRUTH: ros_io.odom_msg(ns, x, twist_body=False),
                topics.STATE: ros_io.uninitialised_odometry(ros_io.to_stamp(ns)) if k < 2
                else ros_io.odom_msg(ns, x, twist_body=True),
                topics.IMU: ros_io.imu_msg(ns, x[:3], x[3:6]),
                topics.ROTOR_SPEEDS: ros_io.rotor_msg(ns, 6000 + 100 * x[12:16]),
                topics.ROTOR_CMD: ros_io.rotor_msg(ns, 6000 + 100 * x[:4]),
                topics.MOMENT_EXT: ros_io.vector_msg(ns, x[:3]),
                topics.TARGET: ros_io.pose_msg(ns, x[:3], np.array([0.0, 0.0, 0.0, 1.0])),
                topics.REFERENCE: ros_io.odom_msg(ns, x, twist_body=False),
                topics.EVENTS: ros_io.event_msg("tick", ns * 1e-9, k=k)}
        if k == 4:
            msgs[topics.ROTOR_SPEEDS].name = ["a", "b", "c", "d"]
        if k == 5:
            msgs[topics.GROUND_TRUTH].pose.pose.orientation.w = float("nan")
        if k % 2:
            msgs[topics.ROTOR_CMD].header.frame_id = guard.tag(bytes.fromhex(key), ns, msgs[topics.ROTOR_CMD].velocity, msgs[topics.ROTOR_CMD].name)
        for name, msg in msgs.items():
            raw = cdr.serialize(msg)   # what the graph's nodes send
            w.write(f"/{name}", ns, raw)
            be = TYPESTORE.serialize_cdr(deserialize(raw, topics.TYPES[name]), topics.TYPES[name], little_endian=False)
            w.write(f"/be/{name}", ns, bytes(be))
    w.close()
    fast, ref = read_flight(bag), read_flight(bag, rosbags_decode=True)
    assert fast.counts == ref.counts and fast.events == ref.events and len(fast.events) == 24
    for field in ("truth", "state", "imu", "rotors", "cmd", "moment_ext", "target", "reference"):
        a, b = getattr(fast, field), getattr(ref, field)
        assert a is not None and len(a) == len(b) > 0, field
        np.testing.assert_array_equal(a.t, b.t)
        np.testing.assert_allclose(a.v, b.v, rtol=0, atol=1e-12, equal_nan=True, err_msg=field)
    assert len(fast.state) == 20 and len(fast.cmd) == 12            # signed only, both orders
    assert np.isnan(fast.rotors.v[8:10]).all() and np.isnan(fast.truth.v[10:12, 6:9]).all()
