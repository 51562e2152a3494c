"""flight-run --live: the flight streamed as it flies over the Foxglove WebSocket protocol
(flight_bringup.live_sink), best-effort, and a port in use refused in one line before the flight."""
import asyncio
import json
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import psutil
import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from flight_bringup.live_sink import LiveSink
from flight_ros.qos import LATCHED_QOS, STREAM_QOS, bag_qos

websockets = pytest.importorskip("websockets")

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
SUBPROTOCOL = "foxglove.sdk.v1"   # what foxglove-sdk 0.30 serves (the older foxglove.websocket.v1 is refused)
WATCH = {"/state/odom": "nav_msgs/msg/Odometry", "/rotor_cmd": "sensor_msgs/msg/JointState"}
DATA_HEAD = struct.Struct("<BIQ")   # opcode 0x01, subscription id, log time [ns]; then the payload


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Viewer(threading.Thread):
    """A Foxglove client in a thread: polls the port until the server is up, subscribes to the
    channels of ``watch`` (topic names), collects their message frames until the server closes."""

    def __init__(self, port: int, watch, deadline_s: float = 90.0, stop_after: int | None = None):
        super().__init__(daemon=True)
        self.port, self.watch, self.deadline, self.stop_after = port, set(watch), time.monotonic() + deadline_s, stop_after
        self.subprotocol = None
        self.channels: list[dict] = []
        self.control: list[dict] = []               # the server's text messages
        self.subs: dict[int, str] = {}              # subscription id -> topic
        self.got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in self.watch}
        self.bad_frames: list[bytes] = []
        self.subscribed = threading.Event()
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:   # reported by the test
            self.error = exc

    async def _main(self) -> None:
        while True:
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{self.port}", subprotocols=[SUBPROTOCOL])
                break
            except OSError:
                if time.monotonic() > self.deadline:
                    raise
                await asyncio.sleep(0.05)
        async with ws:
            self.subprotocol = ws.subprotocol
            # the server may advertise its channels over several messages: until the watched are in
            while not self.watch <= {c["topic"] for c in self.channels}:
                self._control(await ws.recv())
            wanted = list({c["topic"]: c for c in self.channels if c["topic"] in self.watch}.values())
            self.subs = {k + 1: c["topic"] for k, c in enumerate(wanted)}
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": k + 1, "channelId": c["id"]} for k, c in enumerate(wanted)]}))
            self.subscribed.set()
            try:
                while time.monotonic() < self.deadline:
                    msg = await asyncio.wait_for(ws.recv(), timeout=max(0.1, self.deadline - time.monotonic()))
                    if isinstance(msg, str):
                        self._control(msg)   # more control messages (advertise, status)
                        continue
                    if msg[0] != 0x01 or len(msg) < DATA_HEAD.size:
                        self.bad_frames.append(msg)
                        continue
                    _, sub, log_time = DATA_HEAD.unpack_from(msg)
                    self.got[self.subs[sub]].append((log_time, msg[DATA_HEAD.size:]))
                    if self.stop_after and all(len(v) >= self.stop_after for v in self.got.values()):
                        return
            except (websockets.ConnectionClosed, asyncio.TimeoutError):
                pass   # the flight ended: the live view closes with the recorder


    def _control(self, text: str) -> None:
        msg = json.loads(text)
        self.control.append(msg)
        if msg["op"] == "advertise":
            known = {c["id"] for c in self.channels}
            self.channels.extend(c for c in msg["channels"] if c["id"] not in known)


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _flight_run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flight_bringup.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_live_view_streams_the_flight_as_it_flies(tmp_path):
    port = _free_port()
    viewer = Viewer(port, WATCH)
    viewer.start()
    res = _flight_run("hover_point", "--set", "duration=3", "--out", str(tmp_path), "--name", "live",
                      "--live", str(port))
    viewer.join(30)
    assert res.returncode == 0, res.stderr[-3000:]
    assert f"live view: ws://127.0.0.1:{port} (open it in Foxglove: Open connection)" in res.stderr.splitlines()
    assert viewer.error is None, repr(viewer.error)
    assert not viewer.is_alive(), "the live view did not close with the flight"
    assert viewer.subprotocol == SUBPROTOCOL

    # every recorded topic is a channel: CDR messages, the ROS 2 definition as their schema
    bag = tmp_path / "live"
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    recorded = {t["topic_metadata"]["name"]: t["topic_metadata"]["type"] for t in meta["topics_with_message_count"]}
    advertised = {c["topic"]: c for c in viewer.channels}
    assert set(advertised) == set(recorded)
    for topic, c in advertised.items():
        assert (c["encoding"], c["schemaEncoding"], c["schemaName"]) == ("cdr", "ros2msg", recorded[topic]), c
    odom_def = advertised["/state/odom"]["schema"]
    assert odom_def.startswith("std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose")
    assert "\nMSG: geometry_msgs/Quaternion\n" in odom_def and "\nMSG: builtin_interfaces/Time\n" in odom_def
    assert advertised["/rotor_cmd"]["schema"].startswith("std_msgs/Header header\nstring[] name\n")

    # message frames of both subscriptions, while it flew: the bag's bytes, at the bag's log times
    assert not viewer.bad_frames
    in_bag = {t: {} for t in WATCH}
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in WATCH]
        for conn, t_ns, raw in reader.messages(connections=conns):
            in_bag[conn.topic][t_ns] = bytes(raw)
    # the recorder's last line says what it streamed and dropped (best-effort: a loaded machine may drop)
    log = (tmp_path / "live.run" / "container.log").read_text()
    streamed = re.search(rf"none dropped; live view ws://127\.0\.0\.1:{port}: (\d+) batches streamed, (\d+) dropped",
                         log)
    assert streamed, log[-2000:]
    dropped = int(streamed.group(2))
    ticks = 1500
    for topic, msgtype in WATCH.items():
        got = viewer.got[topic]
        assert len(got) >= 200, (topic, len(got), got[:1] and got[0][0], len(in_bag[topic]), streamed.group(0),
                                 viewer.subs, [(m["op"], [(c["id"], c["topic"]) for c in m.get("channels", [])])
                                               for m in viewer.control])
        times = [t for t, _ in got]
        assert times == sorted(set(times)), f"{topic}: log times not increasing"
        for t_ns, payload in got:
            assert in_bag[topic].get(t_ns) == payload, f"{topic} at {t_ns}: not the bag's message"
            assert _stamp_ns(TYPESTORE.deserialize_cdr(payload, msgtype)) == t_ns
    cmd = TYPESTORE.deserialize_cdr(viewer.got["/rotor_cmd"][-1][1], WATCH["/rotor_cmd"])
    assert list(cmd.name) == ["rotor_1", "rotor_2", "rotor_3", "rotor_4"] and len(cmd.velocity) == 4
    assert all(400.0 < w < 1100.0 for w in cmd.velocity), cmd.velocity   # rad/s: a hover's
    odom = TYPESTORE.deserialize_cdr(viewer.got["/state/odom"][-1][1], WATCH["/state/odom"])
    assert odom.pose.pose.position.z == pytest.approx(-1.5, abs=0.1)       # NED: 1.5 m up
    if not dropped:   # streamed to the flight's end
        assert viewer.got["/rotor_cmd"][-1][0] >= (ticks - 100) * 2_000_000
    assert int(streamed.group(1)) > 0
    custom = meta["custom_data"]
    assert (custom["live_batches"], custom["live_dropped"]) == streamed.groups()
    assert "Traceback" not in log + res.stderr
    # the live process ended with the recorder: no process of the run outlived the stop
    assert "notes" not in json.loads((tmp_path / "live.run" / "summary.json").read_text())


