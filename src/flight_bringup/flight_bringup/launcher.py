"""Python launcher: start a scenario's graph, wait until it is matched, fly it to its end, stop
everything, and return the bag and a summary.

The arrangement of processes (``compose``, a scenario key and ``flight-run --compose``):

- ``all`` (default): every node, the recorder too, in one container process (intra-process
  delivery on one EventsExecutor; the bag is written by the recorder's writer process);
- ``chain``: plant, estimators and controller in one container, the recorder in its own process;
- ``separate``: one process per node, as ``ros2 run`` users start them.

Lockstep flights give the same streams in every arrangement. Each run gets its own ROS domain id
(held by a lock file while it flies, so parallel runs never share one) and localhost-only
discovery. A node that dies ends the run with an error naming it, unless the scenario's
``on_death`` says to fly on or respawn it; a scenario's ``faults`` are flown as
``flight_bringup.fault_runner`` describes (each node a fault targets runs in its own process).
Every run signs its controller's commands with a fresh key (``quad_model.guard``).
"""
from __future__ import annotations

import fcntl
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from quad_model import guard, topics

from .fault_runner import FaultRunner, NodeDied
from .scenario import ARRANGEMENTS, CONTROLLERS, Scenario, load_scenario

EXECUTABLES = {"plant": "plant", "mock_optitrack": "mock_optitrack", "ekf": "ekf_node",
               "moment_estimator": "moment_estimator", "gcnet_controller": "gcnet_controller",
               "dfbc_indi": "dfbc_indi", "recorder": "recorder", "rogue_commander": "rogue_commander"}
CONTAINER = "flight_container"
#: Fast DDS defaults of a run's processes (participant announcements every 250 ms: see the file)
FASTDDS_PROFILES = Path(__file__).resolve().parent.parent / "config" / "fastdds_profiles.xml"
# where Fast DDS looks for a default profile file: 2.x (Jazzy's 2.14) reads the first, 3.x the second
FASTDDS_PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
_USER_PROFILES = {var: os.environ.get(var) for var in FASTDDS_PROFILE_VARS}   # before we set ours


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
    ctrl = s.controller_node
    moment = ["moment_estimator"] if s.adaptive else []
    subs = {topics.IMU: ["ekf", *moment] + (["dfbc_indi"] if ctrl == "dfbc_indi" else []),
            topics.ROTOR_SPEEDS: [ctrl, *moment],
            topics.GROUND_TRUTH: [] if s.mocap_inline else ["mock_optitrack"],
            topics.MOCAP_POSE: ["ekf"], topics.STATE: [ctrl, *moment], topics.ROTOR_CMD: ["plant"],
            topics.MOMENT_EXT: [ctrl]}
    return {topic: (pub, subs[topic]) for topic, pub in s.publishers().items()}


def _remote_subscribers(s: Scenario, proc_of: dict[str, str]) -> dict[str, tuple[str, list[str]]]:
    """topic -> (publisher node, its subscribers in other processes, the recorder included): the
    ones DDS must match (each node subscribes its own reader; those in the publisher's container
    are served intra-process)."""
    return {topic: (pub, [n for n in [*subs, "recorder"] if proc_of[n] != proc_of[pub]])
            for topic, (pub, subs) in _consumers(s).items()}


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


def processes(s: Scenario, compose: str) -> dict[str, list[str]]:
    """Process name -> the nodes it runs, for an arrangement of ARRANGEMENTS; the nodes that
    faults target (``Scenario.isolated``) and a rogue commander get processes of their own."""
    apart = s.isolated
    nodes = [n for n in [*s.nodes, "recorder"] if n not in apart]
    if compose == "all":
        procs = {"container": nodes}
    elif compose == "chain":
        procs = {"container": nodes[:-1], "recorder": ["recorder"]}
    elif compose == "separate":
        procs = {n: [n] for n in nodes}
    else:
        raise LaunchError(f"unknown process arrangement {compose!r}; use one of {list(ARRANGEMENTS)}")
    procs.update({n: [n] for n in apart})
    if any(f.kind == "rogue" for f in s.faults):
        procs["rogue_commander"] = ["rogue_commander"]
    return procs


