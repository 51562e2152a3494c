"""Scenario files: the one definition of a flight (plant, sensors, disturbances, controller).

A scenario is a YAML file in ``config/scenarios/`` (or any path). It is validated as a whole
when loaded; every error names the file and the key. ``node_parameters()`` turns it into the
ROS parameters of each node of the graph (written to a --params-file by the launcher).

    base: defaults                # optional: merged under this file (config/defaults.yaml)
    name: hover_square            # defaults to the file name
    description: text
    duration: 20.0                # sim seconds
    seed: 1
    rotor_limits: hover           # a set of bebop.yaml
    control_rate: 500.0           # Hz: sensors, estimator and controller
    physics_rate: 1000.0          # Hz: plant integration
    lockstep: true
    start: {position: [0, 0, -1.5], yaw: 0.0}
    crash: {ground_z: 0.0, arena_half_size: 5.0}
    disturbances: {...}           # see quad_sim.disturbances
    sensors: {...}                # see quad_sim.sensors
    mocap: {...}                  # see quad_sim.mocap; inline: true hosts it in the plant process
    estimator: {ekf: {...}, moment: {...}}   # extra parameters of those nodes
    controller:
      type: gcnet | dfbc
      model: hover_nominal        # gcnet: a shipped model name or an .onnx path
      mode: timed | gates         # gcnet: switch targets every switch_period s, or on reaching a gate
      targets: [[x, y, z], ...]   # gcnet waypoints (NED, m), or 'track' for the track corners
                                  # (dfbc_indi's dfbc.yaml); track_offset: [[dx, dy, dz], ...] shifts them
      switch_period: 4.0
      params: {...}               # extra parameters of the controller node
    record: {storage: mcap, segment_seconds: 1.0}   # 0: one indexed file for the whole flight
    compose: all                  # process arrangement: all | chain | separate (flight_bringup.launcher)
    faults:                       # faults flown on purpose (flight_ros.faults): kill, freeze, starve a
      - {kind: kill, node: ekf, at: 1.0, signal: SIGKILL}   # node; drop, corrupt a topic; a rogue commander
    on_death: {ekf: respawn}      # node -> end (default) | continue | respawn
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from flight_ros.faults import Fault, FaultError, encode, isolated_nodes, parse_faults, parse_on_death, process_actions
from quad_model import topics
from quad_sim.disturbances import ConfigError, DisturbanceConfig
from quad_sim.mocap import MocapConfig
from quad_sim.sensors import SensorConfig

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "config" / "scenarios"
CONTROLLERS = {"gcnet": "gcnet_controller", "dfbc": "dfbc_indi"}
_TOP_KEYS = {"name", "description", "duration", "seed", "rotor_limits", "control_rate", "physics_rate",
             "lockstep", "start", "crash", "disturbances", "sensors", "mocap", "estimator", "controller",
             "record", "cmd_timeout", "track_offset", "compose", "faults", "on_death", "noise_scale"}
#: what ``noise_scale`` multiplies: the noise standard deviations (not the biases) of each section
NOISE_KEYS = {"sensors": ("accel_noise", "gyro_noise", "rotor_noise"), "mocap": ("position_noise", "attitude_noise_deg")}
ARRANGEMENTS = ("all", "chain", "separate")


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names the file and the key."""


