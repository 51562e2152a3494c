"""Run nodes: one per process (``node_main``) or several composed in one container process.

    flight_container --nodes plant,ekf,gcnet_controller,recorder --ros-args --params-file p.yaml

A container builds every named node (the ``flight_ros.nodes`` entry points of the installed
packages map node names to classes, as the ament index maps rclcpp components), routes their
topics intra-process (``flight_ros.intra``), and spins them all on one EventsExecutor. Each
node keeps its own name, parameters (its section of the params file, or ``-p node:name:=value``;
a plain ``-p name:=value`` goes to every node, and one that does not declare it refuses it) and
topics: a composed graph is the same graph as one of separate processes, only without the
process boundaries.

One node may drive the process (a ``run(spinner)`` method: the plant, replay); the process ends
when the driver returns and every node that can finish (``done()``: the recorder) has, or on
SIGINT/SIGTERM. Either way each node is closed (a recorder closes its bag) before shutdown.
A first SIGINT/SIGTERM interrupts the driver's flight (the plant publishes its ``end`` event,
naming the signal) and then gives the process STOP_GRACE s to finish as it would have (the
event reaches the recorder, which drains it into the bag); a second signal stops it at once.
"""
from __future__ import annotations

import argparse
import gc
import signal
import sys
import time
from importlib.metadata import entry_points
from typing import Callable, Sequence

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy_impl
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from . import intra
from .node import FlightNode

ENTRY_POINT_GROUP = "flight_ros.nodes"
# serve DDS (timers, services, topics from other processes) at least this often [s] while the
# intra-process queue keeps the thread busy; one EventsExecutor.spin_once costs ~0.1 ms
DDS_SERVICE_PERIOD = 0.02
#: s an interrupted process gets to finish (its recorder to take the end event and drain)
STOP_GRACE = 5.0
#: s within which the same signal again counts as the first (see Spinner.request_stop)
REPEAT_S = 0.5


class Spinner:
    """What a driving node calls to let the process's callbacks run: ``spin_once(timeout)``
    runs queued intra-process deliveries, or else waits up to ``timeout`` s for DDS work. Before
    it would wait, it runs one step of the nodes' work ahead (``FlightNode.work_ahead``) instead,
    and only polls: the wait comes once no node has a step left.

    On SIGINT/SIGTERM (``request_stop``) the next spin_once raises KeyboardInterrupt, once: the
    driver ends its flight there; later turns work as before until STOP_GRACE s have passed or a
    second signal came, and from then on each raises again."""

    def __init__(self, executor, bus: intra.IntraProcessBus | None,
                 work_ahead: Sequence[Callable[[], bool]] = ()):
        self.executor = executor
        self.bus = bus
        self.work_ahead = tuple(work_ahead)
        self._last_dds = time.monotonic()
        #: set by SIGINT/SIGTERM; the next spin_once raises KeyboardInterrupt (never inside a callback)
        self.stop_requested = False
        #: the first stop's signal ("SIGTERM"), for the flight's end event
        self.stop_signal: str | None = None
        self._raised = False
        self._hard_at: float | None = None   # monotonic s from which every turn raises
        self._first: tuple[int | None, float] | None = None

    def request_stop(self, signum: int | None = None, _frame=None) -> None:
        now = time.monotonic()
        if self._first is not None:
            # the same signal again within REPEAT_S is the same stop: a dying parent's kernel sends
            # its death signal once for each of its threads that ends (rclpy's, DDS's)
            if signum == self._first[0] and now - self._first[1] < REPEAT_S:
                return
            self._hard_at = 0.0   # a second signal: stop now
        else:
            self._first = (signum, now)
        self.stop_requested = True
        if self.stop_signal is None:
            self.stop_signal = signal.Signals(signum).name if signum else "stop"

    def _check_stop(self) -> None:
        if not self.stop_requested:
            return
        if not self._raised:
            self._raised = True
            if self._hard_at is None:
                self._hard_at = time.monotonic() + STOP_GRACE
            raise KeyboardInterrupt
        if time.monotonic() >= self._hard_at:
            raise KeyboardInterrupt

    def spin_once(self, timeout_sec: float = 0.0) -> None:
        self._check_stop()
        self._turn(timeout_sec)
        self._check_stop()

    def _turn(self, timeout_sec: float) -> None:
        if self.bus is not None and self.bus.queue:
            self.bus.drain()
            now = time.monotonic()
            if now - self._last_dds < DDS_SERVICE_PERIOD:
                return
            timeout_sec = 0.0
        elif timeout_sec > 0.0:
            for step in self.work_ahead:
                if step():
                    timeout_sec = 0.0   # serve whatever came meanwhile; the next turn takes the next step
                    break
        self.executor.spin_once(timeout_sec=max(0.0, timeout_sec))
        self._last_dds = time.monotonic()
        if self.bus is not None:
            self.bus.drain()


