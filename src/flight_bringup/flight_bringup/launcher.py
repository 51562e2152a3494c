"""Python launcher: start a scenario's graph, wait until it is matched, fly it to its end, stop
everything, and return the bag and a summary.

The arrangement of processes (``compose``, a scenario key and ``flight-run --compose``):

- ``all`` (default): every node, the recorder too, in one container process (intra-process
  delivery on one EventsExecutor; the bag is written by the recorder's writer process);
- ``chain``: plant, estimators and controller in one container, the recorder in its own process;
- ``separate``: one process per node, as ``ros2 run`` users start them.

Lockstep flights give the same streams in every arrangement. Each run gets its own ROS domain id
and localhost-only discovery (``DomainLease``: a lock that every process of the run holds, so
that no other run takes the domain while any of them lives). A node that dies ends the run with
an error naming it, unless the scenario's ``on_death`` says to fly on or respawn it; a
scenario's ``faults`` are flown as ``flight_bringup.fault_runner`` describes (each node a fault
targets runs in its own process). Every run signs its controller's commands with a fresh key
(``quad_model.guard``).

A run's outcome is what happened. A flight ends by its scenario's rule (its duration, or a
crash) or early: a signal to the launcher (``RunInterrupted``) or to a process of the run, a
node's death (``on_death: end``), the bag writer's death or a storage fault (the recorder's
``record_failed`` event). Every early end stops the plant first (its ``end`` event, reason
``interrupted: ...``, reaches the recorder, which drains it into the bag), then the rest; where
no ``end`` event made it into the bag (the plant's process was killed, the writer died) the
launcher appends one with the reason it saw; the summary says ``interrupted: <reason>`` and the
run raises ``RunFailed`` (or ``RunInterrupted``), each carrying the ``RunResult``. The run's
processes die with the launcher, even a SIGKILLed one (``flight_bringup.lifetime``).
"""
from __future__ import annotations

import fcntl
import json
import os
import random
import select
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from flight_ros.node import SignedPublisher
from quad_model import guard, topics

from .fault_runner import FaultRunner, NodeDied
from .lifetime import RUN_FDS_ENV, die_with_parent
from .scenario import ARRANGEMENTS, Scenario, load_scenario
from .wiring import executable

CONTAINER = "flight_container"
#: the launcher's own node: the sender of flight/start and flight/fault_ack
LAUNCHER_NODE = "flight_launcher"
#: Fast DDS defaults of a run's processes (participant announcements every 250 ms: see the file)
FASTDDS_PROFILES = Path(__file__).resolve().parent.parent / "config" / "fastdds_profiles.xml"
# where Fast DDS looks for a default profile file: 2.x (Jazzy's 2.14) reads the first, 3.x the second
FASTDDS_PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
_USER_PROFILES = {var: os.environ.get(var) for var in FASTDDS_PROFILE_VARS}   # before we set ours


#: flight-run's exit status: the flight ended by its scenario's rule without / with a crash, the
#: input was refused before anything flew (scenario, output directory, run name), the run failed
#: or ended early; a signal to flight-run itself gives 128 + its number (130 Ctrl-C, 143 SIGTERM)
EXIT_FINISHED, EXIT_CRASHED, EXIT_BAD_INPUT, EXIT_FAILED = 0, 1, 2, 3
#: s the plant's process gets to end its flight and (composed) its recorder to drain; the
#: container's own grace is 5 s (flight_ros.container.STOP_GRACE)
PLANT_STOP_S = 10.0
#: s the recorder gets to finish by itself once the plant has ended
RECORDER_DRAIN_S = 20.0
#: s every process of the run (the bag writer too) gets to be gone before the launcher reads the bag
GONE_S = 10.0


class LaunchError(RuntimeError):
    """The graph could not be started or run to its end; the message names the node and its log.
    ``exit_code``: flight-run's status for it."""

    exit_code = EXIT_FAILED


class BadInput(LaunchError):
    """Refused before anything was started (output directory, run name): nothing was written."""

    exit_code = EXIT_BAD_INPUT


@dataclass
class RunResult:
    """bag: the rosbag2 directory; run_dir: logs and params; summary: figures of the flight."""

    bag: Path
    run_dir: Path
    summary: dict
    wall_s: float