@dataclass
class Scenario:
    """A validated scenario; ``raw`` keeps the mapping it came from (for the run's record)."""

    name: str
    source: str
    raw: dict
    duration: float
    seed: int
    rotor_limits: str
    control_rate: float
    physics_rate: float
    lockstep: bool
    start_position: list
    start_yaw: float
    controller: dict
    mocap_inline: bool
    adaptive: bool = False
    compose: str = "all"
    faults: list[Fault] = field(default_factory=list)
    on_death: dict[str, str] = field(default_factory=dict)

    @property
    def nodes(self) -> list[str]:
        """The node processes of the graph, by node name (the recorder comes on top)."""
        names = ["plant"]
        if not self.mocap_inline:
            names.append("mock_optitrack")
        names.append("ekf")
        if self.adaptive:
            names.append("moment_estimator")
        names.append(CONTROLLERS[self.controller["type"]])
        return names

    @property
    def controller_node(self) -> str:
        return CONTROLLERS[self.controller["type"]]

    def publishers(self) -> dict[str, str]:
        """Topic -> the node of this graph that publishes it (the streams between nodes)."""
        table = {topics.IMU: "plant", topics.ROTOR_SPEEDS: "plant", topics.GROUND_TRUTH: "plant",
                 topics.MOCAP_POSE: "plant" if self.mocap_inline else "mock_optitrack",
                 topics.STATE: "ekf", topics.ROTOR_CMD: self.controller_node}
        if self.adaptive:
            table[topics.MOMENT_EXT] = "moment_estimator"
        return table

    @property
    def isolated(self) -> list[str]:
        """Nodes that run in a process of their own whatever the arrangement (faults, on_death)."""
        return isolated_nodes(self.faults, self.on_death)

    def node_parameters(self) -> dict[str, dict[str, Any]]:
        """ROS parameters per node name (nested mappings become dotted names in a params file)."""
        r = self.raw
        # no node reads the ROS clock: each takes its time from the stamps of its inputs (the
        # recorder from the /clock messages it records), so no node subscribes /clock for it
        dist = r.get("disturbances") or {}
        dist_params: dict[str, Any] = {}
        if "constant_moment" in dist:
            dist_params["constant_moment"] = [float(v) for v in dist["constant_moment"]]
        if "side_weight" in dist:
            dist_params["side_weight_moment"] = [float(v) for v in dist["side_weight"].get("moment", [0, 0, 0])]
            dist_params["side_weight_mass"] = float(dist["side_weight"].get("mass", 0.0))
        if "forward_pitch" in dist:
            dist_params["forward_pitch_gain"] = float(dist["forward_pitch"].get("gain", 0.0))
            dist_params["forward_pitch_cutoff_hz"] = float(dist["forward_pitch"].get("cutoff_hz", 1.0))
        if "battery_sag" in dist:
            dist_params["battery_sag"] = float(dist["battery_sag"])
        if "cmd_delay_ticks" in dist:
            dist_params["cmd_delay_ticks"] = int(dist["cmd_delay_ticks"])
        if dist.get("model_scale"):
            dist_params["model_scale_keys"] = list(dist["model_scale"])
            dist_params["model_scale_values"] = [float(v) for v in dist["model_scale"].values()]
        mocap = {k: v for k, v in (r.get("mocap") or {}).items() if k != "inline"}
        if "dropouts" in mocap:
            mocap["dropouts"] = [float(v) for w in mocap["dropouts"] for v in w] or [0.0]
        mocap = {k: (float(v) if isinstance(v, int) and not isinstance(v, bool) else v) for k, v in mocap.items()}
        sensors = {k: ([float(x) for x in v] if isinstance(v, list) else float(v))
                   for k, v in (r.get("sensors") or {}).items()}
        plant = {
            "duration": self.duration, "seed": self.seed, "rotor_limits": self.rotor_limits,
            "control_rate": self.control_rate, "physics_rate": self.physics_rate, "lockstep": self.lockstep,
            "initial_position": [float(v) for v in self.start_position], "initial_yaw": self.start_yaw,
            "mocap_inline": self.mocap_inline, "cmd_timeout": float(r.get("cmd_timeout", 1.0)),
            "crash": {k: float(v) for k, v in (r.get("crash") or {}).items()},
            "disturbances": dist_params, "sensors": sensors, "mocap": mocap,
        }
        est = r.get("estimator") or {}
        params = {"plant": plant,
                  "ekf": dict(est.get("ekf") or {}),
                  "recorder": {}}
        if not self.mocap_inline:
            params["mock_optitrack"] = {"seed": self.seed, "mocap": mocap}
        if self.adaptive:
            params["moment_estimator"] = dict(est.get("moment") or {})
        c = self.controller
        ctrl = dict(c.get("params") or {})
        if c["type"] == "gcnet":
            ctrl.update(model=str(c["model"]), mode=c.get("mode", "timed"), rotor_limits=self.rotor_limits,
                        targets=[float(v) for t in c["targets"] for v in t],
                        switch_period=float(c.get("switch_period", 4.0)))
        elif r.get("track_offset"):  # the DFBC plans its own track: give it the shifted corners
            ctrl["corners"] = [float(v) for corner in track_corners(r["track_offset"]) for v in corner]
        params[CONTROLLERS[c["type"]]] = ctrl
        pubs = self.publishers()
        for node in params:
            mine = [f for f in self.faults if f.kind in ("drop", "corrupt") and pubs[f.topic] == node]
            if mine:
                params[node]["faults"] = encode(mine)
        holds = process_actions(self.faults)
        if holds:
            plant["hold_at"] = [t for t, _, _ in holds]
        return params


