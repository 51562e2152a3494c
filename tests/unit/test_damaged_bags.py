"""A bag damaged on disk is read around the damage, never read as data: chunks carry their CRC,
a flipped bit costs the chunk it is in (named, with its time span), the rest of the bag reads;
summary and replay say the bag is damaged and exit 3."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader

from flight_analysis import cli as analysis_cli
from flight_analysis.bag_reader import read_flight
from flight_analysis.bag_writer import SegmentedBagWriter
from flight_ros import messages as ros_io
from quad_model import topics

N = 40   # messages per segment


def _bag(tmp_path: Path) -> Path:
    """Three closed segments of N rotor commands each, 2 ms apart."""
    bag = tmp_path / "bag"
    w = SegmentedBagWriter(bag, segment_seconds=3600.0)
    w.add_topic("/rotor_cmd", topics.TYPES[topics.ROTOR_CMD])
    for seg in range(3):
        for k in range(N):
            ns = (seg * N + k) * 2_000_000
            w.write("/rotor_cmd", ns, serialize_message(ros_io.rotor_msg(ns, np.full(4, 7000.0 + k))))
        w.flush()
    w.close()
    return bag


def _flip_inside_the_chunk(file: Path) -> None:
    with open(file, "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    data = bytearray(file.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 40] ^= 0x04   # inside the last message's payload
    file.write_bytes(bytes(data))


def test_every_chunk_is_written_with_its_checksum(tmp_path):
    bag = _bag(tmp_path)
    for seg in sorted(bag.glob("*.mcap")):
        with open(seg, "rb") as f:   # the chunk records hold it, which is what readers check
            chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
        assert chunks and all(c.uncompressed_crc for c in chunks)
    with Reader(bag) as r:   # rosbags verifies the checksums of an intact bag and reads it all
        assert sum(1 for _ in r.messages()) == 3 * N


def test_a_flipped_bit_costs_its_chunk_named_and_nothing_else(tmp_path, capsys):
    bag = _bag(tmp_path)
    middle = sorted(bag.glob("*.mcap"))[1]
    _flip_inside_the_chunk(middle)
    fl = read_flight(bag, only={"cmd"})
    assert len(fl.cmd.t) == 2 * N                              # the other segments, all of them
    assert not np.any((fl.cmd.t >= N * 0.002 - 1e-9) & (fl.cmd.t < 2 * N * 0.002 - 1e-9))
    assert len(fl.gaps) == 1
    g = fl.gaps[0]
    assert middle.name in g["why"] and "checksum" in g["why"]
    assert g["from_s"] == round(N * 0.002, 6) and g["to_s"] == round((2 * N - 1) * 0.002, 6)
    rc = analysis_cli.main(["summary", str(bag)])
    out, err = capsys.readouterr()
    assert rc == 3 and "GAP" in out and middle.name in out and "damaged" in err and "Traceback" not in err


def test_missing_and_cut_segments_are_named(tmp_path, capsys):
    bag = _bag(tmp_path)
    segs = sorted(bag.glob("*.mcap"))
    segs[0].unlink()
    segs[2].write_bytes(segs[2].read_bytes()[:-200])           # cut short, as by a full disk
    fl = read_flight(bag, only={"cmd"})
    whys = " | ".join(g["why"] for g in fl.gaps)
    assert f"segment {segs[0].name} missing" in whys and f"segment {segs[2].name}" in whys
    assert N <= len(fl.cmd.t) <= 3 * N - N
    assert analysis_cli.main(["summary", str(bag)]) == 3


def test_replay_plays_around_the_damage_names_it_and_exits_3(tmp_path, ros_domain):
    bag = _bag(tmp_path)
    segs = sorted(bag.glob("*.mcap"))
    _flip_inside_the_chunk(segs[1])
    exe = Path(sys.executable).parent / "replay"
    p = subprocess.run([str(exe), "--ros-args", "-p", f"bag:={bag}", "-p", "rate:=0.0",
                        "-p", "wait_for_subscribers:=0", "-p", "wait_timeout:=0.2"],
                       env={**os.environ, "ROS_DOMAIN_ID": str(ros_domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
                       capture_output=True, text=True, timeout=60)
    log = p.stdout + p.stderr
    assert p.returncode == 3, log
    assert f"replayed {2 * N} of {3 * N} messages" in log and segs[1].name in log and "checksum" in log
    assert "Traceback" not in log
