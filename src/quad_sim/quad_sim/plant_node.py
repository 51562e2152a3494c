"""``plant``: the simulated Bebop as a node. Owns time: publishes /clock, imu, rotor_speeds,
ground_truth/odom (and, inline, optitrack/pose) each tick; takes rotor_cmd.

Lockstep (default): publish tick k, wait for the rotor_cmd stamped t_k (``cmd_timeout`` wall
seconds; a miss is counted and the last command held), then step. Reproducible, and as fast as
the graph allows. Free-running (``lockstep:=false``): tick k is published when the wall clock
reaches wall0 + k T (T the control period); its command must arrive before tick k+1 is due
(the deadline), else the last command is held over the tick and a missed deadline counted.
Every tick waits, from the first: until the estimator has its first pose, it publishes
uninitialised states and the controllers answer with hover trim. ``init_hold`` [s] optionally
holds trim without waiting for commands at the start.

Who may command the rotors: with the run's key (``quad_model.guard.run_key``: the launcher gives
one per run, on a pipe the process inherits, never as a parameter) the plant
obeys only rotor_cmd signed with it (``quad_model.guard``: the controller the run started),
and only for the tick in flight (lockstep), or that tick and the one before (free-running, a late
answer). Others are refused and counted (``foreign_cmds``, ``out_of_tick_cmds`` in the ``end``
event), the first of each kind with a ``cmd_refused`` event naming rotor_cmd's publishers. A
composed plant takes its controller's commands intra-process; it watches DDS for other
publishers of rotor_cmd, so that those are counted too.

Degraded lockstep: when no command comes within ``cmd_timeout`` (the controller is gone or
frozen) the plant commands hover trim itself (``commander_lost`` event, ``commander_back``
once commands return) and paces ticks to the wall clock until then, each tick waiting one
period for its command, so that a controller outage lasts in sim time what it lasts in wall
time. (A controller in its own failsafe answers every tick, so lockstep goes on as ever.)

Faults (flight_bringup.fault_runner): ``hold_at`` [s] lists ticks before which the plant waits
for the launcher to apply a process fault (``fault_due`` event, answered on flight/fault_ack),
so that process faults hit the same tick in every run. In lockstep the plant also waits, before its
next tick, from a launcher's ``node_died`` event with policy respawn until that node's
``respawned`` (the simulation waits for the graph; see flight_bringup.fault_runner).

Timing, in both modes (the ``end`` event and the run's summary carry it): the latency from a
tick's publish to the arrival of its rotor_cmd (p50, p99, max; a command that came after its
deadline counts with its true latency, ticks of the initial hold not at all), missed deadlines
(commands that came more than one period after their tick, or never), how late ticks were
published against the wall clock (free-running), and the plant's own compute time per tick.
"""
from __future__ import annotations

import math
import time

import numpy as np
import rclpy
from nav_msgs.msg import Path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from tf2_msgs.msg import TFMessage

from flight_ros import messages as msgs
from flight_ros import view
from flight_ros.cdr import stamp_if_any
from flight_ros.container import node_main
from flight_ros.node import FlightNode
from flight_ros.params import VEHICLE_PARAMETERS, Param, load_vehicle
from flight_ros.qos import LATCHED_QOS, STREAM_QOS
from flight_ros.timing import CommandLatency, TickTimer, TimingHistogram, stats_ms
from quad_model import guard, topics
from quad_model.crash import CrashRules
from quad_model.trim import hover_command, hover_state
from quad_model.units import rpm_to_rad_s

from .disturbances import PlantConfigError, DisturbanceConfig
from .mocap import MocapConfig, MocapCore
from .plant import PlantCore
from .sensors import SensorConfig
from .settings import DEFAULTS as _P
from .config_check import checked_disturbances, checked_mocap, checked_sensors

# the defaults are the cores' own (and the scenario schema's, quad_sim.sections, which takes them)
_D, _S, _M, _C = DisturbanceConfig(), SensorConfig(), MocapConfig(), CrashRules()
SCHEMA_CHECKED = Param(False, "set by the launcher: these parameters passed the scenario schema (quad_sim.sections) "
                              "already; false: the node checks them itself (pydantic, ~0.15 s of start-up)")
MOCAP_PARAMETERS = {
    "mocap.rate": Param(_M.rate, "Hz, capture rate"),
    "mocap.latency": Param(_M.latency, "s, capture to release"),
    "mocap.position_noise": Param(_M.position_noise, "m, std per axis"),
    "mocap.attitude_noise_deg": Param(math.degrees(_M.attitude_noise), "deg, std per axis"),
    "mocap.drop_probability": Param(_M.drop_probability, "chance that a capture is lost"),
    "mocap.dropouts": Param([0.0], "s, flat [t_start, t_end, ...] windows without poses; [0.0]: none"),
}


