"""Storage faults: a full or read-only bag directory, a damaged bag, a changed dataset shard.

Real faults, no mocks: a file-size limit (RLIMIT_FSIZE, what a full disk looks like to one
file) and directories made read-only with chmod. Root ignores file modes, so the processes
that must meet a read-only directory run with root's file-permission override dropped from
their capability bounding set (prctl); without the right to do that the tests skip.
"""
from __future__ import annotations

import ctypes
import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader

from flight_analysis.bag_reader import read_flight
from flight_analysis.cli import main as analysis_main
from flight_analysis.summary import format_summary, summarize_bag
from flight_analysis.bag_writer import BagWriteError, SegmentedBagWriter
from flight_ros import messages as ros_io
from quad_model import topics

BIN = Path(sys.executable).parent
ROTOR_TYPE = topics.TYPES[topics.ROTOR_CMD]
_PR_CAPBSET_DROP = 24
_FILE_OVERRIDES = (1, 2, 3)  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, CAP_FOWNER


def _rotor(ns: int) -> bytes:
    return serialize_message(ros_io.rotor_msg(ns, np.full(4, 7000.0)))


def _as_unprivileged() -> None:
    """preexec_fn: after exec, a root process (and its children) obeys file modes like any user."""
    if os.geteuid() != 0:
        return
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in _FILE_OVERRIDES:
        if libc.prctl(_PR_CAPBSET_DROP, cap, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


def _run(code: str, *args: str, timeout: float = 60, **kw) -> subprocess.CompletedProcess:
    """Run python code (args in sys.argv[1:]) in a fresh, unprivileged interpreter."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(200 + os.getpid() % 20), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=_as_unprivileged, env=env, **kw)


@pytest.fixture
def read_only_dir(tmp_path):
    """A directory the test's unprivileged children cannot write to (skips where that cannot be had)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        probe = _run("import os, sys; os.mkdir(os.path.join(sys.argv[1], 'x'))", str(ro), timeout=30)
    except subprocess.SubprocessError as exc:
        pytest.skip(f"cannot drop root's file-permission override here: {exc}")
    if probe.returncode == 0:
        pytest.skip("this machine lets a process write to a 0555 directory (no way to make one read-only)")
    yield ro
    ro.chmod(0o755)


def _limited_fsize(limit: int):
    def pre() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # the limit then gives EFBIG, as a full disk gives ENOSPC
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
    return pre


def _stamps(bag: Path) -> list[int]:
    with Reader(bag) as r:
        assert r.message_count == sum(1 for _ in r.messages())
        return [t for _, t, _ in r.messages()]


# ------------------------------------------------------------------ recording
def test_full_disk_ends_the_bag_in_one_line_and_keeps_its_closed_segments(tmp_path):
    """The writer process under a 60 kB file-size limit: small segments close, the first one past
    the limit fails; the recorder's end says so in one line and every closed segment reads back."""
    bag = tmp_path / "bag"
    code = f"""
        import json, sys, time
        import numpy as np
        from rclpy.serialization import serialize_message
        from flight_bringup.bag_sink import BagSink
        from flight_ros import messages as ros_io
        msg = lambda ns: serialize_message(ros_io.rotor_msg(ns, np.full(4, 7000.0)))
        sink = BagSink(sys.argv[1], "mcap", 0.05, [("/rotor_cmd", {ROTOR_TYPE!r}, [])])
        k = 0
        for size in [50] * 4 + [1500] * 3:       # ~8 kB batches (a segment each), then ~220 kB ones
            sink.send([("/rotor_cmd", (k + i) * 2_000_000, msg(k + i)) for i in range(size)])
            k += size
            time.sleep(0.15)
        print(json.dumps({{"rc": sink.close(), "failed": sink.failed, "sent": k}}))
    """
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(code), str(bag)], capture_output=True, text=True,
                         timeout=60, preexec_fn=_limited_fsize(60_000))
    assert "Traceback" not in res.stderr, res.stderr
    out = json.loads(res.stdout)
    assert out["rc"] == 1
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    kept = len(meta["relative_file_paths"])
    assert kept >= 2, meta["relative_file_paths"]     # the small batches were closed before the fault
    assert out["failed"] == f"recorder: cannot write bag {bag}: File too large (closed segments 0..{kept - 1} kept)"
    # what reads back is exactly what metadata.yaml lists: a prefix of what was sent, every closed segment
    stamps = _stamps(bag)
    assert 100 <= len(stamps) == meta["message_count"] < out["sent"]
    assert stamps == [k * 2_000_000 for k in range(len(stamps))]
    assert not summarize_bag(bag)["gaps"]


def test_recorder_refuses_a_read_only_bag_directory_at_start(read_only_dir):
    """The recorder executable, asked for a bag inside a read-only directory: exit 2, one line."""
    bag = read_only_dir / "flight"
    res = _run("import sys; from flight_bringup.recorder_node import main; sys.exit(main(sys.argv))",
               "--ros-args", "-p", f"bag:={bag}")
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, res.stderr
    assert lines == [f"recorder: cannot write bag {bag}: Permission denied"], res.stderr
    assert not bag.exists()