def track_corners(offset: list | None = None) -> list[list[float]]:
    """The corners of the experiments' 4 x 3 m track: the one definition is the DFBC's dfbc.yaml,
    so the G&CNet and the baseline fly the same track. ``offset`` (M, 3) shifts corners."""
    from dfbc_indi.controller import DfbcSetup

    corners = DfbcSetup.load().track.corners.tolist()
    for i, d in enumerate(offset or []):
        corners[i] = [a + b for a, b in zip(corners[i], d)]
    return corners


def _fail(source: str, key: str, problem: str) -> ScenarioError:
    return ScenarioError(f"{source}: {key}: {problem}")


def _number(d: dict, key: str, source: str, default: float, positive: bool = False) -> float:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _fail(source, key, f"must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise _fail(source, key, f"must be positive, got {v!r}")
    return float(v)


def resolve(name_or_path: str | Path) -> Path:
    """A scenario name (file in config/scenarios) or a path -> the file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") and p.is_file():
        return p
    candidate = SCENARIO_DIR / f"{name_or_path}.yaml"
    if candidate.is_file():
        return candidate
    known = sorted(f.stem for f in SCENARIO_DIR.glob("*.yaml"))
    raise ScenarioError(f"no scenario {str(name_or_path)!r}: not a YAML file, and not one of {known}")


def load_scenario(name_or_path: str | Path, overrides: dict | None = None) -> Scenario:
    """Load and validate a scenario; ``overrides`` is deep-merged over it first."""
    path = resolve(name_or_path)
    source = str(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{source}: malformed YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: top level must be a mapping")
    raw = _deep_merge(raw, overrides or {})
    base = raw.pop("base", None)
    if base is not None:
        base_path = SCENARIO_DIR.parent / f"{base}.yaml"
        if not base_path.is_file():
            raise _fail(source, "base", f"no base file {base_path}")
        raw = _deep_merge(yaml.safe_load(base_path.read_text()) or {}, raw)
    return scenario_from_mapping(raw, source, default_name=path.stem)


def _check_model(c: dict, limits: str, source: str) -> bool:
    """The model's metadata against the scenario: its rotor limits must be the plant's, a waypoint
    model passes gates and a hover model holds timed targets; -> whether it is adaptive (and the
    moment estimator runs)."""
    from gcnet_controller.models import model_path
    from gcnet_controller.policy import GcnetPolicy, ModelError
    from quad_model import load_params

    try:
        policy = GcnetPolicy.load(model_path(str(c["model"])))
    except (ModelError, FileNotFoundError) as exc:
        raise _fail(source, "controller.model", str(exc)) from None
    plant = load_params().limits(limits)
    m = policy.limits
    if not (math.isclose(m.w_min, plant.w_min) and math.isclose(m.w_max, plant.w_max)):
        raise _fail(source, "controller.model", f"model {c['model']} commands {m.w_min:g}..{m.w_max:g} rpm, the plant "
                                                f"of this scenario (rotor_limits: {limits}) {plant.w_min:g}..{plant.w_max:g} rpm")
    mode = c.get("mode", "timed")
    want = "gates" if policy.task == "waypoint" else "timed"
    if mode != want:
        raise _fail(source, "controller.mode", f"model {c['model']} is a {policy.task} model, which flies mode {want}, "
                                               f"not {mode}")
    return policy.adaptive


def _deep_merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for k, v in top.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _scale_noise(raw: dict, source: str) -> dict:
    """``noise_scale: k`` multiplies every sensor and mocap noise std (NOISE_KEYS) of the scenario
    and is then dropped: the run's record holds the noise actually flown."""
    if "noise_scale" not in raw:
        return raw
    k = _number(raw, "noise_scale", source, 1.0)
    if k < 0:
        raise _fail(source, "noise_scale", f"must be >= 0, got {k:g}")
    out = {key: v for key, v in raw.items() if key != "noise_scale"}
    for section, keys in NOISE_KEYS.items():
        sec = dict(out.get(section) or {})
        for key in keys:
            if key in sec and isinstance(sec[key], (int, float)) and not isinstance(sec[key], bool):
                sec[key] = sec[key] * k
        out[section] = sec
    return out


def scenario_from_mapping(raw: dict, source: str, default_name: str = "scenario") -> Scenario:
    extra = sorted(set(raw) - _TOP_KEYS)
    if extra:
        raise _fail(source, ", ".join(extra), f"unknown key(s); allowed: {sorted(_TOP_KEYS)}")
    raw = _scale_noise(raw, source)
    for key, cls in (("disturbances", DisturbanceConfig), ("sensors", SensorConfig), ("mocap", MocapConfig)):
        try:
            cls.from_mapping(raw.get(key), key)
        except ConfigError as exc:
            raise ScenarioError(f"{source}: {exc}") from None
    limits = raw.get("rotor_limits", "hover")
    if limits not in ("hover", "waypoint"):
        raise _fail(source, "rotor_limits", f"must be 'hover' or 'waypoint', got {limits!r}")
    c = raw.get("controller")
    if not isinstance(c, dict) or c.get("type") not in CONTROLLERS:
        raise _fail(source, "controller.type", f"must be one of {sorted(CONTROLLERS)}")
    adaptive = False
    if c["type"] == "gcnet":
        for key in ("model", "targets"):
            if key not in c:
                raise _fail(source, f"controller.{key}", "is required for a gcnet controller")
        if c["targets"] == "track":
            c = {**c, "targets": track_corners(raw.get("track_offset"))}
        t = c["targets"]
        if not (isinstance(t, list) and t and all(isinstance(w, list) and len(w) == 3 for w in t)):
            raise _fail(source, "controller.targets", "must be a list of [x, y, z] waypoints")
        if c.get("mode", "timed") not in ("timed", "gates"):
            raise _fail(source, "controller.mode", f"must be 'timed' or 'gates', got {c.get('mode')!r}")
        adaptive = _check_model(c, limits, source)
    if c["type"] == "dfbc" and "laps_flown" in c and "duration" not in raw:
        # fly exactly laps_flown laps of the time-scaled plan (+1 s to settle at the end)
        from dfbc_indi.controller import DfbcSetup

        track = DfbcSetup.load().track
        alpha = float((c.get("params") or {}).get("alpha", 1.0))
        raw = {**raw, "duration": float(c["laps_flown"]) * track.total_time / track.laps / alpha + 1.0}
    start = raw.get("start") or {}
    pos = start.get("position")
    if pos is None:  # start hovering at the first waypoint of the flight
        pos = c["targets"][0] if c["type"] == "gcnet" else track_corners(raw.get("track_offset"))[0]
    if not (isinstance(pos, list) and len(pos) == 3 and all(isinstance(v, (int, float)) for v in pos)):
        raise _fail(source, "start.position", f"must be [x, y, z], got {pos!r}")
    mocap = raw.get("mocap") or {}
    control_rate = _number(raw, "control_rate", source, 500.0, positive=True)
    physics_rate = _number(raw, "physics_rate", source, 1000.0, positive=True)
    ratio = physics_rate / control_rate
    if abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
        raise _fail(source, "physics_rate", "must be an integer multiple of control_rate")
    compose = raw.get("compose", "all")
    if compose not in ARRANGEMENTS:
        raise _fail(source, "compose", f"must be one of {list(ARRANGEMENTS)}, got {compose!r}")
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise _fail(source, "seed", f"must be a non-negative integer, got {seed!r}")
    s = Scenario(
        name=str(raw.get("name", default_name)), source=source, raw=raw,
        duration=_number(raw, "duration", source, 10.0, positive=True), seed=seed,
        rotor_limits=limits, control_rate=control_rate, physics_rate=physics_rate,
        lockstep=bool(raw.get("lockstep", True)), start_position=[float(v) for v in pos],
        start_yaw=_number(start, "yaw", source, 0.0), controller=c,
        mocap_inline=bool(mocap.get("inline", True)), adaptive=adaptive, compose=compose)
    try:
        s.faults = parse_faults(raw.get("faults"), s.duration, s.nodes, s.publishers())
        s.on_death = parse_on_death(raw.get("on_death"), s.nodes)
    except FaultError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    return s