class DomainLease:
    """A ROS domain id held by an exclusive lock file for as long as a run flies."""

    def __init__(self) -> None:
        lock_dir = Path(os.environ.get("XDG_RUNTIME_DIR") or "/tmp") / "gcnet-flight-domains"
        lock_dir.mkdir(parents=True, exist_ok=True)
        # Fast DDS ports stay below 65535 for ids up to 232; keep clear of the default 0
        ids = list(range(20, 221))
        random.SystemRandom().shuffle(ids)
        for domain in ids:
            f = (lock_dir / f"{domain}.lock").open("w")
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.close()
                continue
            self.domain, self._file = domain, f
            return
        raise LaunchError(f"no free ROS domain id: every lock in {lock_dir} is held")

    def release(self) -> None:
        self._file.close()


def _bin(name: str) -> str:
    path = Path(sys.executable).parent / name
    if not path.exists():
        raise LaunchError(f"executable {name!r} not found next to {sys.executable}; is the package installed?")
    return str(path)


class _Graph:
    """The running processes of one flight."""

    def __init__(self, run_dir: Path, env: dict, dds_always: bool = False):
        self.run_dir = run_dir
        self.env = env
        #: every container publishes everything on DDS (a respawned peer must find it in the history)
        self.dds_always = dds_always
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}

    def start(self, proc: str, nodes: list[str], params_file: Path, composed: bool,
              extra_args: tuple[str, ...] = ()) -> None:
        """Start process ``proc`` running ``nodes``: a container, or the one node's executable
        (``extra_args``: more --ros-args, e.g. a respawn's start_after); a restart appends to its log."""
        log = self.run_dir / f"{proc}.log"
        if composed:
            # a recorder in another process must get every message from the first tick on
            dds = [] if "recorder" in nodes and not self.dds_always else ["--dds-always"]
            cmd = [_bin(CONTAINER), "--nodes", ",".join(nodes), *dds, "--ros-args", "--params-file", str(params_file)]
        else:
            cmd = [_bin(EXECUTABLES[nodes[0]]), "--ros-args", "-r", f"__node:={nodes[0]}",
                   "--params-file", str(params_file)]
        cmd += list(extra_args)
        if proc in os.environ.get("FLIGHT_PROFILE", "").split(","):
            # FLIGHT_PROFILE=container,plant writes run_dir/<process>.prof (cProfile) for bench/ to read
            cmd = [sys.executable, "-m", "cProfile", "-o", str(self.run_dir / f"{proc}.prof"), *cmd]
        self.logs[proc] = log
        out = log.open("a" if proc in self.procs else "w")
        self.procs[proc] = subprocess.Popen(cmd, env=self.env, stdout=out, stderr=subprocess.STDOUT,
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


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def run_scenario(scenario: Scenario | str | Path, out_dir: str | Path = "bags", run_name: str | None = None,
                 overrides: dict | None = None, match_timeout: float = 60.0, wall_timeout: float | None = None,
                 progress: bool = True, param_overrides: dict | None = None,
                 on_started=None, compose: str | None = None) -> RunResult:
    """Fly one scenario through the ROS 2 graph; returns the bag path and the flight's summary.

    ``compose``: the process arrangement (ARRANGEMENTS; default the scenario's ``compose`` key,
    default ``all``). ``param_overrides``: {node: {param: value}} merged over the
    scenario's node parameters. ``on_started``: called with {process: subprocess.Popen} once
    the graph is matched (for monitors).
    Raises LaunchError naming the node when a node dies or the graph does not come up.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Empty

    from flight_ros.params import format_counts
    from flight_ros.qos import LATCHED_QOS

    s = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, overrides)
    name = run_name or f"{s.name}_{time.strftime('%Y%m%d_%H%M%S')}"
    out = Path(out_dir)
    run_dir = out / f"{name}.run"
    bag = out / name
    if bag.exists():
        raise LaunchError(f"bag {bag} exists already; choose another run name or delete it")
    run_dir.mkdir(parents=True, exist_ok=True)
    params = s.node_parameters()
    params["recorder"].update(topics=_recorded_topics(s), bag=str(bag.resolve()), storage=(s.raw.get("record") or {}).get("storage", "mcap"),
                              segment_seconds=float((s.raw.get("record") or {}).get("segment_seconds", 1.0)),
                              # every node but the plant reports its compute time once it has seen the end
                              expect_timing=",".join([n for n in s.nodes if n != "plant"] + ["recorder"]))
    key = guard.new_key()
    params["plant"]["command_key"] = key
    params[s.controller_node]["command_key"] = key
    for f in s.faults:
        if f.kind == "rogue":
            params["rogue_commander"] = {"at": f.at, "duration": f.duration, "rpm": f.rpm,
                                         "rotor_limits": s.rotor_limits, "index": f.index}
    for node, extra in (param_overrides or {}).items():
        params.setdefault(node, {}).update(extra)
    params_file = run_dir / "params.yaml"
    params_file.write_text(yaml.safe_dump({n: {"ros__parameters": _prune(p)} for n, p in params.items()},
                                          sort_keys=False))
    (run_dir / "scenario.yaml").write_text(yaml.safe_dump(s.raw, sort_keys=False))

    compose = compose or s.compose
    procs = processes(s, compose)
    lease = DomainLease()
    domain = lease.domain
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1",
           "RCUTILS_COLORIZED_OUTPUT": "0"}
    for var in FASTDDS_PROFILE_VARS:   # a user's own profile file wins
        env[var] = _USER_PROFILES.get(var) or str(FASTDDS_PROFILES)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(filter(None, [sys.prefix, os.environ.get("AMENT_PREFIX_PATH", "")]))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    # the launcher's own participant too (it takes the file at its first participant)
    for var in FASTDDS_PROFILE_VARS:
        os.environ.setdefault(var, env[var])
    graph = _Graph(run_dir, env, dds_always=bool(s.isolated))
    proc_of = {n: p for p, ns in procs.items() for n in ns}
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
    node.create_subscription(String, topics.READY, lambda m: ready.add(m.data), LATCHED_QOS)
    t_wall0 = time.monotonic()
    bar = None
    faults: FaultRunner | None = None
    # a SIGTERM to whoever flies this run (a sweep, a CI job) stops its graph as Ctrl-C does:
    # without it Python exits at once and the nodes' processes fly on, orphaned
    prev_term = (signal.signal(signal.SIGTERM, _interrupt)
                 if threading.current_thread() is threading.main_thread() else None)
    try:
        # the recorder first, so that it is up before the first message
        def composed(proc: str) -> bool:
            return compose != "separate" and proc in ("container", "recorder")

        def restart(proc: str, extra_args: list[str]) -> None:
            expect = format_counts({"/" + topic: len(remote) for topic, (pub, remote)
                                    in _remote_subscribers(s, proc_of).items() if proc_of[pub] == proc})
            graph.start(proc, procs[proc], params_file, composed(proc),
                        (*extra_args, "-p", f"expect_subscribers:={expect}"))

        faults = FaultRunner(node, graph, s, proc_of, restart, ready)
        for proc in sorted(procs, key=lambda p: "recorder" not in procs[p]):
            graph.start(proc, procs[proc], params_file, composed(proc))
        # with faults, the launcher's own events (fault, node_died) must reach the bag
        _wait_matched(node, executor, graph, s, ready, match_timeout, proc_of,
                      [faults.pub_event] if s.faults or s.on_death else [])
        sim_t = [0.0]
        if progress:  # 10 Hz of sim time, not /clock: a subscriber per tick would cost the graph
            node.create_subscription(Clock, topics.PROGRESS,
                                     lambda m: sim_t.__setitem__(0, m.clock.sec + 1e-9 * m.clock.nanosec),
                                     QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        start_pub = node.create_publisher(Empty, topics.START, LATCHED_QOS)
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
        plant_proc, rec_proc = proc_of["plant"], proc_of["recorder"]
        while graph.procs[plant_proc].poll() is None:
            executor.spin_once(timeout_sec=0.1)
            if bar is not None:
                bar.update(round(min(sim_t[0], s.duration) - bar.n, 2))
            try:
                faults.check_deaths(ignore=(plant_proc,))
            except NodeDied as exc:
                t_end = time.monotonic() + 0.5   # the node_died event reaches the recorder first
                while time.monotonic() < t_end:
                    executor.spin_once(timeout_sec=0.05)
                raise LaunchError(str(exc)) from None
            if time.monotonic() - t_wall0 > limit:
                raise LaunchError(f"flight did not end within {limit:.0f} s of wall time; logs in {run_dir}")
        rc = graph.procs[plant_proc].returncode
        if rc != 0:
            raise LaunchError(f"process {plant_proc!r} (the plant) exited with code {rc}; log "
                              f"{graph.logs[plant_proc]}:\n{graph.tail(plant_proc)}")
        # the recorder stops itself once the end event has arrived and the streams drained
        try:
            graph.procs[rec_proc].wait(timeout=20.0)
        except subprocess.TimeoutExpired:
            graph.stop(rec_proc)
    finally:
        if bar is not None:
            bar.close()
        if faults is not None:
            faults.close()
        graph.stop_all()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        lease.release()
        if prev_term is not None:
            signal.signal(signal.SIGTERM, prev_term)
    wall = time.monotonic() - t_wall0
    from flight_analysis.summary import summarize_bag

    summary = summarize_bag(bag)
    summary["wall_s"] = round(wall, 2)
    summary["processes"] = {p: ns for p, ns in procs.items()}
    summary["compose"] = compose
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return RunResult(bag, run_dir, summary, wall)


def _wait_matched(node, executor, graph: _Graph, s: Scenario, ready: set[str], timeout: float,
                  proc_of: dict[str, str], own: list = ()) -> None:
    """Block until every node has announced its subscriptions matched (flight/ready) and, as seen
    from here, every stream has its publisher and each subscriber in another process than its
    publisher (subscribers in the publisher's own container are served intra-process), and each
    of the launcher's ``own`` publishers (its fault events) reaches the recorder."""
    table = _remote_subscribers(s, proc_of)
    deadline = time.monotonic() + timeout
    missing: list[str] = []
    while time.monotonic() < deadline:
        died = graph.dead()
        if died:
            n, rc = died[0]
            raise LaunchError(f"process {n!r} died (exit code {rc}) while the graph started; log {graph.logs[n]}:\n"
                              f"{graph.tail(n)}")
        missing = []
        for topic, (pub, remote) in table.items():
            name = "/" + topic
            n_pub, n_sub = node.count_publishers(name), node.count_subscribers(name)
            if n_pub < 1:
                missing.append(f"{name}: no publisher (expected {pub})")
            if n_sub < len(remote):
                missing.append(f"{name}: {n_sub} of {len(remote)} subscribers ({', '.join(remote)})")
        for pub in own:
            if pub.get_subscription_count() < 1:
                missing.append(f"{pub.topic_name} of the launcher: no subscriber yet (recorder)")
        waiting = sorted(set(proc_of) - ready)
        if waiting:
            missing.append(f"not ready (inputs unmatched): {', '.join(waiting)}")
        if not missing:
            return
        executor.spin_once(timeout_sec=0.05)
    raise LaunchError(f"graph not matched within {timeout:.0f} s: " + "; ".join(missing) + f" (logs in {graph.run_dir})")
