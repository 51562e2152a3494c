"""The flight as ROS 2 tools see it, read from real flights' bags with the independent ``mcap`` +
``mcap-ros2-support`` readers (not rosbags, not our reader): one indexed MCAP per finished flight,
/tf and /tf_static that connect REP-105's ``map`` to both bodies, markers, plan and path, every
stamped message logged at its own stamp, and ground_truth/odom's twist in its child frame."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from flight_bringup.launcher import run_scenario
from flight_bringup.scenario import load_scenario
from quad_model import topics
from quad_model.frames import ned_to_enu, quat_to_euler, rotation_matrix


def _messages(bag) -> dict[str, list]:
    """topic -> [(log_time ns, decoded message)] of the bag's one MCAP file."""
    files = sorted(bag.glob("*.mcap"))
    assert len(files) == 1, files
    out: dict[str, list] = {}
    with open(files[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes and summary.statistics.message_count > 0
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """A short DFBC track flight and a short G&CNet hover flight, each read whole."""
    out = tmp_path_factory.mktemp("bags")
    runs = {"dfbc": run_scenario(load_scenario("track_dfbc", {"duration": 2.0}), out, "dfbc", progress=False),
            "gcnet": run_scenario(load_scenario("hover_point", {"duration": 2.0}), out, "gcnet", progress=False)}
    return {k: (r, _messages(r.bag)) for k, r in runs.items()}


def test_a_finished_flight_is_one_indexed_mcap_with_its_metadata(flights):
    for name, (run, _) in flights.items():
        assert sorted(p.name for p in run.bag.iterdir()) == [f"{name}.mcap", "metadata.yaml"], name
        meta = (run.bag / "metadata.yaml").read_text()
        assert "recorder_messages" in meta   # the recorder's counts kept


def _tf_edges(msgs: dict[str, list]) -> dict[tuple[str, str], list]:
    edges: dict[tuple[str, str], list] = {}
    for topic in ("/tf", "/tf_static"):
        for _, m in msgs.get(topic, []):
            for t in m.transforms:
                edges.setdefault((t.header.frame_id, t.child_frame_id), []).append(t)
    return edges


def test_tf_connects_map_to_both_bodies_in_enu_and_ned(flights):
    _, msgs = flights["dfbc"]
    edges = _tf_edges(msgs)
    static = {(t.header.frame_id, t.child_frame_id) for _, m in msgs["/tf_static"] for t in m.transforms}
    assert static == {(topics.MAP_FRAME, topics.WORLD_FRAME), (topics.BODY_FRAME, topics.BODY_FLU_FRAME),
                      (topics.TRUTH_BODY_FRAME, topics.TRUTH_BODY_FLU_FRAME)}
    dynamic = {(t.header.frame_id, t.child_frame_id) for _, m in msgs["/tf"] for t in m.transforms}
    assert dynamic == {(topics.WORLD_FRAME, topics.BODY_FRAME), (topics.WORLD_FRAME, topics.TRUTH_BODY_FRAME)}
    # ~TF_RATE each over the 2 s (the estimate starts with the first pose)
    for child in (topics.BODY_FRAME, topics.TRUTH_BODY_FRAME):
        n = len(edges[(topics.WORLD_FRAME, child)])
        assert 0.8 * 2.0 * topics.TF_RATE <= n <= 2.0 * topics.TF_RATE + 1, (child, n)

    def rot(q):
        x, y, z, w = q.x, q.y, q.z, q.w
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])

    # map -> map_ned: a NED point shows at its ENU coordinates; FRD -> FLU flips y and z
    r_map = rot(edges[(topics.MAP_FRAME, topics.WORLD_FRAME)][0].transform.rotation)
    p_ned = np.array([1.0, 2.0, -3.0])
    np.testing.assert_allclose(r_map @ p_ned, ned_to_enu(p_ned), atol=1e-12)
    np.testing.assert_allclose(ned_to_enu(p_ned), [2.0, 1.0, 3.0])
    r_body = rot(edges[(topics.BODY_FRAME, topics.BODY_FLU_FRAME)][0].transform.rotation)
    np.testing.assert_allclose(r_body @ [1.0, 1.0, 1.0], [1.0, -1.0, -1.0], atol=1e-12)
    # the vehicle flies above the floor: in map (ENU) its height is up, positive
    last = edges[(topics.WORLD_FRAME, topics.TRUTH_BODY_FRAME)][-1].transform.translation
    assert (r_map @ [last.x, last.y, last.z])[2] > 0.5


