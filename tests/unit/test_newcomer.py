"""What a newcomer meets first: --help everywhere, runs that stay out of the source tree, docs that
match the code, a flight in one file a viewer opens."""
import os
import subprocess
import sys
import time
from collections import Counter
from importlib.metadata import distributions
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from flight_analysis.bag_writer import SegmentedBagWriter
from flight_ros import messages as m
from quad_model import topics

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
OUR_PACKAGES = {p.parent.name for p in (ROOT / "src").glob("*/setup.py")}


def _console_scripts() -> list[str]:
    names = set()
    for d in distributions():
        if d.metadata["Name"] in OUR_PACKAGES:
            names |= {ep.name for ep in d.entry_points if ep.group == "console_scripts"}
    return sorted(names)


def _core_install_env(tmp_path: Path) -> dict[str, str]:
    """The environment of a core venv (``make setup``): every package that only requirements-train.txt
    brings is shadowed by a module whose import fails as a missing one does."""
    from gcnet_training.core_install import TRAINING_ONLY

    shadow = tmp_path.parent / f"{tmp_path.name}_core_shadow"
    for name in TRAINING_ONLY:
        (shadow / name).mkdir(parents=True, exist_ok=True)
        (shadow / name / "__init__.py").write_text(
            f"raise ModuleNotFoundError(\"No module named {name!r}\", name={name!r})\n")
    path = os.pathsep.join(p for p in (str(shadow), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path}


def test_core_install_shadow_really_hides_the_training_packages(tmp_path):
    env = _core_install_env(tmp_path)
    r = subprocess.run([sys.executable, "-c", "import casadi"], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode != 0 and "No module named 'casadi'" in r.stderr


def test_every_executable_answers_help_and_creates_nothing(tmp_path):
    """In a core venv (training packages missing): what answers --help there answers it everywhere."""
    scripts = _console_scripts()
    assert {"plant", "recorder", "replay", "flight_container", "flight-run", "flight-experiment",
            "flight-analysis", "gcnet-dataset", "gcnet-train"} <= set(scripts)
    env = {**_core_install_env(tmp_path), "ROS_DOMAIN_ID": str(210 + os.getpid() % 10),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    # a few at a time: each is a Python start-up and its imports
    from concurrent.futures import ThreadPoolExecutor

    def run(exe):
        return exe, subprocess.run([BIN / exe, "--help"], capture_output=True, text=True, timeout=120,
                                   cwd=tmp_path, env=env)

    with ThreadPoolExecutor(3) as pool:
        for exe, r in pool.map(run, scripts):
            assert r.returncode == 0 and "usage" in r.stdout.lower(), (exe, r.stdout[-400:], r.stderr[-400:])
    assert not any(tmp_path.iterdir()), list(tmp_path.iterdir())


TRAINING_USES = [  # a real use of each training command that needs a training-only package
    ["gcnet-dataset", "generate", "--scenario", "hover_nominal", "--count", "1", "--out", "d"],
    ["gcnet-train", "--data", "d", "--out", "r"],
    ["gcnet-eval", "--scenario", "hover_nominal", "--fresh", "1", "--fresh-cache", "c.npz", "--solve-only"],
    ["gcnet-export", "r", "--out", "m.onnx"],
    ["gcnet-ship", "--name", "x", "--run", "r", "--eval", "e"],
    ["gcnet-make", "--vehicle", "bebop", "--task", "hover", "--variant", "nominal", "--budget-minutes", "1",
     "--out", "m"],
]


@pytest.mark.parametrize("cmd", TRAINING_USES, ids=[c[0] for c in TRAINING_USES])
def test_training_commands_in_a_core_install_say_make_setup_train_in_one_line(tmp_path, cmd):
    env = _core_install_env(tmp_path)
    r = subprocess.run([BIN / cmd[0], *cmd[1:]], capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 3 and len(lines) == 1, (r.returncode, r.stderr[-600:])
    assert lines[0].startswith(f"{cmd[0]}: error:") and "`make setup-train`" in lines[0], lines
    assert "is not installed" in lines[0]
    assert not any(tmp_path.iterdir()), list(tmp_path.iterdir())   # failed before writing anything


def test_demo_and_ad_hoc_runs_write_only_to_ignored_folders():
    demo = next(line for line in (ROOT / "Makefile").read_text().splitlines() if "run headline" in line)
    assert "--out bags" in demo and "--reports out/reports" in demo
    probes = ["bags/headline/gcnet/metadata.yaml", "bags/headline/gcnet.run/summary.json",
              "out/reports/headline.md", "out/reports/README.md", "out/flights/report.md", "out/x_mcap/x.mcap"]
    r = subprocess.run(["git", "check-ignore", *probes], cwd=ROOT, capture_output=True, text=True)
    assert sorted(r.stdout.split()) == sorted(probes)
    # the defaults of the commands that write reports
    assert 'default="out/reports"' in (ROOT / "src/flight_campaigns/flight_campaigns/experiments.py").read_text()
    assert 'default="out/flights"' in (ROOT / "src/flight_analysis/flight_analysis/cli.py").read_text()


def test_docs_cover_every_topic():
    page = (ROOT / "docs" / "topics.md").read_text()
    for t in [*topics.TYPES, topics.READY, topics.START, topics.PROGRESS]:
        assert f"`{t}`" in page, t
    for msgtype in set(topics.TYPES.values()):
        assert msgtype.split("/")[-1] in page, msgtype


def test_export_gives_one_indexed_mcap_that_an_independent_reader_decodes(tmp_path):
    """A bag of several closed segments -> one MCAP file; the mcap + mcap-ros2-support libraries
    (not rosbags) find every topic and every message in it."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from flight_analysis.bag_export import export_mcap

    bag = SegmentedBagWriter(tmp_path / "flight", segment_seconds=0.01)
    for t in (topics.IMU, topics.STATE, topics.ROTOR_CMD):
        bag.add_topic("/" + t, topics.TYPES[t])
    for k in range(300):
        ns = k * 2_000_000
        bag.write("/imu", ns, serialize_message(m.imu_msg(ns, np.ones(3) * k, np.zeros(3))))
        bag.write("/state/odom", ns, serialize_message(m.odom_msg(ns, np.full(16, 0.1 * k), twist_body=True)))
        bag.write("/rotor_cmd", ns, serialize_message(m.rotor_msg(ns, np.full(4, 7000.0 + k))))
        if k % 100 == 0:
            time.sleep(0.02)  # a few segments
    bag.custom_data["recorder_messages"] = "900"
    bag.close()   # not finish(): the segments stay, as after a crash
    assert len(list((tmp_path / "flight").glob("*.mcap"))) > 1
    path = export_mcap(tmp_path / "flight", tmp_path / "one")
    assert "recorder_messages: '900'" in (tmp_path / "one" / "metadata.yaml").read_text()   # counts kept
    assert [p.name for p in (tmp_path / "one").glob("*.mcap")] == [path.name]
    counts, last = Counter(), {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is not None and reader.get_summary().chunk_indexes  # indexed
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            last[channel.topic] = decoded
    assert counts == {"/imu": 300, "/state/odom": 300, "/rotor_cmd": 300}
    assert last["/imu"].linear_acceleration.x == pytest.approx(299.0)
    assert list(last["/rotor_cmd"].name) == list(topics.ROTOR_JOINTS)
    with pytest.raises(FileExistsError):
        export_mcap(tmp_path / "flight", tmp_path / "one")