class RunFailed(LaunchError):
    """The flight ended early (a node's death, a killed process, a storage fault, a timeout):
    the message says why in one line (plus, for a dead node, its log's tail); ``result``: the
    run as far as it went (its summary says ``interrupted: <reason>``)."""

    def __init__(self, message: str, result: RunResult):
        super().__init__(message)
        self.result = result

    def __reduce__(self):   # across a process pool (flight-experiment --jobs)
        return type(self), (str(self), self.result)


class RunInterrupted(KeyboardInterrupt):
    """The launcher itself got SIGINT or SIGTERM; the graph was stopped in order and ``result``
    holds the run as far as it went (None: stopped before its graph started)."""

    def __init__(self, signum: int, result: RunResult | None = None):
        super().__init__(f"{signal.Signals(signum).name} to the launcher")
        self.signum, self.result = signum, result

    def __reduce__(self):
        return type(self), (self.signum, self.result)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def _remote_subscribers(s: Scenario, proc_of: dict[str, str]) -> dict[str, tuple[str, list[str]]]:
    """Stream topic -> (publisher node, its subscribers in other processes, the recorder included):
    the ones DDS must match (each node subscribes its own reader; those in the publisher's
    container are served intra-process)."""
    return {topic: (pub, [n for n in [*subs, "recorder"] if proc_of[n] != proc_of[pub]])
            for topic, (pub, subs) in s.wiring.consumers().items()}


def _recorded_topics(s: Scenario) -> list[str]:
    """Every topic this graph's nodes publish (``Wiring.recorded``; the recorder waits for each to
    have its publisher), ``name=pkg/msg/Type`` for one outside quad_model.topics.TYPES."""
    return [t if t in topics.TYPES else f"{t}={s.wiring.types[t]}" for t in s.wiring.recorded()]


def senders(s: Scenario) -> str:
    """The ``senders`` parameter of the run's nodes: topic=node for every signed topic, the node(s)
    (or the launcher) whose messages on it count (guard.StreamGate refuses a signed one from any
    other): what each node declares it publishes (``Wiring.senders``), the launcher's go and acks."""
    table = {**s.wiring.senders(), topics.START: LAUNCHER_NODE, topics.FAULT_ACK: LAUNCHER_NODE}
    return ",".join(f"{t}={n}" for t, n in sorted(table.items()))


class _PlainDumper(yaml.SafeDumper):
    """YAML without anchors and aliases: rcl refuses a params file that has them ("Will not support
    aliasing"), and two nodes given one value (the plant's and mock_optitrack's mocap) would get one."""

    def ignore_aliases(self, data) -> bool:
        return True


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


#: the machine-wide directory of the domain locks (every user's runs share the DDS ports)
LOCK_DIR_ENV = "FLIGHT_DOMAIN_LOCK_DIR"


def lock_dir() -> Path:
    return Path(os.environ.get(LOCK_DIR_ENV) or Path(tempfile.gettempdir()) / "gcnet-flight-domains")


class DomainLease:
    """A ROS domain id, held by a lock (flock) on its file in ``lock_dir()``.

    DDS ports are the machine's, so the directory is shared by every local user: made sticky and
    world-writable (mode 1777, as /tmp). Lock files are opened read-only (flock needs no write
    access), so another user's file locks as well as one's own; a domain whose file cannot be
    opened at all counts as taken. The launcher passes the descriptor to every process of the
    run (``fd``): the kernel frees the domain only when the last of them has ended, so a
    SIGKILLed launcher whose nodes are still shutting down does not give it away."""

    def __init__(self, directory: Path | None = None) -> None:
        directory = Path(directory or lock_dir())
        _shared_dir(directory)
        # Fast DDS ports stay below 65535 for ids up to 232; keep clear of the default 0
        ids = list(range(20, 221))
        random.SystemRandom().shuffle(ids)
        unopenable = 0
        for domain in ids:
            fd = _open_lock(directory / f"{domain}.lock")
            if fd is None:
                unopenable += 1
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            self.domain, self.fd = domain, fd
            return
        extra = f" ({unopenable} of them cannot be opened by this user)" if unopenable else ""
        raise LaunchError(f"no free ROS domain id: every lock in {directory} is held{extra}")

    def release(self) -> None:
        """Close the launcher's descriptor (the domain is free once the run's processes have ended too)."""
        fd, self.fd = self.fd, -1
        if fd >= 0:
            os.close(fd)


