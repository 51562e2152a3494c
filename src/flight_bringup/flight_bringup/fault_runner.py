"""The launcher's part of a faulted flight: process faults at their tick, and the node-death policy.

The plant holds before the tick of each process fault (``hold_at``) and says so with a
``fault_due`` event; the runner applies the fault (a signal to the node's process, or the start
or end of a CPU-starvation duty cycle), records it as a ``fault`` event on flight/events (so
the bag has it) and answers on flight/fault_ack, and the plant flies on. When a node's process
ends during the flight, the scenario's ``on_death`` policy decides: ``end`` (the run fails,
naming the node), ``continue`` or ``respawn`` (started again with ``start_after`` the sim time
it died at, at most MAX_RESPAWNS times); each is recorded as a ``node_died`` event, and a
respawned node's return (its flight/ready) as ``respawned``. A lockstep plant waits from
``node_died`` (policy respawn) to ``respawned``: lockstep means the simulation waits for the
graph, and the seconds a Python process takes to start are not flight time (free-running, they
are: the vehicle flies through the outage in its failsafe).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time

from quad_model.faults import process_actions
from flight_ros.messages import EventSigner, end_event
from flight_ros.node import SignedPublisher

from .scenario import Scenario

MAX_RESPAWNS = 3
#: s a recorder that exited 0 is given for the plant's end event to come here before its exit
#: counts as a death (it finishes on that event, and may be done before the plant's process is)
FINISH_GRACE = 2.0
#: s, the period of a starvation duty cycle (the node runs ``share`` of each)
STARVE_PERIOD = 0.02


class NodeDied(RuntimeError):
    """A node's process ended and the policy says the run ends; the message names it."""


class _Starver(threading.Thread):
    """SIGSTOP/SIGCONT a process so that it runs ``share`` of every STARVE_PERIOD."""

    def __init__(self, pid: int, share: float):
        super().__init__(daemon=True)
        self.pid, self.share = pid, share
        self.stop_event = threading.Event()

    def run(self) -> None:
        try:
            while not self.stop_event.is_set():
                os.kill(self.pid, signal.SIGCONT)
                time.sleep(STARVE_PERIOD * self.share)
                os.kill(self.pid, signal.SIGSTOP)
                time.sleep(STARVE_PERIOD * (1.0 - self.share))
        except ProcessLookupError:
            return
        finally:
            try:
                os.kill(self.pid, signal.SIGCONT)
            except ProcessLookupError:
                pass


