"""``LockstepController``: what every controller node does with its inputs, whatever its algorithm.

Inputs are joined by stamp (``StampJoin``): a tick is computed once all of its inputs are in
hand, and answered with one rotor_cmd stamped t_k, the plant's lockstep key. Before the
estimator has its first estimate (state/odom marked uninitialised) each tick is answered with
hover trim. A failsafe (hover-trim speed on all four rotors: thrust that carries the weight with
no attitude action, the least harmful open-loop command) is announced once per episode as a
``failsafe`` event and cleared by the next good tick (``failsafe_cleared``).

Every tick is answered, also when an input never comes (an estimator died, froze, or its message
was dropped or refused): a watchdog on the steady clock answers the oldest waiting tick with the
failsafe once it has waited ``input_timeout`` wall seconds for its missing inputs, so that a
lockstep plant goes on; later ticks fail safe at once while an input is stale in sim time (the
subclasses' ``stale_after``) and its publisher has been silent for SILENT_AFTER wall seconds
(``_stale``): an estimator that is alive but behind (catching up after a respawn or a freeze)
is waited for, not overruled. With the run's key (``quad_model.guard.run_key``) every command is signed
(``quad_model.guard``), so that the plant can tell it from anyone else's.
"""
from __future__ import annotations

import math
import time
from typing import Iterable

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from quad_model import guard, topics
from quad_model.trim import hover_rpm

from . import view
from .join import StampJoin
from .messages import odom_initialised, rotor_msg, rotors_from_msg, stamp_ns, state_from_odom
from .node import FlightNode
from .params import VEHICLE_PARAMETERS, Param, load_vehicle
from .qos import LATCHED_QOS

#: s, how often the input watchdog looks (steady clock)
WATCHDOG_PERIOD = 0.02
#: s of wall time without any message of an input after which it counts as silent
SILENT_AFTER = 0.05
#: the topic each input kind of the join comes on (for the failsafe's words)
KIND_TOPICS = {"state": topics.STATE, "rotors": topics.ROTOR_SPEEDS, "moment": topics.MOMENT_EXT, "imu": topics.IMU}