def _shared_dir(d: Path) -> None:
    """Make the lock directory as /tmp is: mode 1777; one line (LaunchError) where that cannot be."""
    try:
        d.mkdir(parents=True)
        os.chmod(d, 0o1777)   # mkdir's mode is cut by the umask
    except FileExistsError:
        pass
    except OSError as exc:
        raise LaunchError(f"cannot make the domain lock directory {d}: {exc.strerror or exc}") from None
    try:
        st = os.lstat(d)
        if not stat.S_ISDIR(st.st_mode):
            raise LaunchError(f"domain lock directory {d} is not a directory; remove it or set {LOCK_DIR_ENV}")
        if st.st_uid == os.geteuid() and stat.S_IMODE(st.st_mode) != 0o1777:
            os.chmod(d, 0o1777)   # ours, from an older version: open it to the machine's other users
    except OSError as exc:
        raise LaunchError(f"cannot use the domain lock directory {d}: {exc.strerror or exc}") from None


def _open_lock(path: Path) -> int | None:
    """A read-only descriptor of a domain's lock file (made if missing, readable by all); None
    where it cannot be opened (another user's unreadable file, a directory we may not write)."""
    for _ in range(2):
        try:
            return os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
        except FileNotFoundError:
            pass
        except OSError:
            return None
        try:
            fd = os.open(path, os.O_RDONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644)
        except FileExistsError:
            continue   # made by another run meanwhile: open that one
        except OSError:
            return None
        try:
            os.fchmod(fd, 0o644)   # whatever the umask: other users must be able to open it too
        except OSError:
            pass
        return fd
    return None


def _bin(name: str) -> str:
    """The executable ``name``: next to this Python (the venv's), else on PATH (a plug-in installed elsewhere)."""
    path = Path(sys.executable).parent / name
    if path.exists():
        return str(path)
    found = shutil.which(name)
    if found is None:
        raise LaunchError(f"executable {name!r} not found next to {sys.executable} or on PATH; is its package installed?")
    return found


class _Graph:
    """The running processes of one flight."""

    def __init__(self, run_dir: Path, env: dict, dds_always: bool = False, run_fds: tuple[int, ...] = (),
                 key: tuple[str, set[str]] = ("", set())):
        self.run_dir = run_dir
        #: (the run's key, hex; the nodes whose processes get it)
        self.key = key
        self.env = env
        #: every container publishes everything on DDS (a respawned peer must find it in the history)
        self.dds_always = dds_always
        #: descriptors every process of the run holds (the domain lock, the lifeline's write end)
        self.run_fds = run_fds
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
            cmd = [_bin(executable(nodes[0])), "--ros-args", "-r", f"__node:={nodes[0]}",
                   "--params-file", str(params_file)]
        cmd += list(extra_args)
        if proc in os.environ.get("FLIGHT_PROFILE", "").split(","):
            # FLIGHT_PROFILE=container,plant writes run_dir/<process>.prof (cProfile) for bench/ to read
            cmd = [sys.executable, "-m", "cProfile", "-o", str(self.run_dir / f"{proc}.prof"), *cmd]
        self.logs[proc] = log
        out = log.open("a" if proc in self.procs else "w")
        # each process dies with the launcher (SIGTERM: it ends its flight and closes its bag), even
        # a SIGKILLed one; started from the launcher's main thread (the death signal follows the
        # thread that forked), and holds the run's descriptors as long as it lives
        env, fds, key_fd = self.env, self.run_fds, None
        if self.key[0] and set(nodes) & self.key[1]:
            key_fd = guard.key_pipe(self.key[0])
            env, fds = {**env, guard.KEY_FD_ENV: str(key_fd)}, (*fds, key_fd)
        try:
            self.procs[proc] = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                                stdin=subprocess.DEVNULL, start_new_session=True,
                                                pass_fds=fds, preexec_fn=die_with_parent(signal.SIGTERM))
        finally:
            out.close()   # the child has its own copies
            if key_fd is not None:
                os.close(key_fd)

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

    def stop_all(self, first: tuple[str, ...] = (), hurry=lambda: False, keep_waiting=lambda: True) -> None:
        """Stop every process: those in ``first`` one after the other, each waited for (the
        plant, whose end event the recorder must get, then the recorder, which drains it), then
        the rest at once; SIGKILL for any that outstays its time or once ``hurry()`` is true
        (a second Ctrl-C). ``keep_waiting()``: false once the recorder need not be given its
        drain time (no end event is coming: the plant's process was killed)."""
        budgets = {first[0]: PLANT_STOP_S} if first else {}
        if len(first) > 1:
            budgets[first[1]] = RECORDER_DRAIN_S
        for proc in dict.fromkeys(first):
            p = self.procs.get(proc)
            if p is None:
                continue
            if p.poll() is None and proc == first[0]:
                p.send_signal(signal.SIGINT)
            since = time.monotonic()   # (events on their way get a second in any case)
            pointless = ((lambda: False) if proc == first[0]
                         else (lambda: time.monotonic() - since > 1.0 and not keep_waiting()))
            if not self._wait(p, budgets.get(proc, 5.0), lambda: hurry() or pointless()):
                # the plant: a second signal, it stops at once (still closing its bag); the
                # recorder: it did not finish by itself, it closes its bag now
                p.send_signal(signal.SIGINT)
                self._wait(p, 3.0, lambda: False)
            if p.poll() is None:
                p.kill()
                p.wait()
        rest = [p for n, p in self.procs.items() if n not in first and p.poll() is None]
        for p in rest:
            p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 5.0
        for p in rest:
            if not self._wait(p, max(0.1, deadline - time.monotonic()), hurry):
                p.kill()
                p.wait()

    @staticmethod
    def _wait(p: subprocess.Popen, timeout: float, hurry) -> bool:
        """Wait up to ``timeout`` s for p to end (less once hurry() is true); -> it has ended."""
        deadline = time.monotonic() + timeout
        while p.poll() is None:
            if hurry() or time.monotonic() > deadline:
                return False
            try:
                p.wait(0.05)
            except subprocess.TimeoutExpired:
                pass
        return True


