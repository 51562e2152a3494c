"""One file per finished flight: ``finish`` puts the writer's one indexed file in place of its
segments; a bag that did not finish keeps its segments, and ``flight-analysis repair`` merges them
(and a killed writer's open segment) into one file in place, every message kept."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import yaml
from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader

from flight_analysis import cli as analysis_cli
from flight_analysis.bag_writer import SegmentedBagWriter, merge_segments
from flight_ros import messages as ros_io
from quad_model import topics

N = 30   # messages per segment


def _write(path: Path, segments: int = 3) -> SegmentedBagWriter:
    """A writer of ``segments`` closed segments of N rotor commands and N imu samples, 2 ms apart."""
    w = SegmentedBagWriter(path, segment_seconds=3600.0)
    w.add_topic("/rotor_cmd", topics.TYPES[topics.ROTOR_CMD])
    w.add_topic("/imu", topics.TYPES[topics.IMU])
    w.custom_data["recorder_messages"] = str(2 * N * segments)
    for seg in range(segments):
        for k in range(N):
            ns = (seg * N + k) * 2_000_000
            w.write("/rotor_cmd", ns, serialize_message(ros_io.rotor_msg(ns, np.full(4, 7000.0 + k))))
            w.write("/imu", ns, serialize_message(ros_io.imu_msg(ns, np.ones(3) * k, np.zeros(3))))
        if seg < segments - 1:
            w.flush()
    return w


def _meta(path: Path) -> dict:
    return yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def _read_all(path: Path) -> list[tuple[str, int, bytes]]:
    with Reader(path) as r:
        return [(c.topic, t, bytes(raw)) for c, t, raw in r.messages()]


def test_a_finished_bag_is_one_indexed_file_holding_every_message(tmp_path):
    w = _write(tmp_path / "flight")
    assert len(list((tmp_path / "flight").glob("*.mcap"))) == 2   # closed segments while it writes
    w.finish()
    assert sorted(p.name for p in (tmp_path / "flight").iterdir()) == ["flight.mcap", "metadata.yaml"]
    meta = _meta(tmp_path / "flight")
    assert meta["relative_file_paths"] == ["flight.mcap"] and meta["message_count"] == 6 * N
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]} == \
        {"/rotor_cmd": 3 * N, "/imu": 3 * N}
    assert meta["custom_data"] == {"recorder_messages": str(6 * N)}
    assert meta["duration"]["nanoseconds"] == (3 * N - 1) * 2_000_000
    with open(tmp_path / "flight" / "flight.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == 6 * N and summary.chunk_indexes
    messages = _read_all(tmp_path / "flight")
    assert len(messages) == 6 * N and [t for _, t, _ in messages] == sorted(t for _, t, _ in messages)


def test_a_bag_that_did_not_finish_keeps_its_segments_and_repair_merges_them(tmp_path, capsys):
    w = _write(tmp_path / "flight")
    w.close()   # the writer stopped (a signal, a fault): segments, no one file
    bag = tmp_path / "flight"
    assert sorted(p.name for p in bag.iterdir()) == ["flight_0.mcap", "flight_1.mcap", "flight_2.mcap",
                                                     "metadata.yaml"]
    before = _read_all(bag)
    assert analysis_cli.main(["repair", str(bag)]) == 0
    assert "merged into flight.mcap" in capsys.readouterr().out
    assert sorted(p.name for p in bag.iterdir()) == ["flight.mcap", "metadata.yaml"]
    assert _read_all(bag) == before
    assert _meta(bag)["custom_data"] == {"recorder_messages": str(6 * N)}
    assert analysis_cli.main(["repair", str(bag)]) == 0   # a second repair has nothing to do
    assert "one file already" in capsys.readouterr().out


def test_repair_takes_a_killed_writers_open_segment_too(tmp_path):
    """A SIGKILLed writer leaves its open segment (``.open_N``), unindexed and out of time order:
    its whole chunks are kept, indexed, and one file holds it all."""
    w = _write(tmp_path / "flight")
    late = 5 * 2_000_000   # a message logged at its own, earlier stamp (a mocap pose released late)
    w.write("/imu", late, serialize_message(ros_io.imu_msg(late, np.zeros(3), np.zeros(3))))
    w._sync(0.0)   # what the writer does every CHUNK_SECONDS: the open segment's chunk reaches its file
    bag = tmp_path / "flight"
    assert (bag / ".open_2").is_dir()
    killed = tmp_path / "killed"
    shutil.copytree(bag, killed)   # the files as a SIGKILL leaves them (no close, no footer)
    assert merge_segments(killed) == "killed.mcap"
    assert sorted(p.name for p in killed.iterdir()) == ["killed.mcap", "metadata.yaml"]
    times = [t for _, t, _ in _read_all(killed)]   # rosbags reads it, in time order
    assert len(times) == 6 * N + 1 and times == sorted(times)


def test_repair_names_a_bag_it_cannot_read_in_one_line(tmp_path, capsys):
    assert analysis_cli.main(["repair", str(tmp_path / "nothing")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("flight-analysis: ") and "nothing" in err and len(err.strip().splitlines()) == 1