def test_truth_tf_follows_ground_truth_and_the_estimate_follows_state(flights):
    _, msgs = flights["dfbc"]
    edges = _tf_edges(msgs)
    for topic, child in ((f"/{topics.GROUND_TRUTH}", topics.TRUTH_BODY_FRAME), (f"/{topics.STATE}", topics.BODY_FRAME)):
        odom = {(m.header.stamp.sec, m.header.stamp.nanosec): m.pose.pose for _, m in msgs[topic]}
        for t in edges[(topics.WORLD_FRAME, child)]:
            pose = odom[(t.header.stamp.sec, t.header.stamp.nanosec)]
            assert (t.transform.translation.x, t.transform.translation.y, t.transform.translation.z) == \
                (pose.position.x, pose.position.y, pose.position.z)
            r, o = t.transform.rotation, pose.orientation
            assert (r.x, r.y, r.z, r.w) == (o.x, o.y, o.z, o.w)


def test_markers_plan_and_path_are_recorded(flights):
    _, msgs = flights["dfbc"]
    (_, plan), = msgs[f"/{topics.PLAN}"]
    assert plan.header.frame_id == topics.WORLD_FRAME and len(plan.poses) > 100
    (_, markers), = msgs[f"/{topics.MARKERS}"]
    kinds = {m.type for m in markers.markers}
    assert {7, 4} <= kinds   # SPHERE_LIST (corners), LINE_STRIP (the track)
    line = next(m for m in markers.markers if m.type == 4)
    assert (line.points[0].x, line.points[0].y) == (line.points[-1].x, line.points[-1].y)   # a closed lap
    paths = [m for _, m in msgs[f"/{topics.PATH}"]]
    assert len(paths) >= 3 and len(paths[-1].poses) >= 15   # 2 Hz, a pose each 0.1 s
    truth = [m for _, m in msgs[f"/{topics.GROUND_TRUTH}"]]
    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m.pose.pose.position for m in truth}
    for ps in paths[-1].poses:
        p = by_stamp[(ps.header.stamp.sec, ps.header.stamp.nanosec)]
        assert (ps.pose.position.x, ps.pose.position.y, ps.pose.position.z) == (p.x, p.y, p.z)
    _, gmsgs = flights["gcnet"]
    (_, targets), = gmsgs[f"/{topics.MARKERS}"]
    assert targets.markers[0].points and targets.markers[0].header.frame_id == topics.WORLD_FRAME
    assert f"/{topics.PLAN}" not in gmsgs


def test_every_stamped_message_is_logged_at_its_own_stamp(flights):
    for name, (_, msgs) in flights.items():
        checked = 0
        for topic, items in msgs.items():
            for log_time, m in items:
                if hasattr(m, "header"):
                    stamp = m.header.stamp
                elif topic in ("/tf", "/tf_static"):
                    stamp = m.transforms[0].header.stamp
                elif hasattr(m, "clock"):
                    stamp = m.clock
                else:
                    continue
                assert log_time == stamp.sec * 1_000_000_000 + stamp.nanosec, (name, topic)
                checked += 1
        assert checked > 5000, name


def test_ground_truth_twist_is_in_the_body_frame(flights):
    """Odometry's convention: the twist in the child frame. Rotated to the world it must equal
    the derivative of the recorded position (central differences, 2 ms apart)."""
    _, msgs = flights["dfbc"]
    truth = [m for _, m in msgs[f"/{topics.GROUND_TRUTH}"]]
    assert {m.child_frame_id for m in truth} == {topics.TRUTH_BODY_FRAME}
    t = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in truth])
    p = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in truth])
    q = np.array([[m.pose.pose.orientation.x, m.pose.pose.orientation.y, m.pose.pose.orientation.z,
                   m.pose.pose.orientation.w] for m in truth])
    v_body = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z] for m in truth])
    v_world = np.einsum("kij,kj->ki", rotation_matrix(quat_to_euler(q)), v_body)
    fd = (p[2:] - p[:-2]) / (t[2:] - t[:-2])[:, None]
    speed = np.linalg.norm(fd, axis=1)
    assert speed.max() > 0.5   # the track flight moves: a world twist labelled body would not pass
    assert np.max(np.abs(v_world[1:-1] - fd)) < 0.02 + 0.01 * speed.max()
    # and the body twist differs from the world velocity where the vehicle is tilted or turned
    assert np.max(np.abs(v_body - v_world)) > 0.01 or math.isclose(speed.max(), 0.0)


LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove_layout.json"


def _layout_references(layout: dict) -> tuple[set[str], set[str], list[str]]:
    """(topics, frames, message paths) the layout names: 3D panels' topics, display frame,
    transforms and layer frames; plots' paths; raw-message panels' topics."""
    topics_, frames, paths = set(), set(), []
    for panel_id, cfg in layout["configById"].items():
        kind = panel_id.split("!")[0]
        if kind == "3D":
            topics_ |= set(cfg.get("topics", {}))
            frames.add(cfg["followTf"])
            frames |= {k.removeprefix("frame:") for k in cfg.get("transforms", {})}
            frames |= {layer["frameId"] for layer in cfg.get("layers", {}).values() if "frameId" in layer}
        elif kind == "Plot":
            paths += [p["value"] for p in cfg["paths"]]
        elif kind == "RawMessages":
            topics_.add(cfg["topicPath"])
    return topics_, frames, paths


def _resolve(message, fields: str):
    """'pose.pose.position.x' or 'velocity[2]' on a decoded message -> the value (raises if absent)."""
    value = message
    for part in fields.split("."):
        name, _, index = part.partition("[")
        value = getattr(value, name)
        if index:
            value = value[int(index.rstrip("]"))]
    return value


def test_the_shipped_foxglove_layout_resolves_against_a_recorded_bag(flights):
    """Every topic, frame and message path docs/foxglove_layout.json names exists in a flight's bag:
    the DFBC's (its plan) or the G&CNet's (its target); moment_ext, of adaptive flights only, is
    checked on its message class."""
    layout = json.loads(LAYOUT.read_text())
    names, frames, paths = _layout_references(layout)
    _, msgs = flights["dfbc"]
    either = {**flights["gcnet"][1], **msgs}
    known = {f"/{t}" if not t.startswith("/") else t for t in topics.TYPES}
    for topic in names:
        assert topic in either, f"layout topic {topic} not in the bags"
    tree = {f for (parent, child) in _tf_edges(msgs) for f in (parent, child)}
    assert frames <= tree, frames - tree
    # the display frame reaches map, the root, through the tree
    parents = {child: parent for (parent, child) in _tf_edges(msgs)}
    frame = layout["configById"]["3D!flight"]["followTf"]
    while frame in parents:
        frame = parents[frame]
    assert frame == topics.MAP_FRAME
    assert paths
    for path in paths:
        topic = next((t for t in sorted(known, key=len, reverse=True) if path.startswith(t + ".")), None)
        assert topic is not None, f"layout path {path} names no topic of the graph"
        if topic == f"/{topics.MOMENT_EXT}":
            continue   # adaptive flights only: its fields are checked on the message class below
        _, message = either[topic][-1]
        value = _resolve(message, path[len(topic) + 1:])
        assert isinstance(value, float) and math.isfinite(value), path
    from geometry_msgs.msg import Vector3Stamped

    for path in paths:
        if path.startswith(f"/{topics.MOMENT_EXT}."):
            _resolve(Vector3Stamped(), path[len(topics.MOMENT_EXT) + 2:])


def test_the_energy_topic_is_the_summary_integral_so_far(flights):
    from flight_analysis.bag_reader import read_flight
    from flight_analysis.summary import energy, normalized_commands

    run, msgs = flights["dfbc"]
    t_last, e_last = msgs[f"/{topics.ENERGY}"][-1][1].data
    f = read_flight(run.bag)
    u = normalized_commands(f)
    upto = f.cmd.t <= t_last + 1e-9
    assert e_last > 0.5
    assert e_last == pytest.approx(energy(f.cmd.t[upto], u[upto]), rel=1e-9)