class FaultRunner:
    """Applies a scenario's process faults and node-death policy to a running graph.

    ``graph``: the launcher's _Graph; ``proc_of``: node -> process name; ``restart(proc,
    extra_args)``: starts a process again with extra --ros-args."""

    def __init__(self, node, graph, s: Scenario, proc_of: dict[str, str], restart, ready: set[str]):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        from flight_ros.qos import LATCHED_QOS
        from quad_model import topics

        from quad_model import guard

        self._String = String
        self.graph, self.s, self.proc_of, self.restart = graph, s, proc_of, restart
        # the launcher's events are the run's too: signed with its key, and those it acts on checked
        key = getattr(graph, "key", ("", set()))[0]
        key = bytes.fromhex(key) if key else b""
        self.signer = EventSigner(key, "flight_launcher")
        self.gate = guard.EventGate(key)
        self.actions = process_actions(s.faults)
        self.sim_t = 0.0
        self.respawns: dict[str, int] = {}
        self.gone: set[str] = set()      # processes that ended and were let go (policy continue)
        self.ready = ready               # the launcher's set of nodes that said flight/ready
        self.coming_back: dict[str, tuple[float, float]] = {}   # respawning process -> (sim s, monotonic s)
        self.starvers: dict[str, _Starver] = {}
        self.applied: list[dict] = []
        self.ended = False               # the plant's end event has come
        #: the recorder's one line once its bag cannot be written any more (its record_failed event)
        self.record_failed: str | None = None
        self._exited_at: dict[str, float] = {}   # a recorder's process that exited 0 -> when that was seen
        self.pub_ack = SignedPublisher(node, String, topics.FAULT_ACK, LATCHED_QOS, key.hex())
        self.pub_event = node.create_publisher(String, topics.EVENTS, LATCHED_QOS)
        node.create_subscription(String, topics.EVENTS, self._on_event, LATCHED_QOS)
        node.create_subscription(Clock, topics.PROGRESS, self._on_progress,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    def _on_progress(self, msg) -> None:
        self.sim_t = max(self.sim_t, msg.clock.sec + 1e-9 * msg.clock.nanosec)

    def event(self, kind: str, t: float, **fields) -> None:
        self.pub_event.publish(self.signer.msg(kind, t, **fields))

    def _on_event(self, msg) -> None:
        if self.gate.check(msg.data) is not None:
            return   # not the run's: a forged end or fault_due is not acted on
        if end_event(msg) is not None:
            self.ended = True
        if '"record_failed"' in msg.data and self.record_failed is None:
            ev = json.loads(msg.data)
            if ev.get("event") == "record_failed":
                self.record_failed = str(ev.get("reason") or "the recorder cannot write its bag")
        if '"fault_due"' not in msg.data:
            return
        ev = json.loads(msg.data)
        i, t = int(ev["index"]), float(ev["t"])
        self.sim_t = max(self.sim_t, t)
        if i in {a["hold"] for a in self.applied}:
            return  # a latched event seen again
        _, f, action = self.actions[i]
        proc = self.proc_of[f.node]
        p = self.graph.procs[proc]
        try:
            if action == "kill":
                p.send_signal(getattr(signal, f.signal))
                try:  # the death is in before the plant flies on
                    p.wait(5.0)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            elif action in ("stop", "cont"):
                p.send_signal(signal.SIGSTOP if action == "stop" else signal.SIGCONT)
            elif action == "starve":
                self.starvers[f.node] = _Starver(p.pid, f.share)
                self.starvers[f.node].start()
            elif action == "unstarve" and f.node in self.starvers:
                st = self.starvers.pop(f.node)
                st.stop_event.set()
                st.join(1.0)
        except ProcessLookupError:
            pass  # the node is gone already: the death policy speaks for it
        record = {**f.event_fields(), "action": action, "hold": i}
        self.applied.append(record)
        self.event("fault", t, **record, by="flight_launcher")
        self.pub_ack.publish(self._String(data=str(i)))

    def check_deaths(self, ignore: tuple[str, ...]) -> None:
        """Apply the on_death policy to every process that ended; raises NodeDied for ``end``."""
        for proc, rc in self.graph.dead(except_=ignore):
            if proc in self.gone:
                continue
            if rc == 0 and self._recorder_finished(proc):
                continue
            nodes = [n for n, pr in self.proc_of.items() if pr == proc]
            policy = self.s.on_death.get(nodes[0], "end") if len(nodes) == 1 else "end"
            if proc == "rogue_commander":
                policy = "continue"
            t = self.sim_t
            if policy == "end":
                self.event("node_died", t, node=proc, exit_code=rc, policy=policy)
                raise NodeDied(f"node {proc!r} died (exit code {rc}) during the flight; log {self.graph.logs[proc]}:\n"
                               f"{self.graph.tail(proc)}")
            self.event("node_died", t, node=proc, exit_code=rc, policy=policy)
            n = self.respawns.get(proc, 0)
            if policy == "continue" or n >= MAX_RESPAWNS:
                self.gone.add(proc)
                continue
            self.respawns[proc] = n + 1
            for name in nodes:
                self.ready.discard(name)
            self.restart(proc, ["-p", f"start_after:={t:.6f}"])
            self.coming_back[proc] = (t, time.monotonic())
        for proc, (t, since) in list(self.coming_back.items()):
            if all(n in self.ready for n, pr in self.proc_of.items() if pr == proc):
                del self.coming_back[proc]
                self.event("respawned", max(t, self.sim_t), node=proc, respawn=self.respawns[proc],
                           outage_wall_s=round(time.monotonic() - since, 3))

    def _recorder_finished(self, proc: str) -> bool:
        """True while a recorder's process that exited 0 may have finished its bag after the
        plant's end event (it can be done before the plant's process is): once the end event is
        in here, for good; until then for FINISH_GRACE s, the time that event may take to come."""
        if any(n != "recorder" for n, pr in self.proc_of.items() if pr == proc):
            return False
        if self.ended:
            self.gone.add(proc)
            return True
        since = self._exited_at.setdefault(proc, time.monotonic())
        return time.monotonic() - since < FINISH_GRACE

    def close(self) -> None:
        for st in self.starvers.values():
            st.stop_event.set()
        for p in self.graph.procs.values():  # nothing stays stopped
            if p.poll() is None:
                try:
                    p.send_signal(signal.SIGCONT)
                except ProcessLookupError:
                    pass
