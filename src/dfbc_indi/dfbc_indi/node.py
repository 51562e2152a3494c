"""``dfbc_indi``: the DFBC baseline in the graph. state/odom + imu + rotor_speeds -> rotor_cmd.

For each tick t_k it waits until the state, the imu sample and the rotor speeds stamped t_k
have all arrived, then publishes rotor_cmd stamped t_k (the plant's lockstep key) and the
reference it tracked on ``dfbc/reference`` (nav_msgs/Odometry: pose = reference position and
yaw, twist in the WORLD frame (child_frame_id map_ned): linear = reference velocity,
angular.z = yaw rate). The plan starts at the first state's stamp.

Parameters (defaults from config/dfbc.yaml; ``config_file`` picks another file): alpha, laps,
total_time, corners (flat x, y, z list), the tracker gains (kp_pos, kd_vel, k_att, k_rate,
filter_cutoff_hz, control_period, max_tilt_deg, rotor_lead) and stale_after (default two
control periods).

Failsafe (a ``failsafe`` event on flight/events): when the tick's state is non-finite, or the
state is older than ``stale_after`` and the estimator has gone quiet (``LockstepController._stale``;
or it has not come at all that long after the first sensor
tick) when the tick's imu and rotor speeds are in, the node commands the hover-trim speed on
all four rotors, as the G&CNet node does: thrust that carries the weight with no attitude
action, the least harmful open-loop command. The INDI filters are reset, and normal control
resumes with the next good state (``failsafe_cleared``).
"""
from __future__ import annotations

import numpy as np
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import Imu, JointState

from flight_ros import view
from flight_ros.container import node_main
from flight_ros.controller import LockstepController
from flight_ros.messages import odom_msg, stamp_ns
from flight_ros.params import Param
from flight_ros.qos import LATCHED_QOS
from quad_model import topics

from .controller import ROTOR_LIMITS, DfbcController, DfbcSetup
from .indi import IndiGains, Measurement
from .min_snap import TrackSpec, plan_track

#: Hz of the plan's samples on dfbc/plan (a viewer's line; the controller samples it every tick)
PLAN_RATE = 20.0
GAIN_VECTORS = ("kp_pos", "kd_vel", "k_att", "k_rate")
GAIN_SCALARS = ("filter_cutoff_hz", "control_period", "max_tilt_deg", "rotor_lead")


def _defaults():
    """The defaults of config/dfbc.yaml (track, gains), the one source of the node's parameters."""
    setup = DfbcSetup.load()
    tr, g = setup.track, setup.gains
    table = {
        "config_file": Param("", "another dfbc.yaml for the planner and gains (and a track of its own); empty: the package's"),
        "alpha": Param(1.0, "time scale of the plan: p(alpha t); > 1 flies faster"),
        "corners": Param([float(v) for v in tr.corners.ravel()], "m, NED track corners as a flat x, y, z list"),
        "laps": Param(int(tr.laps), "laps of the plan"),
        "total_time": Param(float(tr.total_time), "s, the plan's duration at alpha 1"),
        "stale_after": Param(-1.0, "s, a state older than this when imu and rotor speeds are in: failsafe; "
                                   "< 0: two control periods"),
    }
    table.update({k: Param([float(v) for v in getattr(g, k)], "INDI gain vector (dfbc.yaml)") for k in GAIN_VECTORS})
    table.update({k: Param(float(getattr(g, k)), "INDI tracker setting (dfbc.yaml)") for k in GAIN_SCALARS})
    return table