def test_recorder_logs_one_line_when_its_directory_turns_read_only(tmp_path):
    """A recorder node writing segments; its bag directory is made read-only in mid-flight: one
    error line naming the bag, the node goes on (dropping messages), the closed segments read back."""
    bag = tmp_path / "flight"
    code = """
        import json, os, sys, time
        import numpy as np, rclpy
        from rclpy.serialization import serialize_message
        from flight_ros import messages as ros_io
        from flight_bringup.recorder_node import RecorderNode
        bag = sys.argv[1]
        rclpy.init(args=["recorder", "--ros-args", "-p", f"bag:={bag}", "-p", "segment_seconds:=0.05",
                         "-p", "topics:=['rotor_cmd']"])
        node = RecorderNode()
        write = node._writer_for("/rotor_cmd")
        k = 0
        def batch(n):
            global k
            for i in range(n):
                node.now_ns = (k + i) * 2_000_000
                write(serialize_message(ros_io.rotor_msg(node.now_ns, np.full(4, 7000.0))))
            k += n
            node._flush()
            time.sleep(0.15)
        for _ in range(4):
            batch(50)
        os.chmod(bag, 0o555)                 # the directory turns read-only under the recorder
        for _ in range(4):
            batch(50)
        failed = node.sink.failed
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
        print(json.dumps({"failed": failed, "sent": k}))
    """
    res = _run(code, str(bag))
    try:
        assert res.returncode == 0, res.stderr
        assert "Traceback" not in res.stderr, res.stderr
        errors = [ln for ln in res.stderr.splitlines() if "cannot write bag" in ln]
        assert len(errors) == 1, res.stderr
        failed = json.loads(res.stdout.splitlines()[-1])["failed"]
        assert failed and errors[0].endswith("[recorder]: " + failed.removeprefix("recorder: "))
        assert failed.startswith(f"recorder: cannot write bag {bag}: Permission denied (closed segment")
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        kept = len(meta["relative_file_paths"])
        assert kept >= 1 and failed.endswith("(closed segment 0 kept)" if kept == 1
                                             else f"(closed segments 0..{kept - 1} kept)")
        stamps = _stamps(bag)        # every closed segment reads back: a prefix of what was sent
        assert 50 <= len(stamps) == meta["message_count"] < 400
        assert stamps == [k * 2_000_000 for k in range(len(stamps))]
    finally:
        bag.chmod(0o755)


def test_writer_after_a_fault_raises_one_line_and_closes_quietly(tmp_path):
    """SegmentedBagWriter itself: a fault raises BagWriteError naming the bag; later writes raise
    it again; close() is quiet; the bag holds the segments published before."""
    bag = tmp_path / "bag"
    w = SegmentedBagWriter(bag, segment_seconds=3600.0)
    w.add_topic("/rotor_cmd", ROTOR_TYPE)
    for k in range(20):
        w.write("/rotor_cmd", k * 2_000_000, _rotor(k))
    w.flush()
    w.write("/rotor_cmd", 20 * 2_000_000, _rotor(20))
    # the open segment's directory vanishes (as on a disk that went away): closing it fails
    shutil.rmtree(bag / ".open_1")
    with pytest.raises(BagWriteError, match=rf"^cannot write bag {bag}: .*\(closed segment 0 kept\)$") as e:
        w.flush()
    assert "\n" not in str(e.value)
    with pytest.raises(BagWriteError):
        w.write("/rotor_cmd", 21 * 2_000_000, _rotor(21))
    w.close()
    assert _stamps(bag) == [k * 2_000_000 for k in range(20)]


