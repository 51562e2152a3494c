"""Python launcher: start a scenario's graph (one process per node), wait until it is matched,
fly it to its end, stop everything, and return the bag and a summary.

Each run gets its own ROS domain id and localhost-only discovery, so runs never see each other.
A node that dies ends the run with an error naming it.
"""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from quad_model import topics

from .scenario import CONTROLLERS, Scenario, load_scenario

EXECUTABLES = {"plant": "plant", "mock_optitrack": "mock_optitrack", "ekf": "ekf_node",
               "moment_estimator": "moment_estimator", "gcnet_controller": "gcnet_controller",
               "dfbc_indi": "dfbc_indi", "recorder": "recorder"}


class LaunchError(RuntimeError):
    """The graph could not be started or run to its end; the message names the node and its log."""


@dataclass
class RunResult:
    """bag: the rosbag2 directory; run_dir: logs and params; summary: figures of the flight."""

    bag: Path
    run_dir: Path
    summary: dict
    wall_s: float


def _consumers(s: Scenario) -> dict[str, tuple[str, list[str]]]:
    """topic -> (publisher node, subscriber nodes) of this graph (the recorder is added later)."""
    ctrl = CONTROLLERS[s.controller["type"]]
    mocap_pub = "plant" if s.mocap_inline else "mock_optitrack"
    table = {
        topics.IMU: ("plant", ["ekf"] + (["moment_estimator"] if s.adaptive else [])
                     + (["dfbc_indi"] if ctrl == "dfbc_indi" else [])),
        topics.ROTOR_SPEEDS: ("plant", [ctrl] + (["moment_estimator"] if s.adaptive else [])),
        topics.GROUND_TRUTH: ("plant", [] if s.mocap_inline else ["mock_optitrack"]),
        topics.MOCAP_POSE: (mocap_pub, ["ekf"]),
        topics.STATE: ("ekf", [ctrl] + (["moment_estimator"] if s.adaptive else [])),
        topics.ROTOR_CMD: (ctrl, ["plant"]),
    }
    if s.adaptive:
        table[topics.MOMENT_EXT] = ("moment_estimator", [ctrl])
    return table


def _recorded_topics(s: Scenario) -> list[str]:
    """Every topic this graph publishes (the recorder waits for each to have its publisher)."""
    names = [topics.CLOCK, topics.EVENTS, topics.GROUND_TRUTH, *_consumers(s)]
    names.append(topics.TARGET if s.controller["type"] == "gcnet" else topics.REFERENCE)
    return list(dict.fromkeys(names))