def mocap_config(params: dict) -> MocapConfig:
    """The mocap.* parameters -> the mocap configuration, checked by the schema unless the
    launcher did (``schema_checked``)."""
    flat = list(params["mocap.dropouts"])
    if len(flat) % 2 == 1 and flat != [0.0]:
        raise PlantConfigError("parameter mocap.dropouts must hold pairs t_start, t_end")
    windows = [flat[i:i + 2] for i in range(0, len(flat) - 1, 2)]
    if not params["schema_checked"]:   # started by hand: the schema checks them (the launcher did already)
        raw = {k.split(".", 1)[1]: params[k] for k in MOCAP_PARAMETERS if k != "mocap.dropouts"}
        checked_mocap({**raw, "dropouts": windows}, source="parameters")
    return MocapConfig(params["mocap.rate"], params["mocap.latency"], params["mocap.position_noise"],
                       math.radians(params["mocap.attitude_noise_deg"]), tuple(map(tuple, windows)),
                       params["mocap.drop_probability"])


# free-running: the last part of the wait for a tick's wall-clock time is spent spinning [s]
SPIN_MARGIN = 0.0003


def _gids_by_key(endpoints: dict[str, dict[tuple[str, str], set[bytes]]]) -> dict[tuple[str, str], set[bytes]]:
    """{node: {key: GIDs}} (``PlantNode._endpoints``) -> {key: GIDs of every node}."""
    out: dict[tuple[str, str], set[bytes]] = {}
    for by_key in endpoints.values():
        for key, gids in by_key.items():
            out.setdefault(key, set()).update(gids)
    return out


def _plant_core(P: dict, p, lim) -> tuple["PlantCore", "MocapCore | None", float]:
    """The plant's pure core from its parameters ``P`` (vehicle ``p``, rotor limits ``lim``): its
    disturbances, sensors and crash rule (checked by the schema when the launcher has not), the
    inline mocap where asked -> (core, mocap or None, the largest command the rotors reach)."""
    physics_rate, control_rate = P["physics_rate"], P["control_rate"]
    substeps = int(round(physics_rate / control_rate))
    if substeps < 1 or abs(substeps * control_rate - physics_rate) > 1e-6:
        raise PlantConfigError("parameter physics_rate must be an integer multiple of control_rate")
    seed = P["seed"]
    scale_keys = list(P["disturbances.model_scale_keys"])
    scale_values = list(P["disturbances.model_scale_values"])
    if len(scale_keys) != len(scale_values):
        raise PlantConfigError("parameters disturbances.model_scale_keys and model_scale_values must have equal lengths")
    model_scale = {k: v for k, v in zip(scale_keys, scale_values) if k}
    if not P["schema_checked"]:   # started by hand: the schema checks them (the launcher did already)
        checked_disturbances({
            "constant_moment": list(P["disturbances.constant_moment"]),
            "side_weight": {"moment": list(P["disturbances.side_weight_moment"]),
                            "mass": P["disturbances.side_weight_mass"]},
            "forward_pitch": {"gain": P["disturbances.forward_pitch_gain"],
                              "cutoff_hz": P["disturbances.forward_pitch_cutoff_hz"]},
            "model_scale": model_scale,
            "battery_sag": P["disturbances.battery_sag"], "cmd_delay_ticks": P["disturbances.cmd_delay_ticks"],
        }, source="parameters")
        checked_sensors({
            "accel_noise": P["sensors.accel_noise"], "gyro_noise": P["sensors.gyro_noise"],
            "rotor_noise": P["sensors.rotor_noise"], "accel_bias": list(P["sensors.accel_bias"]),
            "gyro_bias": list(P["sensors.gyro_bias"])}, source="parameters")
    # one construction whoever checked them
    dist = DisturbanceConfig(
        np.array(P["disturbances.constant_moment"], dtype=float),
        np.array(P["disturbances.side_weight_moment"], dtype=float), P["disturbances.side_weight_mass"],
        P["disturbances.forward_pitch_gain"], P["disturbances.forward_pitch_cutoff_hz"], model_scale,
        P["disturbances.battery_sag"], P["disturbances.cmd_delay_ticks"])
    sensors = SensorConfig(P["sensors.accel_noise"], P["sensors.gyro_noise"], P["sensors.rotor_noise"],
                           np.array(P["sensors.accel_bias"], dtype=float), np.array(P["sensors.gyro_bias"], dtype=float))
    crash = CrashRules(ground_z=P["crash.ground_z"], arena_half_size=P["crash.arena_half_size"])
    pos, yaw = list(P["initial_position"]), P["initial_yaw"]
    core = PlantCore(p, lim, hover_state(p, pos, yaw), 1.0 / physics_rate, substeps,
                      dist, sensors, crash, seed)
    mocap = MocapCore(mocap_config(P), np.random.default_rng([seed, 2])) if P["mocap_inline"] else None
    return core, mocap, dist.u_max(lim)


