"""``gcnet_controller``: the G&CNet in the graph. state/odom + rotor_speeds (+ moment_ext for an
adaptive model) -> rotor_cmd, with no inner loop.

For each tick t_k it waits until every input stamped t_k has arrived, then publishes rotor_cmd
stamped t_k (the plant's lockstep key), so a flight does not depend on message arrival order.

Until the estimator has its first estimate (state/odom marked uninitialised) the node answers
each tick with hover trim. Failsafe (published as a ``failsafe`` event): when the state is
non-finite, or older than ``stale_after`` seconds when the tick's rotor speeds arrive and the
estimator has gone quiet (``LockstepController._stale``), or when a tick's inputs do not come
within ``input_timeout``, the node
commands the hover-trim speed on all four rotors: thrust that carries the weight with no
attitude action, the least harmful open-loop command. Normal control resumes with the next good
state. An adaptive model whose moment estimate goes quiet flies on with M_ext = 0 (its nominal
case) and says so (``degraded``, ``degraded_cleared`` when the estimate is back).
"""
from __future__ import annotations

import math
import time

import numpy as np
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from sensor_msgs.msg import JointState

from flight_ros import view
from flight_ros.container import node_main
from flight_ros.controller import LockstepController
from flight_ros.messages import pose_msg, stamp_ns
from flight_ros.params import Param
from flight_ros.qos import LATCHED_QOS
from quad_model import topics
from quad_model.frames import euler_to_quat

from .models import model_path
from .policy import GcnetPolicy, ModelError, model_is_adaptive
from .targets import TargetTracker

_NO_MOMENT = np.zeros(3)   # M_ext of a nominal model's tick (never written to)