def test_a_live_port_in_use_is_refused_in_one_line_before_the_flight(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        res = _flight_run("hover_point", "--set", "duration=1", "--out", str(tmp_path), "--name", "x",
                          "--live", str(port), timeout=60)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, res.stderr
    assert lines == [f"flight-run: live view port {port} is in use"], res.stderr
    assert list(tmp_path.iterdir()) == []   # nothing started, nothing written


def test_the_recorder_refuses_a_live_port_in_use_in_one_line(tmp_path, ros_domain):
    """The recorder itself (the check of flight-run may race a server that starts after it)."""
    bag = tmp_path / "flight"
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros_domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        res = subprocess.run([sys.executable, "-c", "import sys; from flight_bringup.recorder_node import main; "
                              "sys.exit(main(sys.argv))", "--ros-args", "-p", f"bag:={bag}",
                              "-p", f"live_port:={port}"], capture_output=True, text=True, timeout=60, env=env)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, res.stderr
    assert lines == [f"recorder: live view port {port} is in use"], res.stderr
    assert not bag.exists()


def test_a_stalled_live_view_drops_its_batches_never_the_flights_time(tmp_path):
    """The recorder's end never waits: with the live process stopped (SIGSTOP), batches that do not
    fit its pipe are dropped and counted at once; a dropped batch's latched messages (events) go
    with the next batch that goes through, and a viewer that subscribes later gets them."""
    port = _free_port()
    sink = LiveSink(port, [("/rotor_cmd", WATCH["/rotor_cmd"], [bag_qos(STREAM_QOS)]),
                           ("/flight/events", "std_msgs/msg/String", [bag_qos(LATCHED_QOS)])],
                    latched=["/flight/events"])
    event = bytes(TYPESTORE.serialize_cdr(TYPESTORE.types["std_msgs/msg/String"](data='{"event": "x"}'),
                                          "std_msgs/msg/String"))
    os.kill(sink.proc.pid, signal.SIGSTOP)
    try:
        t0 = time.perf_counter()
        for k in range(100):   # ~100 kB each (distinct bytes: pickle would share equal ones), 10 MB in all
            sink.send([("/rotor_cmd", (k * 512 + i) * 2_000_000, os.urandom(200)) for i in range(512)])
        sink.send([("/flight/events", 777, event)])
        took = time.perf_counter() - t0
        assert took < 1.0, f"sending to a stalled live view took {took:.2f} s"
        assert sink.batches + sink.dropped == 101
        assert sink.batches <= 12 and sink.dropped >= 89   # a 1 MiB pipe holds ~10 of them
        assert sink.dropped_messages >= 89 * 512
    finally:
        os.kill(sink.proc.pid, signal.SIGCONT)
    time.sleep(0.5)   # the live process drains its pipe
    sink.send([("/rotor_cmd", 10**12, os.urandom(8))])   # goes through, with the dropped event
    viewer = Viewer(port, ["/flight/events"], deadline_s=20.0, stop_after=1)
    viewer.start()
    assert viewer.subscribed.wait(20)
    for k in range(40):   # the next batches: the live process serves the new subscriber what is latched
        if viewer.got["/flight/events"]:
            break
        sink.send([("/rotor_cmd", 10**12 + k + 1, os.urandom(8))])
        time.sleep(0.05)
    viewer.join(10)
    assert viewer.error is None, repr(viewer.error)
    assert viewer.got["/flight/events"] == [(777, event)]
    assert sink.close() == 0
    assert sink.summary() == (f"live view ws://127.0.0.1:{port}: {sink.batches} batches streamed, "
                              f"{sink.dropped} dropped ({sink.dropped_messages} messages)")


def test_the_live_view_dies_with_its_recorder_process(tmp_path):
    """A recorder's process killed outright (SIGKILL): its live process ends too (PR_SET_PDEATHSIG)."""
    code = ("import sys, time; from flight_bringup.live_sink import LiveSink; "
            "s = LiveSink(int(sys.argv[1]), [('/rotor_cmd', 'sensor_msgs/msg/JointState', [])]); "
            "print(s.proc.pid, flush=True); time.sleep(60)")
    port = _free_port()
    parent = subprocess.Popen([sys.executable, "-c", code, str(port)], stdout=subprocess.PIPE, text=True)
    try:
        live = psutil.Process(int(parent.stdout.readline()))
        assert live.is_running() and live.ppid() == parent.pid
        parent.kill()
        parent.wait(10)
        gone, _ = psutil.wait_procs([live], timeout=10)
        assert gone, "the live process outlived its parent"
    finally:
        parent.kill()
        parent.stdout.close()


def test_a_dead_live_view_costs_the_recorder_nothing_but_its_count():
    """The live process killed: the recorder's sends go on without raising, each batch counted
    dropped, and the last line says why."""
    sink = LiveSink(_free_port(), [("/rotor_cmd", WATCH["/rotor_cmd"], [bag_qos(STREAM_QOS)])])
    sink.send([("/rotor_cmd", 1, os.urandom(16))])
    os.kill(sink.proc.pid, signal.SIGKILL)
    sink.proc.wait(10)
    for k in range(3):
        sink.send([("/rotor_cmd", k + 2, os.urandom(16)), ("/rotor_cmd", k + 3, os.urandom(16))])
    assert (sink.batches, sink.messages, sink.dropped, sink.dropped_messages) == (1, 1, 3, 6)
    assert sink.close() == -signal.SIGKILL
    assert sink.summary().endswith("1 batches streamed, 3 dropped (6 messages); the live view process ended "
                                   "(exit code -9)")