class LockstepController(FlightNode):
    """Subclasses subscribe their other inputs (``self.join.add`` then ``self._try(ns)``) and
    implement ``_try(ns)``: compute tick ns if ``join.complete(ns)``. ``p``: the model parameters of the
    ``vehicle`` parameter's vehicle;
    ``hover_cmd_rpm`` (4,): the hover-trim speed of the failsafe and of uninitialised ticks."""

    # what every controller does (a subclass adds its own): the command, the viewers' markers, events
    PUBLISHES = (topics.ROTOR_CMD, topics.MARKERS, topics.EVENTS)
    SUBSCRIBES = (topics.STATE,)
    BASE_PARAMETERS = {
        **FlightNode.BASE_PARAMETERS,
        **VEHICLE_PARAMETERS,
        "input_timeout": Param(0.5, "s of wall time a tick waits for its missing inputs before the failsafe "
                                     "answers it"),
    }

    def __init__(self, name: str, kinds: Iterable[str]):
        super().__init__(name)
        self.join = StampJoin(("state", *kinds))
        self.last_state_ns = -1
        self.failsafe_active = False
        self.p = load_vehicle(self.params)
        self.hover_cmd_rpm = np.full(4, hover_rpm(self.p))
        self.pub_cmd = self.stream_publisher(JointState, topics.ROTOR_CMD)
        # what a viewer draws of the controller's task (``markers``), latched, sent with the first command
        self.pub_markers = self.stream_publisher(MarkerArray, topics.MARKERS, LATCHED_QOS)
        self._markers_sent = False
        self._cmd = rotor_msg(0, np.zeros(4))  # refilled each tick
        self._key = guard.run_key()   # the launcher's, on an inherited pipe; b"": commands unsigned
        self.input_timeout = float(self.params["input_timeout"])
        self.declare_event_publisher()
        self.report_timing_on_end()
        self.stream_subscription(Odometry, topics.STATE, self._on_state)
        self._watch_ns, self._watch_since = -1, 0.0
        self._last_wall: dict[str, float] = {}   # input kind -> when its last message came (monotonic s)
        self.create_timer(WATCHDOG_PERIOD, self._watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def last_cmd_ns(self) -> int:
        return self.join.last_done

    def _stale(self, kind: str, ns: int, last_ns: int, stale_after: float) -> bool:
        """True when tick ns lacks input ``kind``, its newest is older than stale_after [s] (sim)
        and none has come for SILENT_AFTER wall seconds."""
        return (not self.join.has(ns, kind) and last_ns >= 0 and (ns - last_ns) * 1e-9 > stale_after
                and time.monotonic() - self._last_wall.get(kind, 0.0) > SILENT_AFTER)

    def _on_state(self, msg: Odometry) -> None:
        self._last_wall["state"] = time.monotonic()
        ns = stamp_ns(msg.header.stamp)
        if not odom_initialised(msg):
            # the estimator has no estimate yet: hold hover trim for this tick (not a failsafe)
            self.last_state_ns = max(self.last_state_ns, ns)  # but it is alive
            if ns > self.last_cmd_ns:
                self._publish(ns, self.hover_cmd_rpm)
            return
        x = state_from_odom(msg)
        if math.isfinite(float(x.sum())):   # finite only when every entry is
            # also for a tick already answered (late): the estimator is alive, the next tick waits for it
            self.last_state_ns = max(self.last_state_ns, ns)
        if not self.join.add(ns, "state", x):
            return
        self._try(ns)

    def _add_rotors(self, msg: JointState) -> int | None:
        """Join a rotor_speeds message's (4,) rpm to its tick -> its stamp [ns]; None for a malformed
        message (warned) or a tick already answered."""
        ns = stamp_ns(msg.header.stamp)
        try:
            w = rotors_from_msg(msg)
        except ValueError as exc:
            self.warn("rotors_malformed", f"rejected rotor_speeds: {exc}")
            return None
        return ns if self.join.add(ns, "rotors", w) else None

    def _watchdog(self) -> None:
        """Answer the oldest waiting tick with the failsafe once it has waited input_timeout (not
        before the first tick is answered: at the start, discovery between processes can hold
        the first messages back for seconds; the lockstep plant waits for them)."""
        ns = self.join.oldest()
        if ns < 0 or self.join.last_done < 0:
            return
        now = time.monotonic()
        if ns != self._watch_ns:
            self._watch_ns, self._watch_since = ns, now
        elif now - self._watch_since > self.input_timeout:
            missing = ", ".join(KIND_TOPICS.get(k, k) for k in self.join.missing(ns))
            self._failsafe(ns, f"no {missing} for t = {ns * 1e-9:.3f} s within {self.input_timeout:g} s")

    def _try(self, ns: int) -> None:
        raise NotImplementedError

    def markers(self, ns: int) -> MarkerArray:
        """The controller's targets, gates or track for viewers (flight_ros.view), stamped ns."""
        raise NotImplementedError

    def _publish(self, ns: int, w_rpm: np.ndarray) -> None:
        """Answer tick ns with rotor speeds w_rpm (4,) [rpm]; its inputs (and older) are dropped."""
        m = rotor_msg(ns, w_rpm, self._cmd)
        if self._key:
            m.header.frame_id = guard.tag(self._key, ns, m.velocity, m.name)
        self.pub_cmd.publish(m)
        self.join.done(ns)
        if not self._markers_sent:   # every node is up by the first tick (latched messages reach all)
            self._markers_sent = True
            task = self.markers(ns)
            task.markers.extend(view.vehicle_markers(ns))
            self.pub_markers.publish(task)

    def _failsafe(self, ns: int, why: str) -> None:
        """Announce the failsafe (once per episode) and answer tick ns with hover trim."""
        if not self.failsafe_active:
            self.failsafe_active = True
            self.get_logger().error(f"failsafe at t = {ns * 1e-9:.3f} s: {why}; commanding hover-trim rotor speeds")
            self.event("failsafe", ns * 1e-9, reason=why)
        self._publish(ns, self.hover_cmd_rpm)

    def _clear_failsafe(self, ns: int) -> None:
        if self.failsafe_active:
            self.failsafe_active = False
            self.event("failsafe_cleared", ns * 1e-9)