class DfbcNode(LockstepController):
    PUBLISHES = (topics.ROTOR_CMD, topics.REFERENCE, topics.PLAN, topics.MARKERS, topics.EVENTS)
    SUBSCRIBES = (topics.STATE, topics.IMU, topics.ROTOR_SPEEDS)

    @classmethod
    def parameter_table(cls) -> dict[str, Param]:
        return _defaults()

    def __init__(self):
        super().__init__("dfbc_indi", ("imu", "rotors"))
        P = self.params
        setup = DfbcSetup.load(P["config_file"] or None)
        tr = setup.track
        # a config_file other than the package's gives the defaults of whatever was not set
        given = set(getattr(self, "_parameter_overrides", {}))
        pick = (lambda k, v: P[k] if k in given else v)
        corners = list(pick("corners", [float(v) for v in tr.corners.ravel()]))
        if len(corners) % 3 or len(corners) < 6:
            raise ValueError("parameter corners must hold at least two x, y, z triples")
        track = TrackSpec(np.reshape(corners, (-1, 3)), int(pick("laps", tr.laps)),
                          float(pick("total_time", tr.total_time)), tr.start_yaw, tr.first_yaw, tr.yaw_step)
        g = setup.gains
        gains = {k: [float(v) for v in pick(k, list(getattr(g, k)))] for k in GAIN_VECTORS}
        gains.update({k: float(pick(k, float(getattr(g, k)))) for k in GAIN_SCALARS})
        gains = IndiGains(**{**g.__dict__, **gains})
        self.alpha = float(P["alpha"])
        self.stale_after = float(P["stale_after"]) if P["stale_after"] >= 0 else 2.0 * gains.control_period
        self.trajectory = plan_track(track, setup.planner)
        self.ctrl = DfbcController(self.trajectory, self.p, self.p.limits(ROTOR_LIMITS), gains, self.alpha)
        self.lap_times = self.trajectory.lap_times(self.alpha)
        self.next_lap = 0
        self.nominal_period = gains.control_period
        self.first_input_ns: int | None = None
        self.prev_tick_ns: int | None = None
        self.period_warned = False
        self.ended = False
        self.pub_ref = self.stream_publisher(Odometry, topics.REFERENCE)
        self.pub_plan = self.stream_publisher(Path, topics.PLAN, LATCHED_QOS)
        self.corners = track.corners
        self._ref = odom_msg(0, np.zeros(12), twist_body=False, child=topics.WORLD_FRAME)  # refilled each tick
        self.stream_subscription(Imu, topics.IMU, self._on_imu)
        self.stream_subscription(JointState, topics.ROTOR_SPEEDS, self._on_rotors)
        self.announce_ready()
        self.get_logger().info(f"DFBC: {track.laps} laps of {track.corners.shape[0]} corners in "
                               f"{track.total_time} s, alpha {self.alpha} (flown in {self.ctrl.duration:.2f} s); "
                               f"waiting for {topics.STATE}, {topics.IMU} and {topics.ROTOR_SPEEDS} of each tick")

    # -- inputs, keyed by stamp: a tick is computed once all three of its inputs are in hand
    def _on_imu(self, msg: Imu) -> None:
        ns = stamp_ns(msg.header.stamp)
        a, w = msg.linear_acceleration, msg.angular_velocity
        if self.join.add(ns, "imu", np.array([a.x, a.y, a.z, w.x, w.y, w.z])):
            self._sensor_tick(ns)

    def _on_rotors(self, msg: JointState) -> None:
        ns = self._add_rotors(msg)
        if ns is not None:
            self._sensor_tick(ns)

    def _sensor_tick(self, ns: int) -> None:
        if self.first_input_ns is None:
            self.first_input_ns = ns
        if self.join.has(ns, "imu") and self.join.has(ns, "rotors"):
            since = self.last_state_ns if self.last_state_ns >= 0 else self.first_input_ns
            if self._stale("state", ns, since, self.stale_after):
                what = "stale" if self.last_state_ns >= 0 else "missing"
                self._failsafe(ns, f"state {what} for {(ns - since) * 1e-9:.3f} s")
                return
        self._try(ns)

    def _try(self, ns: int) -> None:
        if not self.join.complete(ns):
            return
        entry = self.join.get(ns)
        s, imu, w = entry["state"], entry["imu"], entry["rotors"]
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(imu)) and np.all(np.isfinite(w))):
            self._failsafe(ns, "non-finite state, imu or rotor speeds")
            return
        self._check_period(ns)
        t = ns * 1e-9
        m = Measurement(s[0:3], s[3:6], s[6:9], s[9:12], imu[0:3], w, gyro=imu[3:6])
        first = self.ctrl.t0 is None
        out, ref = self.ctrl.step(t, m)
        if first:
            self.event("dfbc_start", t, alpha=self.alpha, duration=self.ctrl.duration,
                       planned_lap_times=[round(t + v, 6) for v in self.lap_times.tolist()])
            self.pub_plan.publish(self._plan_msg(ns))
        self._lap_events(t)
        self._clear_failsafe(ns)
        self._publish(ns, out.w_cmd)
        # after the command: over DDS the plant has it while the reference (for the bag) goes out
        self.pub_ref.publish(self._reference_msg(ns, ref))

    def _lap_events(self, t: float) -> None:
        rel = t - self.ctrl.t0
        while self.next_lap < len(self.lap_times) and rel >= self.lap_times[self.next_lap] - 1e-9:
            self.next_lap += 1
            self.event("reference_lap", t, lap=self.next_lap)
        if not self.ended and rel >= self.ctrl.duration:
            self.ended = True
            self.event("reference_end", t)

    def _check_period(self, ns: int) -> None:
        # the filters are designed for the nominal period; a different graph rate shifts their cutoff
        if self.prev_tick_ns is not None and not self.period_warned:
            dt = (ns - self.prev_tick_ns) * 1e-9
            if abs(dt - self.nominal_period) > 0.05 * self.nominal_period:
                self.period_warned = True
                self.get_logger().warning(f"tick period {dt:.4f} s differs from control_period "
                                          f"{self.nominal_period} s the filters are designed for")
                self.event("dfbc_period_mismatch", ns * 1e-9, period=dt)
        self.prev_tick_ns = ns

    def _plan_msg(self, ns: int) -> Path:
        """The whole plan as flown from stamp ns (its start): PLAN_RATE samples of p(alpha t)."""
        t = np.arange(0.0, self.ctrl.duration + 1e-9, 1.0 / PLAN_RATE)
        ref = self.trajectory.sample(t, self.alpha)
        return view.path_msg(ns, t, ref.pos, ref.yaw)

    def markers(self, ns: int):
        """The track's corners and its closed line (a lap)."""
        return view.waypoint_markers(ns, self.corners, closed=True, name="track")

    def _reference_msg(self, ns: int, ref) -> Odometry:
        x = np.zeros(12)
        x[0:3], x[3:6], x[8], x[11] = ref.pos, ref.vel, ref.yaw, ref.yaw_rate
        return odom_msg(ns, x, twist_body=False, child=topics.WORLD_FRAME, out=self._ref)

    def _publish(self, ns: int, w_rpm: np.ndarray) -> None:
        super()._publish(ns, w_rpm)
        self.prev_tick_ns = ns

    def _failsafe(self, ns: int, why: str) -> None:
        # the filters hold pre-failsafe signals; start them afresh on the next good state
        self.ctrl.tracker.reset()
        super()._failsafe(ns, why)


def main(args=None) -> int:
    return node_main(DfbcNode, args, "dfbc_indi")


if __name__ == "__main__":
    raise SystemExit(main())