# ------------------------------------------------------------------ reading a damaged bag
def _segmented_bag(path: Path, sizes: list[int], period_ns: int = 2_000_000) -> list[int]:
    """A bag of len(sizes) closed segments of /rotor_cmd, segment i starting at i s; -> stamps [ns]."""
    w = SegmentedBagWriter(path, segment_seconds=3600.0)
    w.add_topic("/rotor_cmd", ROTOR_TYPE)
    stamps = []
    for i, n in enumerate(sizes):
        step = min(period_ns, 1_000_000_000 // n)
        for k in range(n):
            ns = i * 1_000_000_000 + k * step
            w.write("/rotor_cmd", ns, _rotor(ns))
            stamps.append(ns)
        w.flush()
    return stamps


def test_summary_reads_around_a_truncated_and_a_missing_segment(tmp_path, capsys):
    """Segment 2 (~1.5 MiB: two MCAP chunks) cut at 80 %, segment 3 deleted: the summary counts
    what is intact and names both gaps, with their topics and spans; the CLI prints them."""
    bag = tmp_path / "bag"
    sizes = [500, 500, 9000, 500, 500]
    stamps = _segmented_bag(bag, sizes)
    seg2 = bag / "bag_2.mcap"
    seg2.write_bytes(seg2.read_bytes()[: int(seg2.stat().st_size * 0.8)])
    (bag / "bag_3.mcap").unlink()

    flight = read_flight(bag)
    got = flight.counts["/rotor_cmd"]
    intact2 = got - 1500                                 # segments 0, 1, 4 are whole
    assert 0 < intact2 < 9000                            # the first chunk of the cut segment is read
    assert np.allclose(flight.cmd.t, np.array(stamps[:1000 + intact2] + stamps[-500:]) * 1e-9)

    sm = summarize_bag(bag)
    assert sm["messages"] == got
    step2 = 1_000_000_000 // 9000
    assert sm["gaps"] == [
        {"topics": ["/rotor_cmd"], "from_s": round((2e9 + (intact2 - 1) * step2) * 1e-9, 6),
         "to_s": round((2e9 + 8999 * step2) * 1e-9, 6), "messages_lost": 9000 - intact2,
         "why": f"segment bag_2.mcap truncated ({intact2} of 9000 messages intact)"},
        {"topics": ["/rotor_cmd"], "from_s": 3.0, "to_s": 3.998, "messages_lost": 500,
         "why": "segment bag_3.mcap missing"}]
    assert sm["messages_lost"] == 9500 - intact2
    text = format_summary(sm)
    assert "GAP 3.000-3.998 s of /rotor_cmd: segment bag_3.mcap missing, 500 messages lost" in text
    assert analysis_main(["summary", str(bag)]) == 3   # partial: the figures cover what the bag holds
    assert "bag_2.mcap truncated" in capsys.readouterr().out


def test_one_file_bag_cut_short_reads_its_intact_chunks(tmp_path):
    """A one-file (indexed) bag cut at 80 %: rosbags refuses it; read_flight reads the intact
    chunks and reports the rest as one gap."""
    bag = tmp_path / "one"
    w = SegmentedBagWriter(bag, segment_seconds=0.0)
    w.add_topic("/rotor_cmd", ROTOR_TYPE)
    for k in range(12000):
        w.write("/rotor_cmd", k * 250_000, _rotor(k * 250_000))
    w.close()
    f = bag / "one_0.mcap"
    f.write_bytes(f.read_bytes()[: int(f.stat().st_size * 0.8)])
    with pytest.raises(Exception):  # noqa: B017 (any refusal by rosbags will do: which one is rosbags' business)
        with Reader(bag) as r:
            list(r.messages())
    sm = summarize_bag(bag)
    n = sm["messages"]
    assert 0 < n < 12000 and sm["messages_lost"] == 12000 - n
    (gap,) = sm["gaps"]
    assert gap["why"] == f"segment one_0.mcap truncated ({n} of 12000 messages intact)"
    assert gap["from_s"] == round((n - 1) * 250_000 * 1e-9, 6) and gap["to_s"] == round(11999 * 250_000 * 1e-9, 6)


# ------------------------------------------------------------------ datasets
def test_changed_shard_is_refused_by_training_and_remade_by_generate(tmp_path, capsys):
    """A shard rewritten with one changed value (still a valid npz): training refuses it in one line
    naming the file and both hashes; the same generate command re-makes exactly the original."""
    from gcnet_training.dataset import generate, iter_shards, load_trajectories, read_manifest
    from gcnet_training.train_cli import main as train_main

    out = tmp_path / "ds"
    args = dict(scenario="hover_nominal", count=2, out=out, workers=1, N=6, shard_size=1, seed=3, progress=False)
    generate(**args)
    entry = next(e for e in read_manifest(out)["shards"] if e["index"] == 1)
    shard = out / entry["file"]
    with np.load(shard) as z:
        original = {k: z[k] for k in z.files}
    arrays = {k: v.copy() for k, v in original.items()}
    arrays["u"][0, 0, 0] += 1e-3
    np.savez(shard, **arrays)
    changed = hashlib.sha256(shard.read_bytes()).hexdigest()
    assert changed != entry["sha256"]

    assert train_main(["--data", str(out), "--out", str(tmp_path / "run"), "--epochs", "1", "--no-export"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == (f"gcnet-train: error: shard {shard}: sha256 {changed} does not match the manifest's "
                   f"{entry['sha256']}; rerun the same gcnet-dataset generate command to re-make it")
    assert not (tmp_path / "run" / "checkpoint.pt").exists()

    generate(**args)
    assert f"{shard}: sha256 {changed} differs from the manifest's {entry['sha256']}" in capsys.readouterr().err
    with np.load(shard) as z:                                    # re-made: the same solves, the same arrays
        for k in z.files:
            np.testing.assert_array_equal(z[k], original[k], err_msg=k)
    assert len(list(iter_shards(out, verify=True))) == 2
    shard.unlink()                                               # a missing shard: refused, named
    with pytest.raises(ValueError, match=rf"shard {shard} listed in .* is missing"):
        load_trajectories(out, verify=True)