#: the signals _interrupt has raised on, in this process
_signalled: list[int] = []


def _interrupt(signum, frame) -> None:
    _signalled.append(signum)
    raise RunInterrupted(signum)


def _signame(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _exit_words(rc: int) -> str:
    return f"was killed by {_signame(-rc)}" if rc < 0 else f"exited with code {rc}"


def _run_env(domain: int, run_fds: tuple[int, ...]) -> dict[str, str]:
    """The environment of the run's processes: its domain on this host only, one BLAS thread, the
    run's descriptors, the Fast DDS profile (a user's own file wins); the launcher's own
    participant takes the same discovery range and profile."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1",
           "RCUTILS_COLORIZED_OUTPUT": "0", RUN_FDS_ENV: ",".join(map(str, run_fds))}
    for var in FASTDDS_PROFILE_VARS:
        env[var] = _USER_PROFILES.get(var) or str(FASTDDS_PROFILES)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(filter(None, [sys.prefix, os.environ.get("AMENT_PREFIX_PATH", "")]))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    # the launcher's own participant too (it takes the file at its first participant)
    for var in FASTDDS_PROFILE_VARS:
        os.environ.setdefault(var, env[var])
    return env


def _prepare_run(s: Scenario, out: Path, run_name: str | None,
                 param_overrides: dict | None) -> tuple[str, Path, Path, Path, str]:
    """The run's name, bag path, run folder (made here: two runs of one name never share files),
    its params.yaml (every node's parameters, the senders, the overrides) and the run's key.
    Raises BadInput before anything is written where the folder or the name cannot be had."""
    name = run_name or f"{s.name}_{time.strftime('%Y%m%d_%H%M%S')}"
    run_dir = out / f"{name}.run"
    bag = out / name
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"cannot create output directory {out}: {exc.strerror or exc}") from None
    if bag.exists():
        raise BadInput(f"bag {bag} exists already; choose another run name or delete it")
    try:
        # made here or not at all: two runs of one name never write into each other's files
        run_dir.mkdir()
    except FileExistsError:
        raise BadInput(f"run {name!r} exists already in {out} ({run_dir}); choose another run name "
                       "or delete it") from None
    except OSError as exc:
        raise BadInput(f"cannot create run directory {run_dir}: {exc.strerror or exc}") from None
    params = s.node_parameters()
    params["recorder"].update(topics=_recorded_topics(s), bag=str(bag.resolve()), storage=s.record.storage,
                              segment_seconds=s.record.segment_seconds, refused_kept=s.record.refused_kept,
                              # every node but the plant reports its compute time once it has seen the end
                              expect_timing=",".join([n for n in s.nodes if n != "plant"] + ["recorder"]))
    run_senders = senders(s)
    for node_params in params.values():
        node_params["senders"] = run_senders
    # the run's key goes to the run's processes only, each on a pipe of its own (guard.run_key):
    # never into params.yaml, a parameter service, argv or the environment
    key = guard.new_key()
    for f in s.faults:
        if f.kind == "rogue":
            params["rogue_commander"] = {"at": f.at, "duration": f.duration, "rpm": f.rpm, "signed": f.signed,
                                         "rotor_limits": s.rotor_limits, "index": f.index}
    for node, extra in (param_overrides or {}).items():
        params.setdefault(node, {}).update(extra)
    params_file = run_dir / "params.yaml"
    try:
        params_file.write_text(yaml.dump({n: {"ros__parameters": _prune(p)} for n, p in params.items()},
                                         Dumper=_PlainDumper, sort_keys=False))
        (run_dir / "scenario.yaml").write_text(yaml.safe_dump(s.raw, sort_keys=False))
    except OSError as exc:
        raise LaunchError(f"cannot write the run's files in {run_dir}: {exc.strerror or exc}") from None
    return name, bag, run_dir, params_file, key


def run_scenario(scenario: Scenario | str | Path, out_dir: str | Path = "bags", run_name: str | None = None,
                 overrides: dict | None = None, match_timeout: float = 60.0, wall_timeout: float | None = None,
                 progress: bool = True, param_overrides: dict | None = None,
                 on_started=None, compose: str | None = None) -> RunResult:
    """Fly one scenario through the ROS 2 graph; returns the bag path and the flight's summary.

    ``compose``: the process arrangement (ARRANGEMENTS; default the scenario's ``compose`` key,
    default ``all``). ``param_overrides``: {node: {param: value}} merged over the
    scenario's node parameters. ``on_started``: called with {process: subprocess.Popen} once
    the graph is matched (for monitors).
    Raises BadInput (nothing started: the output directory cannot be made, the run name is
    taken), LaunchError when the graph does not come up, RunFailed when the flight ends early
    (a node's death, the plant's process killed, a storage fault, the wall-time limit) and
    RunInterrupted on SIGINT/SIGTERM to this process; the last two carry the run's result,
    whose bag holds an ``end`` event and whose summary says ``interrupted: <reason>``.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from flight_ros.params import format_counts
    from flight_ros.qos import LATCHED_QOS

    s = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, overrides)
    compose = compose or s.compose
    procs = processes(s, compose)
    _, bag, run_dir, params_file, key = _prepare_run(s, Path(out_dir), run_name, param_overrides)
    lease = DomainLease()
    domain = lease.domain
    # every process of the run holds the domain lock and the lifeline's write end: the domain stays
    # taken, and the launcher knows when the last of them (the bag writer too) has ended
    lifeline_r, lifeline_w = os.pipe()
    run_fds = (lease.fd, lifeline_w)
    env = _run_env(domain, run_fds)
    # every process of the run gets the key: the plant and the controller sign and check commands
    # with it, every node signs and checks its events (a rogue commander, a fault flown on purpose,
    # signs its bookkeeping events, never its commands)
    graph = _Graph(run_dir, env, dds_always=bool(s.isolated), run_fds=run_fds,
                   key=(key, {n for ns in procs.values() for n in ns}))
    proc_of = {n: p for p, ns in procs.items() for n in ns}
    ctx = Context()
    from rclpy.signals import SignalHandlerOptions

    # no rclpy signal handlers here: Ctrl-C must raise KeyboardInterrupt so that the finally
    # below stops the graph (the nodes close their bags themselves on SIGINT)
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(LAUNCHER_NODE, context=ctx)
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    from std_msgs.msg import String

    ready: set[str] = set()
    node.create_subscription(String, topics.READY, lambda m: ready.add(m.data), LATCHED_QOS)
    t_wall0 = time.monotonic()
    bar = None
    faults: FaultRunner | None = None
    plant_proc, rec_proc = proc_of["plant"], proc_of["recorder"]
    #: why the flight ended before its scenario's rule, as seen from here (None: it did not)
    early: str | None = None
    failure: str | None = None        # RunFailed's message, where more than ``early`` is to be said
    interrupted: RunInterrupted | None = None
    # SIGINT and SIGTERM to whoever flies this run (a terminal, a sweep, a CI job) stop its graph in
    # order: without it Python exits at once on SIGTERM and the nodes' processes fly on, orphaned
    on_main = threading.current_thread() is threading.main_thread()
    prev_handlers = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)} if on_main else {}
    signals_before = len(_signalled)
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
        start_pub = SignedPublisher(node, String, topics.START, LATCHED_QOS, key)
        if on_started is not None:
            on_started(dict(graph.procs))
        start_pub.publish(String(data="start"))
        if progress:
            from tqdm import tqdm
            # a terminal gets a live bar; a log file gets a line every ~10 s
            bar = tqdm(total=round(s.duration, 2), unit="sim s", desc=s.name, leave=False,
                       mininterval=0.5 if sys.stderr.isatty() else 10.0,
                       bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")
        limit = wall_timeout if wall_timeout is not None else 60.0 + 20.0 * s.duration
        early, failure = _fly_to_end(executor, graph, faults, plant_proc, rec_proc, bar, sim_t, s.duration,
                                     t_wall0 + limit, limit)
    except RunInterrupted as exc:
        interrupted = exc
        early = f"{_signame(exc.signum)} to the launcher"
    except RuntimeError:
        # the signal's exception raised inside rclpy's C++ (a message being converted) comes out
        # as pybind11's RuntimeError ("Unable to convert call argument"): still the interrupt
        if len(_signalled) == signals_before:   # no signal came during this run
            raise
        interrupted = RunInterrupted(_signalled[-1])
        early = f"{_signame(_signalled[-1])} to the launcher"
    finally:
        # a signal now (a second Ctrl-C) only hurries the stop: no process of the run is left behind
        hurry: list[int] = []
        for sig in prev_handlers:
            signal.signal(sig, lambda signum, _f: hurry.append(signum))
        try:
            if bar is not None:
                bar.close()
            if faults is not None:
                faults.close()

            def recorder_waits() -> bool:
                # a recorder apart waits for the plant's end event only if it is coming
                executor.spin_once(timeout_sec=0.0)
                return faults is None or faults.ended or graph.procs[plant_proc].returncode == 0

            graph.stop_all(first=(plant_proc, rec_proc), hurry=lambda: bool(hurry), keep_waiting=recorder_waits)
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
            os.close(lifeline_w)
            lease.release()
            gone = _wait_gone(lifeline_r, GONE_S)
        finally:
            for sig, handler in prev_handlers.items():
                signal.signal(sig, handler)
    if hurry and interrupted is None:
        interrupted = RunInterrupted(hurry[0])
        early = early or f"{_signame(hurry[0])} to the launcher"
    wall = time.monotonic() - t_wall0
    summary, notes = _finish_bag(bag, early)
    if not gone:
        notes.append(f"a process of the run was still alive {GONE_S:.0f} s after the stop")
    summary["wall_s"] = round(wall, 2)
    summary["processes"] = {p: ns for p, ns in procs.items()}
    summary["compose"] = compose
    if notes:
        summary["notes"] = notes
    try:
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    except OSError as exc:
        notes.append(f"cannot write {run_dir / 'summary.json'}: {exc.strerror or exc}")
    result = RunResult(bag, run_dir, summary, wall)
    if interrupted is not None:
        interrupted.result = result
        raise interrupted
    if summary.get("interrupted"):
        words = failure or f"the flight ended early: {summary['interrupted']}"
        raise RunFailed(f"{words}{''.join('; ' + n for n in notes)} (bag {bag}, logs in {run_dir})", result)
    return result


def _fly_to_end(executor, graph: "_Graph", faults: FaultRunner, plant_proc: str, rec_proc: str, bar, sim_t: list,
                duration: float, deadline: float, limit: float) -> tuple[str | None, str | None]:
    """Spin the launcher until the plant's process ends (then let the recorder drain), a node dies,
    the bag cannot be written or the wall ``deadline`` (monotonic s) passes -> (why the flight
    ended early, or None; RunFailed's longer message where there is more to say, or None)."""
    early: str | None = None
    failure: str | None = None
    while graph.procs[plant_proc].poll() is None:
        executor.spin_once(timeout_sec=0.1)
        if bar is not None:
            bar.update(round(min(sim_t[0], duration) - bar.n, 2))
        if faults.record_failed:   # the bag cannot be written any more: nothing flown now would count
            return faults.record_failed, None
        try:
            faults.check_deaths(ignore=(plant_proc,))
        except NodeDied as exc:
            t_end = time.monotonic() + 0.5   # the node_died event reaches the recorder first
            while time.monotonic() < t_end:
                executor.spin_once(timeout_sec=0.05)
            # one line: what died, and where its log is (the log's tail is in that file)
            failure = str(exc).splitlines()[0].rstrip(":")
            early = failure.split("; log ")[0]
            break
        if time.monotonic() > deadline:
            early = f"flight did not end within {limit:.0f} s of wall time"
            break
    else:
        rc = graph.procs[plant_proc].returncode
        if rc != 0:
            early = f"process {plant_proc!r} (the plant) {_exit_words(rc)}"
            failure = f"{early}; log {graph.logs[plant_proc]}"
        else:
            # the recorder stops itself once the end event has arrived and the streams drained
            try:
                graph.procs[rec_proc].wait(timeout=RECORDER_DRAIN_S)
            except subprocess.TimeoutExpired:
                graph.stop(rec_proc)
            executor.spin_once(timeout_sec=0.0)
            if faults.record_failed:
                early = faults.record_failed
    return early, failure


def _wait_gone(fd: int, timeout: float) -> bool:
    """Wait until every holder of the lifeline's write end (every process of the run) has ended;
    -> True if they all did within ``timeout`` s."""
    try:
        ready, _, _ = select.select([fd], [], [], timeout)
        return bool(ready) and os.read(fd, 1) == b""
    finally:
        os.close(fd)


def _finish_bag(bag: Path, early: str | None) -> tuple[dict, list[str]]:
    """The run's bag made whole and summarized, once no process writes it: a segment its writer
    left open is closed (its whole chunks kept), and a flight that ended early without an ``end``
    event in the bag gets one from the launcher, reason ``interrupted: <early>``.
    -> (summary, notes: one line per thing that could not be done)."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from flight_analysis.summary import mark_interrupted, summarize_bag

    from flight_analysis.bag_writer import BagWriteError, append_messages, read_metadata, repair_open_segments

    notes: list[str] = []
    if not (bag / "metadata.yaml").is_file():
        summary = {"bag": str(bag), "messages": 0, "sim_time_s": None, "end": "missing (no bag)", "crashed": False,
                   "crash_reason": None, "gaps": []}
        return mark_interrupted(summary, early or "no bag was recorded"), [f"no bag at {bag}"]
    try:
        repair_open_segments(bag)
    except (BagWriteError, ValueError) as exc:
        notes.append(str(exc))
    try:
        summary = summarize_bag(bag)
    except (ValueError, OSError) as exc:   # a bag no reader makes sense of: say so, in one line
        summary = {"bag": str(bag), "messages": 0, "sim_time_s": None, "end": "missing (bag unreadable)",
                   "crashed": False, "crash_reason": None, "gaps": []}
        return mark_interrupted(summary, early or f"bag unreadable: {exc}"), [f"cannot read bag {bag}: {exc}"]
    if summary.get("sim_time_s") is None and (early is not None or summary.get("interrupted")):
        # no end event made it into the bag (the plant's process was killed, the writer died): ours
        info = read_metadata(bag)
        t_ns = int(info["starting_time"]["nanoseconds_since_epoch"]) + int(info["duration"]["nanoseconds"])
        why = early or summary["interrupted"]
        event = {"event": "end", "t": round(t_ns * 1e-9, 6), "reason": f"interrupted: {why}", "by": "flight_launcher"}
        try:
            append_messages(bag, [("/" + topics.EVENTS, t_ns, serialize_message(String(data=json.dumps(event))))],
                            types={"/" + topics.EVENTS: topics.TYPES[topics.EVENTS]})
            summary["end"], summary["sim_time_s"] = event["reason"], event["t"]
        except (BagWriteError, OSError, ValueError, KeyError) as exc:
            notes.append(f"cannot add the end event to bag {bag}: {getattr(exc, 'strerror', None) or exc}")
    if early is not None:
        mark_interrupted(summary, early)
    return summary, notes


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