class PlantNode(FlightNode):
    PARAMETERS = {
        **VEHICLE_PARAMETERS,
        "params_file": Param("", "a vehicle file (path) to fly instead of the shipped one that vehicle names "
                                  "(vehicle left at its default); empty: vehicle's"),
        "rotor_limits": Param(_P.rotor_limits, "rotor speed limit set of the vehicle's file: hover (Bebop 5000..10000 "
                                               "rpm) or waypoint"),
        "physics_rate": Param(_P.physics_rate, "Hz, RK4 integration rate (an integer multiple of control_rate)"),
        "control_rate": Param(_P.control_rate, "Hz, sensor and command rate"),
        "lockstep": Param(_P.lockstep, "wait for each tick's rotor_cmd (false: pace ticks to the wall clock)"),
        "duration": Param(_P.duration, "s of sim time to fly"),
        "cmd_timeout": Param(_P.cmd_timeout, "s of wall time to wait for a tick's rotor_cmd in lockstep"),
        "init_hold": Param(0.0, "s, hold hover trim at the start without waiting for commands"),
        "wait_for_start": Param(True, "wait for the launcher's flight/start before the first tick"),
        "seed": Param(_P.seed, "seed of the sensor noise and mocap"),
        "initial_position": Param(list(_P.hover_start), "m, NED start position (hovering)"),
        "initial_yaw": Param(_P.start_yaw, "rad, start heading"),
        "tf_rate": Param(topics.TF_RATE, "Hz (sim) of the true body's transform on /tf; 0: none"),
        "mocap_inline": Param(_P.mocap_inline, "publish optitrack/pose from this process (no mock_optitrack node)"),
        **MOCAP_PARAMETERS,
        "schema_checked": SCHEMA_CHECKED,
        "disturbances.constant_moment": Param(_D.constant_moment.tolist(), "N m, body frame"),
        "disturbances.side_weight_moment": Param(_D.weight_moment.tolist(), "N m, body frame, of an added weight"),
        "disturbances.side_weight_mass": Param(_D.weight_mass, "kg, of the added weight"),
        "disturbances.forward_pitch_gain": Param(_D.forward_pitch_gain, "N m s^2/m^2, pitch moment per squared forward speed (low-passed)"),
        "disturbances.forward_pitch_cutoff_hz": Param(_D.forward_pitch_cutoff_hz, "Hz, low-pass of that moment"),
        "disturbances.model_scale_keys": Param([""], "bebop.yaml coefficients to scale in the plant only"),
        "disturbances.model_scale_values": Param([1.0], "their factors"),
        "disturbances.battery_sag": Param(_D.battery_sag, "fraction of the model's w_max the rotors cannot reach"),
        "disturbances.cmd_delay_ticks": Param(_D.cmd_delay_ticks, "control ticks between a command and its action"),
        "sensors.accel_noise": Param(_S.accel_noise, "m/s^2, std per sample"),
        "sensors.gyro_noise": Param(_S.gyro_noise, "rad/s, std per sample"),
        "sensors.rotor_noise": Param(_S.rotor_noise, "rpm, std per sample"),
        "sensors.accel_bias": Param(_S.accel_bias.tolist(), "m/s^2"),
        "sensors.gyro_bias": Param(_S.gyro_bias.tolist(), "rad/s"),
        "crash.ground_z": Param(_C.ground_z, "m, NED height of the floor"),
        "crash.arena_half_size": Param(_C.arena_half_size, "m, half side of the arena"),
        "hold_at": Param([-1.0], "s, ticks before which to wait for the launcher's fault_ack; [-1.0]: none"),
        "hold_timeout": Param(10.0, "s of wall time to wait for a fault_ack"),
    }
    PUBLISHES = (topics.CLOCK, topics.IMU, topics.ROTOR_SPEEDS, topics.GROUND_TRUTH, topics.MOCAP_POSE,
                 topics.APPLIED_CMD, topics.EVENTS, topics.PROGRESS, topics.TF, topics.TF_STATIC, topics.PATH, topics.ENERGY)
    SUBSCRIBES = (topics.ROTOR_CMD, topics.START, topics.EVENTS, topics.FAULT_ACK)

    @classmethod
    def streams(cls, params: dict) -> tuple[tuple[str, ...], tuple[str, ...]]:
        # optitrack/pose from this process only with the mocap inline (else mock_optitrack's)
        inline = params.get("mocap_inline", cls.PARAMETERS["mocap_inline"].default)
        return tuple(t for t in cls.PUBLISHES if inline or t != topics.MOCAP_POSE), cls.SUBSCRIBES

    def __init__(self):
        super().__init__("plant")
        P = self.params
        self.p = load_vehicle(P, P["params_file"])
        self.lim = self.p.limits(P["rotor_limits"])
        self.lockstep = P["lockstep"]
        self.duration = P["duration"]
        self.cmd_timeout = P["cmd_timeout"]
        self.init_hold = P["init_hold"]
        self.wait_for_start = P["wait_for_start"]
        control_rate = P["control_rate"]
        self.core, self.mocap, self._u_max = _plant_core(P, self.p, self.lim)
        self.tick_ns = int(round(1e9 / control_rate))
        self.trim = np.full(4, hover_command(self.p, self.lim))
        self.u = self.trim.copy()
        self.cmd_ns = -1
        self.timeouts = 0
        self.bad_cmds = 0
        self._key = guard.run_key()   # the launcher's, on an inherited pipe; b"": any publisher is obeyed
        self.refused = {"foreign": 0, "out_of_tick": 0}
        self.commander_lost = False
        self._last_cmd_wall = 0.0
        self._holds = sorted((round(t * 1e9), i) for i, t in enumerate(P["hold_at"]) if t >= 0)
        self.hold_timeout = P["hold_timeout"]
        self._acks: set[int] = set()
        self._watch_dds = None
        self._waiting_for: set[str] = set()   # respawning nodes a lockstep plant waits for
        self._dead_endpoints: dict[str, dict] = {}   # their endpoints at the start (_endpoints)
        self._endpoints_at_start: dict[str, dict] = {}
        self._known_gids: dict[tuple[str, str], set[bytes]] = {}   # every endpoint seen at the last (re)start
        self.started = not self.wait_for_start
        # timing of the tick in flight: its stamp and when it went out (perf_counter s)
        self._tick_ns = -1
        self._tick_sent = 0.0
        self._tick_latency: float | None = None   # s, of the tick in flight's command, once in
        self.latency = CommandLatency()     # s, tick publish -> its rotor_cmd
        self.lateness = TimingHistogram()   # s, tick publish - its wall-clock due time (free-running)
        self.deadline_misses = 0
        self.compute = TickTimer()
        # refilled every tick (messages.py: building a message costs more than sending it)
        self._m_clock = Clock()
        self._m_imu = msgs.imu_msg(0, np.zeros(3), np.zeros(3))
        self._m_rotors = msgs.rotor_msg(0, np.zeros(4))
        # the Odometry convention: pose in map_ned, twist in the child frame (the true body)
        self._m_truth = msgs.odom_msg(0, np.zeros(16), twist_body=True, child=topics.TRUTH_BODY_FRAME)
        pub = self.stream_publisher
        self.pub_clock = pub(Clock, topics.CLOCK)
        self.pub_progress = pub(Clock, topics.PROGRESS, LATCHED_QOS)
        self.pub_imu = pub(msgs.Imu, topics.IMU)
        self.pub_rotors = pub(JointState, topics.ROTOR_SPEEDS)
        self.pub_truth = pub(msgs.Odometry, topics.GROUND_TRUTH)
        self.pub_pose = pub(msgs.PoseStamped, topics.MOCAP_POSE) if self.mocap else None
        # what the analysis integrates: the command each tick flew with, not every rotor_cmd recorded
        self.pub_applied = pub(Float64MultiArray, topics.APPLIED_CMD)
        self._applied: list[float] = []
        # the paper's E = int ||u||^2 dt of the applied commands, so far (zero-order hold, as the
        # summary integrates them), for a viewer's plot
        self.pub_energy = pub(Float64MultiArray, topics.ENERGY)
        self._energy = 0.0
        self._energy_msg = Float64MultiArray(data=[0.0, 0.0])
        # for ROS viewers (flight_ros.view): the true body on /tf, its FLU twin and map on /tf_static
        # (sent with the first tick, once every node is up), the flown path
        self.pub_tf_static = pub(TFMessage, topics.TF_STATIC, LATCHED_QOS)
        self.truth_tf = view.BodyTf(pub(TFMessage, topics.TF), topics.TRUTH_BODY_FRAME, P["tf_rate"])
        self.trail = view.PathTrail(pub(Path, topics.PATH))
        self._static_sent = False
        self._graph_topics = [self.resolve_topic_name(t) for t in topics.TYPES]
        self.declare_event_publisher()
        self.stream_subscription(JointState, topics.ROTOR_CMD, self._on_cmd, timed=False)
        self.stream_subscription(String, topics.START, self._on_start, LATCHED_QOS, timed=False)
        self.event_subscription(self._on_event)   # only the run's events (a forged end or death)
        if self._holds:
            self.stream_subscription(String, topics.FAULT_ACK, lambda m: self._acks.add(int(m.data)), LATCHED_QOS,
                                     timed=False, intra=False)
        if self.bus is not None:
            from rclpy.clock import Clock as RosClock, ClockType

            self._watch_timer = self.create_timer(0.5, self._watch_rotor_cmd,
                                                  clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.announce_ready()
        mode = "lockstep" if self.lockstep else "free-running (wall clock)"
        self.get_logger().info(f"plant up: {mode} at {control_rate:g} Hz for {self.duration:g} s, dynamics "
                               f"{self.core.dynamics_impl}; waiting for "
                               f"{'the flight/start signal' if self.wait_for_start else 'rotor_cmd'}")

    def _on_start(self, _msg: String) -> None:
        self.started = True

    def _on_event(self, msg: String) -> None:
        d = msg.data
        if '"node_died"' not in d and '"respawned"' not in d:
            return  # most events are neither: skip parsing them
        ev = msgs.json_event(msg) or {}
        kind = ev.get("event")
        if kind == "node_died" and ev.get("policy") == "respawn":
            node = str(ev.get("node"))
            self._waiting_for.add(node)
            # as the graph was at the start: by now the dead node's endpoints may be gone already
            self._dead_endpoints.setdefault(node, self._endpoints_at_start.get(node, {}))
        elif kind == "respawned":
            self._waiting_for.discard(str(ev.get("node")))

    def _endpoints(self) -> dict[str, dict[tuple[str, str], set[bytes]]]:
        """{node: {("sub" | "pub", topic): GIDs}} of the endpoints on the graph's topics, as this
        plant's participant (the container's, when composed) sees them."""
        out: dict[str, dict[tuple[str, str], set[bytes]]] = {}
        for kind, info in (("sub", self.get_subscriptions_info_by_topic), ("pub", self.get_publishers_info_by_topic)):
            for topic in self._graph_topics:
                for i in info(topic):
                    out.setdefault(i.node_name, {}).setdefault((kind, topic), set()).add(bytes(i.endpoint_gid))
        return out

    def _reconnected(self) -> bool:
        """True once each respawned node has, as seen from here, a new endpoint for every one its
        dead predecessor had. The node announces itself back when IT has matched its peers; this
        side may not have discovered it yet (seen: a respawned EKF that had the imu stream, while
        its state/odom reached no one here for the rest of the flight). An endpoint counts as new
        by its GID, whatever node name it shows: the name comes with the participant's
        ros_discovery_info, which can lag the endpoints by a heartbeat period (~3 s)."""
        wanted: dict[tuple[str, str], int] = {}
        for old in self._dead_endpoints.values():
            for key, gids in old.items():
                wanted[key] = wanted.get(key, 0) + len(gids)
        now = _gids_by_key(self._endpoints()) if wanted else {}
        return all(len(now.get(key, set()) - self._known_gids.get(key, set())) >= n for key, n in wanted.items())

    def on_refused(self, topic: str, reason: str, data: bytes) -> None:
        """A rotor_cmd refused at its gate (unsigned, bad tag, another sender, a replay) counts as
        foreign, as a command whose own tag fails does."""
        if topic == self.resolve_topic_name(topics.ROTOR_CMD):
            self._refuse_foreign(data)
        else:
            super().on_refused(topic, reason, data)

    def _refuse_foreign(self, data: bytes) -> None:
        """A rotor_cmd (its CDR bytes) not signed by the run's controller: refused as foreign."""
        ns = stamp_if_any(data)
        self._refuse("foreign", -1 if ns is None else ns)

    def _refuse(self, why: str, ns: int) -> None:
        self.refused[why] += 1
        if self.refused[why] == 1:
            pubs = sorted({i.node_name for i in self.get_publishers_info_by_topic(self.resolve_topic_name(topics.ROTOR_CMD))})
            text = ("not signed by the run's controller" if why == "foreign" else
                    f"stamped {ns * 1e-9:.3f} s, outside the tick in flight ({self._tick_ns * 1e-9:.3f} s)")
            self.event("cmd_refused", max(self._tick_ns, 0) * 1e-9, reason=why, stamp=ns * 1e-9, publishers=pubs)
            self.get_logger().error(f"refused a rotor_cmd {text}; rotor_cmd publishers: {', '.join(pubs)}")
        self.warn(f"cmd_{why}", f"refused rotor_cmd ({why})", first=1, every=1000)

    def _on_cmd(self, msg: JointState) -> None:
        try:
            w = msgs.rotors_from_msg(msg)
        except ValueError as exc:
            self.bad_cmds += 1
            self.warn("cmd_malformed", f"rejected rotor_cmd: {exc}")
            return
        ns = msgs.stamp_ns(msg.header.stamp)
        if self._key and not guard.verify(self._key, ns, msg.velocity, msg.header.frame_id, msg.name):
            self._refuse("foreign", ns)
            return
        if not math.isfinite(float(w.sum())):   # finite only when every speed is
            self.bad_cmds += 1
            self.warn("cmd_nonfinite", "rejected non-finite rotor_cmd; holding the last command")
            return
        if self.commander_lost:
            # alive again (its first answers may be for old ticks: refused below); lockstep resumes
            self.commander_lost = False
            self._last_cmd_wall = time.perf_counter()
            self.event("commander_back", max(self._tick_ns, 0) * 1e-9, stamp=ns * 1e-9)
            self.get_logger().info(f"rotor_cmd back (stamped {ns * 1e-9:.3f} s)")
        # a genuine answer counts with its latency whether it is in time, late but still used
        # (free-running: the tick before), or too late and refused
        lat = self.latency.answer(ns, time.perf_counter())
        if ns != self._tick_ns and (self.lockstep or ns != self._tick_ns - self.tick_ns or ns <= self.cmd_ns):
            self._refuse("out_of_tick", ns)
            return
        if ns == self._tick_ns and lat is not None:   # (a repeat keeps the first answer's)
            self._tick_latency = lat
        self.u = self.lim.to_u(w)
        self.cmd_ns = ns
        self._last_cmd_wall = time.perf_counter()

    def _cmd_watcher(self, topic: str):
        """rotor_cmd over DDS in a composed plant (the watcher thread), as CDR bytes: the
        controller's own (signed by it: guard.StreamGate), also delivered intra-process, are
        skipped; any other is refused and counted, under the topic's gate too."""
        gate = self.stream_gate(topic) if self._key else None

        def on_bytes(data: bytes) -> None:
            if gate is None or gate.check(data) is None:
                self._refuse_foreign(data)
        return on_bytes

    def _watch_rotor_cmd(self) -> None:
        """Composed: once rotor_cmd has a publisher beyond the local controller, listen on DDS too,
        on a node and executor of their own in a thread: the container's executor serves DDS
        only between intra-process deliveries, one callback at a time, too seldom for a
        500 Hz intruder (and its DDS copies of the controller's commands)."""
        if not self.bus.finalized:
            return
        topic = self.resolve_topic_name(topics.ROTOR_CMD)
        if topic in self.bus.publishers and self.count_publishers(topic) <= 1:
            return  # only the local controller: keep looking
        if topic in self.bus.publishers:
            import threading

            from rclpy.executors import SingleThreadedExecutor

            node = rclpy.create_node(f"{self.get_name()}_cmd_watch", context=self.context)
            node.create_subscription(JointState, topics.ROTOR_CMD, self._cmd_watcher(topic), STREAM_QOS, raw=True)
            ex = SingleThreadedExecutor(context=self.context)
            ex.add_node(node)
            self._watch_dds = (node, ex)
            threading.Thread(target=self._spin_watch, args=(ex,), daemon=True).start()
        # else the commands come over DDS anyway, and _on_cmd sees every publisher's
        self.destroy_timer(self._watch_timer)

    def _spin_watch(self, ex) -> None:
        try:
            while rclpy.ok(context=self.context) and self._watch_dds is not None:
                ex.spin_once(timeout_sec=0.1)
        except Exception:  # the context shut down under it: the flight is over
            pass

    def close(self) -> None:
        if self._watch_dds is not None:
            node, ex = self._watch_dds
            self._watch_dds = None
            ex.shutdown(timeout_sec=1.0)
            node.destroy_node()

    def _await_respawn(self, spinner, ns: int) -> None:
        """Lockstep: wait (serving callbacks) until every respawning node is back (60 s at most)."""
        self.get_logger().warning(f"waiting at t = {ns * 1e-9:.3f} s for {', '.join(sorted(self._waiting_for))} "
                                  f"to come back")
        t_end = time.monotonic() + 60.0
        while not (back := not self._waiting_for and self._reconnected()) and rclpy.ok() and time.monotonic() < t_end:
            spinner.spin_once(0.01)
        if not back:
            late = sorted(self._waiting_for | set(self._dead_endpoints))
            self.get_logger().error(f"{', '.join(late)} not back within 60 s; flying on")
            self._waiting_for.clear()
        self._dead_endpoints.clear()
        self._known_gids = _gids_by_key(self._endpoints())   # the next respawn must bring newer ones

    def _hold(self, spinner, index: int, ns: int) -> None:
        """Wait (serving callbacks) until the launcher has applied process fault ``index``."""
        self.event("fault_due", ns * 1e-9, index=index)
        t_end = time.monotonic() + self.hold_timeout
        while index not in self._acks and rclpy.ok():
            if time.monotonic() > t_end:
                self.get_logger().error(f"no fault_ack {index} within {self.hold_timeout} s; flying on")
                return
            spinner.spin_once(0.01)

    def _publish_tick(self) -> None:
        ns = self.core.tick_index * self.tick_ns
        r = self.core.readings()
        if self.mocap is not None:
            # released before the tick's imu so the estimator has it in hand (see the EKF's apply rule)
            for pose in self.mocap.tick(r.t, r.truth[0:3], r.truth[6:9]):
                self.pub_pose.publish(msgs.pose_msg(int(round(pose.stamp * 1e9)), pose.position, pose.quaternion))
        self._tick_ns = ns
        self._tick_sent = time.perf_counter()
        self._tick_latency = None
        # what the estimators and controllers wait for first; the clock and the ground truth (the
        # recorder's) go out while they compute: each DDS publish costs ~0.1-0.3 ms between
        # processes, and no node of the tick chain reads /clock (they go by the messages' stamps)
        self.pub_imu.publish(msgs.imu_msg(ns, r.accel, r.gyro, self._m_imu))
        self.pub_rotors.publish(msgs.rotor_msg(ns, r.rotors, self._m_rotors))
        clock = self._m_clock
        msgs.set_time(clock.clock, ns)
        self.pub_clock.publish(clock)
        if self.core.tick_index % 50 == 0:
            self.pub_progress.publish(Clock(clock=msgs.to_stamp(ns)))
        truth = msgs.odom_msg(ns, r.truth, twist_body=True, out=self._m_truth)
        self.pub_truth.publish(truth)
        if not self._static_sent:
            self._static_sent = True
            self.pub_tf_static.publish(view.static_transforms(ns, topics.TRUTH_BODY_FRAME,
                                                              topics.TRUTH_BODY_FLU_FRAME, with_map=True))
        self.truth_tf.offer(ns, truth.pose.pose)
        self.trail.offer(ns, truth.pose.pose)

    def _record_applied(self, ns: int, u: np.ndarray) -> None:
        """Keep tick ns's applied command (normalized (4,)); every APPLIED_BATCH ticks it goes out."""
        w = rpm_to_rad_s(self.lim.to_rpm(u))
        t = ns // 1_000_000_000 + (ns % 1_000_000_000) * 1e-9   # as a header stamp reads, to the bit
        self._applied.extend((t, float(w[0]), float(w[1]), float(w[2]), float(w[3])))
        if len(self._applied) >= 5 * topics.APPLIED_BATCH:
            self._publish_applied()
            self._energy_msg.data = [t, self._energy]   # the integral up to this tick's command
            self.pub_energy.publish(self._energy_msg)
        self._energy += float(u[0] * u[0] + u[1] * u[1] + u[2] * u[2] + u[3] * u[3]) * self.tick_ns * 1e-9

    def _publish_applied(self) -> None:
        if self._applied:
            rows = len(self._applied) // 5
            msg = Float64MultiArray(data=self._applied)
            msg.layout.dim = [MultiArrayDimension(label="tick", size=rows, stride=5 * rows),
                              MultiArrayDimension(label="t_s,w1,w2,w3,w4 (rad/s)", size=5, stride=5)]
            self.pub_applied.publish(msg)
            self._applied = []

    def _await_command(self, spinner, ns: int, deadline: float, timeout_is_error: bool) -> None:
        """Spin until tick ns's rotor_cmd is in or the wall-clock deadline (perf_counter s) passes.

        The graph gets at least one turn even when the deadline has passed already (a tick
        published late): a late command is late, but a tick's inputs are always delivered."""
        spinner.spin_once(0.0)
        while self.cmd_ns < ns and rclpy.ok():
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                if timeout_is_error:
                    self.timeouts += 1
                    self.warn("cmd_timeout", f"no rotor_cmd for t = {ns * 1e-9:.3f} s within {self.cmd_timeout} s "
                                             f"(last command stamped {self.cmd_ns * 1e-9:.3f} s); hover trim")
                if not self.commander_lost and (timeout_is_error
                                                or time.perf_counter() - self._last_cmd_wall > self.cmd_timeout):
                    self.commander_lost = True
                    self.event("commander_lost", ns * 1e-9, last_cmd=self.cmd_ns * 1e-9)
                    self.get_logger().error(f"no rotor_cmd since t = {self.cmd_ns * 1e-9:.3f} s: commanding hover "
                                            f"trim, ticks paced to the wall clock")
                return
            spinner.spin_once(min(remaining, 0.1))

    def _wait_until(self, spinner, due: float) -> None:
        """Serve callbacks until the perf_counter time ``due``: waits in the executor until
        SPIN_MARGIN before it (a timed wait here overshoots by 0.1-0.2 ms, at p99 by 1-2 ms),
        then spins on the clock, as real-time loops do."""
        while rclpy.ok() and (remaining := due - time.perf_counter()) > SPIN_MARGIN:
            spinner.spin_once(remaining - SPIN_MARGIN)
        while time.perf_counter() < due:
            pass

    def run(self, spinner) -> None:
        """Fly: the process's driving loop (``spinner.spin_once`` lets every callback run)."""
        while rclpy.ok() and not self.started:
            spinner.spin_once(0.05)
        self._endpoints_at_start = self._endpoints()
        self._known_gids = _gids_by_key(self._endpoints_at_start)
        # u_max: the largest normalized command the rotors reach (1 but under battery sag): the
        # limit the analysis measures saturation against
        self.event("start", 0.0, lockstep=self.lockstep, w_min=self.lim.w_min, w_max=self.lim.w_max,
                   u_max=round(self._u_max, 12),
                   control_rate=1e9 / self.tick_ns)
        n_ticks = int(round(self.duration * 1e9 / self.tick_ns))
        period = self.tick_ns * 1e-9
        wall0 = time.perf_counter()
        self._last_cmd_wall = wall0
        end_reason = "duration"
        paced: tuple[int, float] | None = None   # lockstep paced to the wall clock since (tick, wall)
        try:
            while rclpy.ok() and self.core.tick_index < n_ticks:
                k = self.core.tick_index
                ns = k * self.tick_ns
                while self._holds and ns >= self._holds[0][0]:
                    t_hold = time.perf_counter()
                    self._hold(spinner, self._holds.pop(0)[1], ns)
                    wall0 += time.perf_counter() - t_hold   # free-running: the hold is not lateness
                    paced = None
                if self._waiting_for and self.lockstep:
                    self._await_respawn(spinner, ns)
                    paced = None
                if self.lockstep and self.commander_lost:
                    paced = paced or (k, time.perf_counter())
                else:
                    paced = None
                if not self.lockstep:
                    self._wait_until(spinner, wall0 + k * period)
                elif paced:
                    self._wait_until(spinner, paced[1] + (k - paced[0]) * period)
                t0 = time.perf_counter()
                self._publish_tick()
                if not self.lockstep:
                    self.lateness.add(self._tick_sent - (wall0 + k * period))
                holding = self.lockstep and ns * 1e-9 < self.init_hold
                if not holding:   # the initial hold steps on without waiting for commands
                    self.latency.sent(ns, self._tick_sent)
                self.compute.add(ns, time.perf_counter() - t0)
                if holding:
                    spinner.spin_once(0.0)
                elif paced:
                    self._await_command(spinner, ns, paced[1] + (k + 1 - paced[0]) * period, False)
                elif self.lockstep:
                    self._await_command(spinner, ns, time.perf_counter() + self.cmd_timeout, True)
                else:
                    self._await_command(spinner, ns, wall0 + (k + 1) * period, False)
                if not holding and (self.cmd_ns < ns or (self._tick_latency or 0.0) > period):
                    self.deadline_misses += 1
                t0 = time.perf_counter()
                applied = self.trim if holding or self.commander_lost else self.u
                self._record_applied(ns, applied)
                crashed = self.core.step(applied)
                self.compute.add(ns, time.perf_counter() - t0)
                if crashed:
                    end_reason = "crash"
                    self._publish_tick()
                    self.event("crash", self.core.t, reason=self.core.crash_reason,
                               position=[round(float(v), 4) for v in self.core.x[0:3]])
                    self.get_logger().error(f"crash ({self.core.crash_reason}) at t = {self.core.t:.3f} s")
                    break
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the flight ends here, and says so (and which)
            end_reason = f"interrupted: {getattr(spinner, 'stop_signal', None) or 'stopped'} to the plant's process"
        self._publish_applied()
        wall = time.perf_counter() - wall0
        rtf = self.core.t / wall if wall > 0 else None
        self.event("end", self.core.t, reason=end_reason, ticks=self.core.tick_index, cmd_timeouts=self.timeouts,
                   rejected_cmds=self.bad_cmds, foreign_cmds=self.refused["foreign"],
                   out_of_tick_cmds=self.refused["out_of_tick"], refused=self.refused_counts(),
                   wall_s=round(wall, 3),
                   real_time_factor=round(rtf, 3) if rtf else None, lockstep=self.lockstep,
                   cmd_latency=stats_ms(self.latency.hist), deadline_misses=self.deadline_misses,
                   tick_lateness=stats_ms(self.lateness), compute=self.compute.summary())
        lat = stats_ms(self.latency.hist)
        self.get_logger().info(
            f"end ({end_reason}) at t = {self.core.t:.3f} s, {rtf or 0:.2f}x real time; command latency p50 "
            f"{lat['p50_ms']} ms, p99 {lat['p99_ms']} ms, max {lat['max_ms']} ms; {self.deadline_misses} missed "
            f"deadlines, {self.timeouts} command timeouts")
        # let the events reach every subscriber (the recorder) before the process ends: until each
        # has acknowledged them, 0.3 s at most (one that never does: a dead node not yet timed out)
        t_end = time.monotonic() + 0.3
        try:
            while time.monotonic() < t_end and not self._pub_event.acked():
                spinner.spin_once(0.01)
        except KeyboardInterrupt:
            pass


def main(args=None) -> int:
    return node_main(PlantNode, args, "plant")


if __name__ == "__main__":
    raise SystemExit(main())