def _prune(d: dict) -> dict:
    """Drop empty mappings: a params file cannot hold a parameter without a value."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            v = _prune(v)
            if not v:
                continue
        out[k] = v
    return out


def _free_domain_id() -> int:
    # Fast DDS ports stay below 65535 for ids up to 232; keep clear of the default 0
    return random.SystemRandom().randint(20, 220)


def _bin(name: str) -> str:
    path = Path(sys.executable).parent / name
    if not path.exists():
        raise LaunchError(f"executable {name!r} not found next to {sys.executable}; is the package installed?")
    return str(path)


class _Graph:
    """The running processes of one flight."""

    def __init__(self, run_dir: Path, env: dict):
        self.run_dir = run_dir
        self.env = env
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}

    def start(self, node: str, params_file: Path, extra: list[str] = ()) -> None:
        log = self.run_dir / f"{node}.log"
        cmd = [_bin(EXECUTABLES[node]), "--ros-args", "-r", f"__node:={node}", "--params-file", str(params_file),
               *extra]
        if node in os.environ.get("FLIGHT_PROFILE", "").split(","):
            # FLIGHT_PROFILE=plant,ekf writes run_dir/<node>.prof (cProfile) for bench/ to read
            cmd = [sys.executable, "-m", "cProfile", "-o", str(self.run_dir / f"{node}.prof"), *cmd]
        self.logs[node] = log
        self.procs[node] = subprocess.Popen(cmd, env=self.env, stdout=log.open("w"), stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, start_new_session=True)

    def dead(self, except_: tuple[str, ...] = ()) -> list[tuple[str, int]]:
        return [(n, p.returncode) for n, p in self.procs.items() if n not in except_ and p.poll() is not None]

    def tail(self, node: str, lines: int = 15) -> str:
        try:
            return "\n".join(self.logs[node].read_text().splitlines()[-lines:])
        except OSError:
            return ""

    def stop(self, node: str, timeout: float = 5.0) -> None:
        p = self.procs[node]
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def stop_all(self) -> None:
        for node in self.procs:
            if self.procs[node].poll() is None:
                self.procs[node].send_signal(signal.SIGINT)
        deadline = time.monotonic() + 5.0
        for p in self.procs.values():
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def run_scenario(scenario: Scenario | str | Path, out_dir: str | Path = "bags", run_name: str | None = None,
                 overrides: dict | None = None, match_timeout: float = 60.0, wall_timeout: float | None = None,
                 progress: bool = True, param_overrides: dict | None = None,
                 on_started=None) -> RunResult:
    """Fly one scenario through the ROS 2 graph; returns the bag path and the flight's summary.

    ``param_overrides``: {node: {param: value}} merged over the scenario's node parameters.
    ``on_started``: called with {node: subprocess.Popen} once the graph is matched (for monitors).
    Raises LaunchError naming the node when a node dies or the graph does not come up.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Empty

    from quad_sim import ros_io

    s = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, overrides)
    name = run_name or f"{s.name}_{time.strftime('%Y%m%d_%H%M%S')}"
    out = Path(out_dir)
    run_dir = out / f"{name}.run"
    bag = out / name
    if bag.exists():
        raise LaunchError(f"bag {bag} exists already; choose another run name or delete it")
    run_dir.mkdir(parents=True, exist_ok=True)
    params = s.node_parameters()
    params["recorder"].update(topics=_recorded_topics(s), bag_path=str(bag.resolve()), storage=(s.raw.get("record") or {}).get("storage", "mcap"),
                              segment_seconds=float((s.raw.get("record") or {}).get("segment_seconds", 1.0)))
    for node, extra in (param_overrides or {}).items():
        params.setdefault(node, {}).update(extra)
    params_file = run_dir / "params.yaml"
    params_file.write_text(yaml.safe_dump({n: {"ros__parameters": _prune(p)} for n, p in params.items()},
                                          sort_keys=False))
    (run_dir / "scenario.yaml").write_text(yaml.safe_dump(s.raw, sort_keys=False))

    domain = _free_domain_id()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1",
           "RCUTILS_COLORIZED_OUTPUT": "0"}
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(filter(None, [sys.prefix, os.environ.get("AMENT_PREFIX_PATH", "")]))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    graph = _Graph(run_dir, env)
    ctx = Context()
    from rclpy.signals import SignalHandlerOptions

    # no rclpy signal handlers here: Ctrl-C must raise KeyboardInterrupt so that the finally
    # below stops the graph (the nodes close their bags themselves on SIGINT)
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("flight_launcher", context=ctx)
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    from std_msgs.msg import String

    ready: set[str] = set()
    node.create_subscription(String, topics.READY, lambda m: ready.add(m.data), ros_io.LATCHED_QOS)
    t_wall0 = time.monotonic()
    bar = None
    try:
        graph.start("recorder", params_file)
        for n in s.nodes:
            graph.start(n, params_file)
        _wait_matched(node, executor, graph, s, ready, match_timeout)
        sim_t = [0.0]
        if progress:  # a Python take per tick: only for the progress bar
            node.create_subscription(Clock, topics.CLOCK,
                                     lambda m: sim_t.__setitem__(0, ros_io.stamp_ns(m.clock) * 1e-9),
                                     QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        start_pub = node.create_publisher(Empty, ros_io.START_TOPIC, ros_io.LATCHED_QOS)
        if on_started is not None:
            on_started(dict(graph.procs))
        start_pub.publish(Empty())
        if progress:
            from tqdm import tqdm
            # a terminal gets a live bar; a log file gets a line every ~10 s
            bar = tqdm(total=round(s.duration, 2), unit="sim s", desc=s.name, leave=False,
                       mininterval=0.5 if sys.stderr.isatty() else 10.0,
                       bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")
        limit = wall_timeout if wall_timeout is not None else 60.0 + 20.0 * s.duration
        while graph.procs["plant"].poll() is None:
            executor.spin_once(timeout_sec=0.1)
            if bar is not None:
                bar.update(round(min(sim_t[0], s.duration) - bar.n, 2))
            died = graph.dead(except_=("plant",))
            if died:
                n, rc = died[0]
                raise LaunchError(f"node {n!r} died (exit code {rc}) during the flight; log {graph.logs[n]}:\n"
                                  f"{graph.tail(n)}")
            if time.monotonic() - t_wall0 > limit:
                raise LaunchError(f"flight did not end within {limit:.0f} s of wall time; logs in {run_dir}")
        rc = graph.procs["plant"].returncode
        if rc != 0:
            raise LaunchError(f"node 'plant' exited with code {rc}; log {graph.logs['plant']}:\n{graph.tail('plant')}")
        # the recorder stops itself once the end event has arrived and the streams drained
        try:
            graph.procs["recorder"].wait(timeout=20.0)
        except subprocess.TimeoutExpired:
            graph.stop("recorder")
    finally:
        if bar is not None:
            bar.close()
        graph.stop_all()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    wall = time.monotonic() - t_wall0
    from flight_analysis.summary import summarize_bag

    summary = summarize_bag(bag)
    summary["wall_s"] = round(wall, 2)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return RunResult(bag, run_dir, summary, wall)


def _wait_matched(node, executor, graph: _Graph, s: Scenario, ready: set[str], timeout: float) -> None:
    """Block until every node has announced its subscriptions matched (flight/ready) and, as seen
    from here, every stream has its publisher and all its subscribers."""
    table = _consumers(s)
    deadline = time.monotonic() + timeout
    missing: list[str] = []
    while time.monotonic() < deadline:
        died = graph.dead()
        if died:
            n, rc = died[0]
            raise LaunchError(f"node {n!r} died (exit code {rc}) while the graph started; log {graph.logs[n]}:\n"
                              f"{graph.tail(n)}")
        missing = []
        for topic, (pub, subs) in table.items():
            name = "/" + topic
            n_pub, n_sub = node.count_publishers(name), node.count_subscribers(name)
            if n_pub < 1:
                missing.append(f"{name}: no publisher (expected {pub})")
            if n_sub < len(subs) + 1:  # + the recorder
                missing.append(f"{name}: {n_sub} of {len(subs) + 1} subscribers ({', '.join(subs + ['recorder'])})")
        waiting = sorted(set(graph.procs) - ready)
        if waiting:
            missing.append(f"not ready (inputs unmatched): {', '.join(waiting)}")
        if not missing:
            return
        executor.spin_once(timeout_sec=0.05)
    raise LaunchError(f"graph not matched within {timeout:.0f} s: " + "; ".join(missing) + f" (logs in {graph.run_dir})")
