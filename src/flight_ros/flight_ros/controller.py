"""``LockstepController``: what every controller node does with its inputs, whatever its algorithm.

Inputs are joined by stamp (``StampJoin``): a tick is computed once all of its inputs are in
hand, and answered with one rotor_cmd stamped t_k, the plant's lockstep key. Before the
estimator has its first estimate (state/odom marked uninitialised) each tick is answered with
hover trim. A failsafe (hover-trim speed on all four rotors: thrust that carries the weight with
no attitude action, the least harmful open-loop command) is announced once per episode as a
``failsafe`` event and cleared by the next good tick (``failsafe_cleared``).
"""
from __future__ import annotations

from typing import Iterable

import numpy as np
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from quad_model import load_params, topics
from quad_model.trim import hover_rpm

from .join import StampJoin
from .messages import odom_initialised, rotor_msg, stamp_ns, state_from_odom
from .node import FlightNode


class LockstepController(FlightNode):
    """Subclasses subscribe their other inputs (``self.join.add`` then ``self._try(ns)``) and
    implement ``_try(ns)``: compute tick ns if ``join.complete(ns)``. ``p``: the Bebop parameters;
    ``hover_cmd_rpm`` (4,): the hover-trim speed of the failsafe and of uninitialised ticks."""

    def __init__(self, name: str, kinds: Iterable[str]):
        super().__init__(name)
        self.join = StampJoin(("state", *kinds))
        self.last_state_ns = -1
        self.failsafe_active = False
        self.p = load_params()
        self.hover_cmd_rpm = np.full(4, hover_rpm(self.p))
        self.pub_cmd = self.stream_publisher(JointState, topics.ROTOR_CMD)
        self._cmd = rotor_msg(0, np.zeros(4))  # refilled each tick
        self.declare_event_publisher()
        self.report_timing_on_end()
        self.stream_subscription(Odometry, topics.STATE, self._on_state)

    @property
    def last_cmd_ns(self) -> int:
        return self.join.last_done

    def _on_state(self, msg: Odometry) -> None:
        ns = stamp_ns(msg.header.stamp)
        if not odom_initialised(msg):
            # the estimator has no estimate yet: hold hover trim for this tick (not a failsafe)
            self.last_state_ns = max(self.last_state_ns, ns)  # but it is alive
            if ns > self.last_cmd_ns:
                self._publish(ns, self.hover_cmd_rpm)
            return
        x = state_from_odom(msg)
        if not self.join.add(ns, "state", x):
            return
        if np.all(np.isfinite(x)):
            self.last_state_ns = max(self.last_state_ns, ns)
        self._try(ns)

    def _try(self, ns: int) -> None:
        raise NotImplementedError

    def _publish(self, ns: int, w_rpm: np.ndarray) -> None:
        """Answer tick ns with rotor speeds w_rpm (4,) [rpm]; its inputs (and older) are dropped."""
        self.pub_cmd.publish(rotor_msg(ns, w_rpm, self._cmd))
        self.join.done(ns)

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