def registered_nodes() -> dict[str, object]:
    """Node name -> entry point of every installed flight node."""
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def run_nodes(factories: Sequence[Callable[[], Node]], args: list[str] | None = None, name: str = "flight_container",
              compose: bool | None = None, dds_always: bool = False) -> int:
    """rclpy.init (parses --ros-args), build the nodes, spin them until done or SIGINT/SIGTERM.

    A node whose construction raises ValueError or OSError (bad parameters, a wrong model
    file, an existing bag) prints "name: message" and the process exits 2, no traceback.
    """
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    # our own handlers: SIGINT and SIGTERM raise KeyboardInterrupt in the spin loop, so that every
    # node is closed (and may still log) while the context is valid, then rclpy shuts down
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except _rclpy_impl.RCLError as exc:  # e.g. a -p value that is not YAML: rcl's words, in one line
        print(f"{name}: bad --ros-args: {str(exc).split(', at ')[0]}", file=sys.stderr)
        return 2
    compose = len(factories) > 1 if compose is None else compose
    bus = intra.IntraProcessBus(dds_always) if compose else None
    nodes: list[Node] = []
    try:
        if bus is not None:
            with intra.building(bus):
                for make in factories:
                    nodes.append(make())
            bus.finalize()
        else:
            nodes = [make() for make in factories]
    except (ValueError, OSError) as exc:
        print(str(exc) if str(exc).startswith(f"{name}:") else f"{name}: {exc}", file=sys.stderr)
        for n in nodes:
            _close(n)
        rclpy.try_shutdown()
        return 2
    executor = EventsExecutor()
    for n in nodes:
        executor.add_node(n)
    # what start-up built lives as long as the process: keep it out of the collector's full
    # passes, which otherwise stall a tick by 5-20 ms now and then
    gc.collect()
    gc.freeze()
    spinner = Spinner(executor, bus, [n.work_ahead for n in nodes if isinstance(n, FlightNode) and n.has_work_ahead()])
    # SIGTERM ends the process as Ctrl-C does, so that launchers can stop it cleanly
    signal.signal(signal.SIGINT, spinner.request_stop)
    signal.signal(signal.SIGTERM, spinner.request_stop)
    drivers = [n for n in nodes if hasattr(n, "run")]
    if len(drivers) > 1:
        print(f"{name}: nodes {[n.get_name() for n in drivers]} each drive their process; compose at most one",
              file=sys.stderr)
        return 2
    finishers = [n for n in nodes if getattr(n, "finishes", False)]
    try:
        if drivers:
            drivers[0].run(spinner)
        # after the driver: until every node that can finish has (a recorder drains its streams)
        while rclpy.ok() and (finishers or not drivers) and not (finishers and all(n.done() for n in finishers)):
            spinner.spin_once(0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for n in nodes:
            _close(n)
        rclpy.try_shutdown()
    # a node whose work did not go as planned (a replay of a damaged bag) says so in the status
    return max([0, *(getattr(n, "exit_code", 0) for n in nodes)])


def _close(node: Node) -> None:
    close = getattr(node, "close", None)
    try:
        if close is not None:
            close()
    finally:
        node.destroy_node()


def _wants_help(argv: list[str]) -> bool:
    own = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    return "-h" in own or "--help" in own


def node_main(make_node: Callable[[], Node], args: list[str] | None = None, name: str | None = None) -> int:
    """A node executable's body: the node alone in its process (DDS for every topic).
    ``--help`` prints the node's topics and parameters and exits 0 without starting anything."""
    argv = list(args if args is not None else sys.argv)
    name = name or getattr(make_node, "__name__", "node")
    if _wants_help(argv) and hasattr(make_node, "help"):
        print(make_node.help(name))
        return 0
    return run_nodes([make_node], argv, name, compose=False)


def main(argv: list[str] | None = None) -> int:
    """Console script ``flight_container``."""
    argv = list(sys.argv if argv is None else argv)
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    own = argv[1:len(argv) - len(ros_args)]
    known = registered_nodes()
    ap = argparse.ArgumentParser(prog="flight_container", description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", required=True, help=f"comma-separated node names, of: {', '.join(sorted(known))}")
    ap.add_argument("--dds-always", action="store_true",
                    help="publish every topic on DDS too from its first message, not only while a subscriber "
                         "outside is matched (for one that must miss nothing, e.g. a recorder in another process)")
    ap.epilog = ("nodes: " + ", ".join(sorted(known)) + " (each takes its own --help). Parameters: "
                 "--ros-args -p NAME:=VALUE goes to every node (one that does not declare NAME refuses it), "
                 "-p NODE:NAME:=VALUE to that node only, a --params-file section NODE: to that node "
                 "(docs/nodes.md)")
    a = ap.parse_args(own)
    names = [n.strip() for n in a.nodes.split(",") if n.strip()]
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        print(f"flight_container: unknown node(s) {unknown}; known: {sorted(known)}", file=sys.stderr)
        return 2
    factories = [known[n].load() for n in names]
    return run_nodes(factories, [argv[0], *ros_args], "flight_container", compose=True, dds_always=a.dds_always)


if __name__ == "__main__":
    raise SystemExit(main())