class GcnetNode(LockstepController):
    PARAMETERS = {
        "model": Param("hover_nominal", "a shipped model (hover_nominal, hover_adaptive, waypoint_adaptive) or an .onnx path"),
        "targets": Param([0.0, 0.0, -1.5], "m, NED waypoints as a flat x, y, z list"),
        "mode": Param("timed", "timed: next target every switch_period; gates: on coming within switch_radius"),
        "switch_period": Param(4.0, "s between target switches (timed)"),
        "switch_radius": Param(1.2, "m, gate radius (gates)"),
        "stale_after": Param(0.004, "s, a state older than this when a tick's rotor speeds arrive: failsafe"),
        "rotor_limits": Param("", "the plant's rotor limits (hover / waypoint of the vehicle's file): a model made for "
                                  "others is refused; empty: not checked"),
        "backend": Param("auto", "c: the model's graph as C (gcnet-export --c), compiled once and cached, checked "
                                 "against onnxruntime at start; onnx: onnxruntime; auto: c where a C compiler "
                                 "exists, else onnx"),
    }
    PUBLISHES = (topics.ROTOR_CMD, topics.TARGET, topics.MARKERS, topics.EVENTS)
    SUBSCRIBES = (topics.STATE, topics.ROTOR_SPEEDS, topics.MOMENT_EXT)

    @classmethod
    def streams(cls, params: dict) -> tuple[tuple[str, ...], tuple[str, ...]]:
        # moment_ext only for an adaptive model (its metadata says)
        adaptive = model_is_adaptive(str(params.get("model", cls.PARAMETERS["model"].default)))
        return cls.PUBLISHES, tuple(t for t in cls.SUBSCRIBES if adaptive or t != topics.MOMENT_EXT)

    def __init__(self):
        # the model decides which inputs a tick needs: an adaptive one takes moment_ext too
        super().__init__("gcnet_controller", ())
        P = self.params
        plant_limits = self.p.limits(P["rotor_limits"]) if P["rotor_limits"] else None
        # a model made for another vehicle than this node's ``vehicle`` is refused (policy.check_vehicle)
        self.policy = GcnetPolicy.load(model_path(P["model"]), expect_limits=plant_limits, backend=P["backend"],
                                       expect_vehicle=self.p)
        flat = list(P["targets"])
        if len(flat) % 3:
            raise ValueError("parameter targets must hold x, y, z triples")
        mode = P["mode"]
        if mode == "gates" and self.policy.task != "waypoint":
            raise ModelError(f"gate mode needs a waypoint model, {self.policy.path} is a {self.policy.task} model")
        self.tracker = TargetTracker(np.reshape(flat, (-1, 3)), mode, P["switch_period"], P["switch_radius"])
        self.stale_after = P["stale_after"]
        self.join.kinds = frozenset(("state", "rotors", "moment") if self.policy.adaptive else ("state", "rotors"))
        self.t0_ns: int | None = None
        self.last_moment_ns = -1
        self.moment_degraded = False   # flying with M_ext = 0 while the moment estimator is silent
        self.pub_target = self.stream_publisher(PoseStamped, topics.TARGET, LATCHED_QOS)
        self.stream_subscription(JointState, topics.ROTOR_SPEEDS, self._on_rotors)
        if self.policy.adaptive:
            self.stream_subscription(Vector3Stamped, topics.MOMENT_EXT, self._on_moment)
        self.announce_ready()
        inputs = [topics.STATE, topics.ROTOR_SPEEDS] + ([topics.MOMENT_EXT] if self.policy.adaptive else [])
        self.get_logger().info(f"model {self.policy.path} ({self.policy.variant} {self.policy.task}) on "
                               f"{self.policy.backend_note}, {len(flat) // 3} targets, mode {mode}; waiting for "
                               f"{', '.join(inputs)} of each tick")

    # -- inputs: keyed by stamp so that a tick is computed once all of its inputs are in hand
    def _on_rotors(self, msg: JointState) -> None:
        ns = self._add_rotors(msg)
        if ns is None:
            return
        if "moment" in self.join.kinds and self._stale("moment", ns, self.last_moment_ns, self.stale_after):
            # the moment estimate is an extra input: without it, fly on it as zero (the nominal case)
            if not self.moment_degraded:
                self.moment_degraded = True
                why = f"{topics.MOMENT_EXT} stale by {(ns - self.last_moment_ns) * 1e-9:.3f} s"
                self.get_logger().error(f"degraded at t = {ns * 1e-9:.3f} s: {why}; flying with M_ext = 0")
                self.event("degraded", ns * 1e-9, reason=why, input=topics.MOMENT_EXT)
            self.join.add(ns, "moment", np.zeros(3))
        if self._stale("state", ns, self.last_state_ns, self.stale_after):
            self._failsafe(ns, f"state stale by {(ns - self.last_state_ns) * 1e-9:.3f} s")
            return
        self._try(ns)

    def _on_moment(self, msg: Vector3Stamped) -> None:
        ns = stamp_ns(msg.header.stamp)
        self._last_wall["moment"] = time.monotonic()
        self.last_moment_ns = max(self.last_moment_ns, ns)
        if self.moment_degraded:
            self.moment_degraded = False
            self.event("degraded_cleared", ns * 1e-9, input=topics.MOMENT_EXT)
        if self.join.add(ns, "moment", np.array([msg.vector.x, msg.vector.y, msg.vector.z])):
            self._try(ns)

    def _try(self, ns: int) -> None:
        if not self.join.complete(ns):
            return
        entry = self.join.get(ns)
        x = np.concatenate([entry["state"], entry["rotors"]])
        m = entry.get("moment", _NO_MOMENT)
        if not math.isfinite(float(x.sum()) + float(m.sum())):   # finite only when every entry is
            self._failsafe(ns, "non-finite state, rotor speeds or moment estimate")
            return
        if self.t0_ns is None:
            self.t0_ns = ns
            self._announce_target(ns)
        change = self.tracker.update((ns - self.t0_ns) * 1e-9, x)
        if change.index is not None:
            self._announce_target(ns, lap=change.lap)
        net_in = self.tracker.network_input(x)
        u = self.policy.one(np.concatenate([net_in, m]) if self.policy.adaptive else net_in)
        self._clear_failsafe(ns)
        self._publish(ns, self.policy.limits.to_rpm(u))

    def markers(self, ns: int):
        """The targets (gates mode: the gates with their switch radius, closed as a lap)."""
        gates = self.tracker.mode == "gates"
        return view.waypoint_markers(ns, self.tracker.waypoints, closed=gates,
                                     gate_radius=self.tracker.switch_radius if gates else 0.0)

    def _announce_target(self, ns: int, lap: int | None = None) -> None:
        tgt = self.tracker.target
        yaw = self.tracker.frame_yaw
        self.pub_target.publish(pose_msg(ns, tgt, euler_to_quat(np.array([0.0, 0.0, yaw]))))
        fields = {"index": self.tracker.index, "position": [float(v) for v in tgt]}
        if lap is not None:
            fields["lap"] = lap
        self.event("target", ns * 1e-9, **fields)


def main(args=None) -> int:
    return node_main(GcnetNode, args, "gcnet_controller")


if __name__ == "__main__":
    raise SystemExit(main())
