"""What every lockstep controller node does with its inputs, whatever its algorithm.

A node mixes this in beside rclpy's Node and provides: ``states`` (dict stamp -> (12,) state),
``last_state_ns``, ``last_cmd_ns``, ``failsafe_active``, ``hover_cmd_rpm`` (4,), ``pub_event``,
``_publish(ns, w_rpm)`` and ``_try(ns)`` (compute tick ns once all its inputs are in hand).
"""
from __future__ import annotations

import numpy as np
from nav_msgs.msg import Odometry

from . import ros_io


class LockstepControllerMixin:
    """state/odom intake and the failsafe announcement shared by the G&CNet and DFBC nodes."""

    def _on_state(self, msg: Odometry) -> None:
        ns = ros_io.stamp_ns(msg.header.stamp)
        if not ros_io.odom_initialised(msg):
            # the estimator has no estimate yet: hold hover trim for this tick (not a failsafe)
            self.last_state_ns = max(self.last_state_ns, ns)  # but it is alive
            if ns > self.last_cmd_ns:
                self._publish(ns, self.hover_cmd_rpm)
            return
        self.states[ns] = ros_io.state_from_odom(msg)
        if np.all(np.isfinite(self.states[ns])):
            self.last_state_ns = max(self.last_state_ns, ns)
        self._try(ns)

    def _announce_failsafe(self, ns: int, why: str) -> None:
        """Log and publish the failsafe event once per episode (the caller commands trim)."""
        if not self.failsafe_active:
            self.failsafe_active = True
            self.get_logger().error(f"failsafe at t = {ns * 1e-9:.3f} s: {why}; commanding hover-trim rotor speeds")
            self.pub_event.publish(ros_io.event_msg("failsafe", ns * 1e-9, reason=why))
