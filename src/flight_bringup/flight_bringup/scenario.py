"""Scenario files: the one definition of a flight (plant, sensors, disturbances, controller).

A scenario is a YAML file in ``config/scenarios/`` (or any path). It is validated as a whole when
loaded, by one typed schema (:class:`ScenarioModel`: the plant's sections of quad_sim.sections plus
the estimator, controller, recording and process keys below), before any process starts: unknown
keys are refused with the closest valid name, nothing is coerced, every number is finite and in
its range, node parameters are checked against the nodes' own tables, and every error is one line
naming the file, the key path and the value. ``node_parameters()`` turns it into the ROS
parameters of each node of the graph (written to a --params-file by the launcher).

    base: defaults                # optional: merged under this file (config/defaults.yaml)
    name: hover_square            # defaults to the file name
    description: text
    vehicle: bebop                # the vehicle flown: a shipped vehicle file (quad_model config/vehicles)
    duration: 20.0                # sim seconds
    seed: 1
    rotor_limits: hover           # a set of the vehicle's file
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
                                  # (quad_model's config/track.yaml); track_offset: [[dx, dy, dz], ...] shifts them
      switch_period: 4.0
      params: {...}               # extra parameters of the controller node
    record: {storage: mcap, segment_seconds: 1.0}   # 0: one indexed file for the whole flight
    compose: all                  # process arrangement: all | chain | separate (flight_bringup.launcher)
    faults:                       # faults flown on purpose (quad_model.faults): kill, freeze, starve a
      - {kind: kill, node: ekf, at: 1.0, signal: SIGKILL}   # node; drop, corrupt a topic; a rogue commander
    on_death: {ekf: respawn}      # node -> end (default) | continue | respawn
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import Field, field_validator

from quad_model.faults import Fault, FaultError, encode, isolated_nodes, parse_faults, parse_on_death, process_actions
from quad_model import vehicle_names
from quad_model.track import track_corners
from quad_model.controller_plugin import ControllerError, ControllerSection, Flight, controller_sections
from quad_model.params import DEFAULT_VEHICLE
from quad_model.schema import MAX_DURATION, SchemaError, Section, Vec3, closest, validate
from quad_sim.sections import PlantSettings

from .wiring import SUPPLIERS, Wiring, WiringError, graph_wiring

from flight_analysis.bag_defaults import DEFAULT_REFUSED_KEPT, DEFAULT_SEGMENT_SECONDS, DEFAULT_STORAGE

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "config" / "scenarios"
#: what ``noise_scale`` multiplies: the noise standard deviations (not the biases) of each section
NOISE_KEYS = {"sensors": ("accel_noise", "gyro_noise", "rotor_noise"), "mocap": ("position_noise", "attitude_noise_deg")}
ARRANGEMENTS = ("all", "chain", "separate")
#: node parameters the launcher sets itself: a scenario may not
LAUNCHER_PARAMETERS = {"faults", "start_after", "expect_subscribers", "rotor_limits", "model",
                       "targets", "mode", "switch_period", "corners", "vehicle"}


class ScenarioError(SchemaError):
    """A scenario file is malformed; the message is one line naming the file and the key."""


class Estimator(Section):
    """Parameters of the estimator nodes over their defaults (state_estimator's estimators.yaml)."""

    ekf: dict[str, Any] = Field({}, description="EKF parameters (see docs/nodes.md, ekf)")
    moment: dict[str, Any] = Field({}, description="moment estimator parameters (docs/nodes.md, moment_estimator)")


class Record(Section):
    """How the bag is written (defaults: the bag writer's own)."""

    storage: Literal["mcap", "sqlite3"] = Field(DEFAULT_STORAGE, description="rosbag2 storage plugin")
    segment_seconds: float = Field(DEFAULT_SEGMENT_SECONDS, ge=0.0, le=MAX_DURATION,
                                   description="s of wall time per closed segment file; 0: one indexed file")
    refused_kept: int = Field(DEFAULT_REFUSED_KEPT, ge=0, le=1_000_000,
                              description="refused stream messages of one topic kept on flight/refused (all are counted)")


class ScenarioModel(PlantSettings):
    """A whole scenario file (after ``base`` and ``noise_scale`` are applied)."""

    name: str | None = Field(None, min_length=1, description="run name prefix (default: the file name)")
    description: str = Field("", description="one line for flight-run --list")
    vehicle: str = Field(DEFAULT_VEHICLE, description="the vehicle flown: a shipped vehicle file (quad_model "
                         "config/vehicles/<name>.yaml); the plant, estimators and controller load its parameters, "
                         "and a model made for another vehicle is refused")
    estimator: Estimator = Field(Estimator(), description="estimator parameters")
    controller: dict[str, Any] = Field(description="the controller that flies (its section is checked by its "
                                       "plug-in: quad_model.controller_plugin)")
    record: Record = Field(Record(), description="the bag")
    track_offset: Annotated[list[Vec3], Field(max_length=16)] = Field(
        [], description="m, shifts of the track's corners [[dx, dy, dz], ...]")
    compose: Literal[ARRANGEMENTS] = Field("all", description="process arrangement")
    faults: list[dict[str, Any]] = Field([], description="faults flown on purpose (docs/scenarios.md, Faults)")
    on_death: dict[str, str] = Field({}, description="node -> end | continue | respawn")

    @field_validator("vehicle")
    @classmethod
    def _shipped_vehicle(cls, v: str) -> str:
        known = vehicle_names()
        if v not in known:
            raise ValueError(f"not a shipped vehicle; {closest(v, known)} (shipped: {', '.join(known)})")
        return v


class _NoiseScale(Section):
    noise_scale: float = Field(1.0, ge=0.0, le=100.0, description="multiplies every noise std")


@dataclass
class Scenario:
    """A validated scenario; ``raw`` keeps the mapping it came from (for the run's record),
    ``model`` the typed sections."""

    name: str
    source: str
    raw: dict
    model: ScenarioModel
    controller: dict
    section: ControllerSection | None = None
    flight: Flight | None = None
    wiring: Wiring | None = None
    adaptive: bool = False
    faults: list[Fault] = field(default_factory=list)
    on_death: dict[str, str] = field(default_factory=dict)

    duration = property(lambda self: self.model.duration)
    seed = property(lambda self: self.model.seed)
    rotor_limits = property(lambda self: self.model.rotor_limits)
    control_rate = property(lambda self: self.model.control_rate)
    physics_rate = property(lambda self: self.model.physics_rate)
    lockstep = property(lambda self: self.model.lockstep)
    start_yaw = property(lambda self: self.model.start.yaw)
    mocap_inline = property(lambda self: self.model.mocap.inline)
    compose = property(lambda self: self.model.compose)
    record = property(lambda self: self.model.record)

    @property
    def start_position(self) -> list[float]:
        """m, NED: the scenario's start, else the flight's first waypoint (hovering there)."""
        if self.model.start.position is not None:
            return list(self.model.start.position)
        return self.section.start_position(self.flight)

    @property
    def nodes(self) -> list[str]:
        """The nodes of the graph in start order (the recorder comes on top): read from the
        nodes' declarations (``wiring``)."""
        return list(self.wiring.nodes)

    @property
    def controller_node(self) -> str:
        return self.section.NODE

    def publishers(self) -> dict[str, str]:
        """Stream topic -> the node of this graph that publishes it (``Wiring.streams``)."""
        return self.wiring.streams()

    @property
    def isolated(self) -> list[str]:
        """Nodes that run in a process of their own whatever the arrangement (faults, on_death)."""
        return isolated_nodes(self.faults, self.on_death)

    def node_parameters(self) -> dict[str, dict[str, Any]]:
        """ROS parameters per node name (nested mappings become dotted names in a params file)."""
        params = self._parameters([*self.nodes, "recorder"])
        pubs = self.publishers()
        for node in params:
            mine = [f for f in self.faults if f.kind in ("drop", "corrupt") and pubs[f.topic] == node]
            if mine:
                params[node]["faults"] = encode(mine)
        holds = process_actions(self.faults)
        if holds:
            params["plant"]["hold_at"] = [t for t, _, _ in holds]
        return params

    def _parameters(self, nodes: list[str]) -> dict[str, dict[str, Any]]:
        """The scenario's parameters of each of ``nodes`` (those the scenario has any for), faults apart."""
        m = self.model
        # no node reads the ROS clock: each takes its time from the stamps of its inputs (the
        # recorder from the /clock messages it records), so no node subscribes /clock for it
        d = m.disturbances
        dist = {"constant_moment": list(d.constant_moment), "side_weight_moment": list(d.side_weight.moment),
                "side_weight_mass": d.side_weight.mass, "forward_pitch_gain": d.forward_pitch.gain,
                "forward_pitch_cutoff_hz": d.forward_pitch.cutoff_hz, "battery_sag": d.battery_sag,
                "cmd_delay_ticks": d.cmd_delay_ticks}
        if d.model_scale:
            dist["model_scale_keys"] = list(d.model_scale)
            dist["model_scale_values"] = list(d.model_scale.values())
        mocap = m.mocap.model_dump(exclude={"inline", "dropouts"})
        mocap["dropouts"] = [v for w in m.mocap.dropouts for v in w] or [0.0]
        plant = {
            "duration": m.duration, "seed": m.seed, "rotor_limits": m.rotor_limits,
            "control_rate": m.control_rate, "physics_rate": m.physics_rate, "lockstep": m.lockstep,
            "initial_position": self.start_position, "initial_yaw": m.start.yaw,
            "mocap_inline": m.mocap.inline, "cmd_timeout": m.cmd_timeout, "crash": m.crash.model_dump(),
            "disturbances": dist, "sensors": m.sensors.model_dump(), "mocap": mocap,
            "schema_checked": True,   # checked here: the plant's process need not load the schema
        }
        # every node that loads the model parameters flies the scenario's vehicle
        plant["vehicle"] = m.vehicle
        params = {"plant": plant, "mock_optitrack": {"seed": m.seed, "mocap": mocap, "schema_checked": True},
                  "ekf": {**m.estimator.ekf, "vehicle": m.vehicle},
                  "moment_estimator": {**m.estimator.moment, "vehicle": m.vehicle}, "recorder": {},
                  self.controller_node: {**self.section.params, **self.section.node_parameters(self.flight),
                                         "vehicle": m.vehicle}}
        return {n: params[n] for n in nodes if n in params}


def _fail(source: str, key: str, problem: str) -> ScenarioError:
    return ScenarioError(f"{source}: {key}: {problem}")


def resolve(name_or_path: str | Path) -> Path:
    """A scenario name (file in config/scenarios) or a path -> the file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml"):
        if p.is_file():
            return p
        if p.parent != Path("."):
            raise ScenarioError(f"{p}: no such scenario file")
    candidate = SCENARIO_DIR / f"{name_or_path}.yaml"
    if candidate.is_file():
        return candidate
    known = sorted(f.stem for f in SCENARIO_DIR.glob("*.yaml"))
    raise ScenarioError(f"no scenario {str(name_or_path)!r}: not a YAML file, and not a scenario of {SCENARIO_DIR}; "
                        f"{closest(str(name_or_path), known)}")


def _read_yaml(path: Path, source: str) -> Any:
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{source}: malformed YAML: {' '.join(str(exc).split())}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{source}: cannot read: {exc}") from None


def load_scenario(name_or_path: str | Path, overrides: dict | None = None) -> Scenario:
    """Load and validate a scenario; ``overrides`` is deep-merged over it first."""
    path = resolve(name_or_path)
    source = str(path)
    raw = _read_yaml(path, source)
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: (top level): must be a mapping of scenario keys, got {type(raw).__name__}")
    raw = _deep_merge(raw, overrides or {})
    base = raw.pop("base", None)
    if base is not None:
        base_path = SCENARIO_DIR.parent / f"{base}.yaml"
        if not isinstance(base, str) or not base_path.is_file():
            raise _fail(source, "base", f"no base file {base_path}, got {base!r}")
        raw = _deep_merge(_read_yaml(base_path, str(base_path)) or {}, raw)
    return scenario_from_mapping(raw, source, default_name=path.stem)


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
    k = validate(_NoiseScale, {"noise_scale": raw["noise_scale"]}, source, error=ScenarioError).noise_scale
    out = {key: v for key, v in raw.items() if key != "noise_scale"}
    for section, keys in NOISE_KEYS.items():
        sec = out.get(section)
        if not isinstance(sec, dict):
            continue   # (the schema refuses it below)
        sec = dict(sec)
        for key in keys:
            if isinstance(sec.get(key), (int, float)) and not isinstance(sec[key], bool):
                sec[key] = sec[key] * k
        out[section] = sec
    return out


@functools.lru_cache(maxsize=None)
def _node_table(node: str) -> dict:
    """The parameter table of a node of the graph, from the node class itself (its one source)."""
    from flight_ros.container import registered_nodes

    cls = registered_nodes()[node].load()
    return {**cls.parameter_table(), **cls.BASE_PARAMETERS}


def _typed_like(value: Any, default: Any) -> str | None:
    """Why ``value`` cannot be a parameter whose default is ``default`` (None: it can)."""
    def number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    if isinstance(default, bool):
        return None if isinstance(value, bool) else "must be true or false"
    if isinstance(default, int):
        return None if isinstance(value, int) and not isinstance(value, bool) else "must be an integer"
    if isinstance(default, float):
        return None if number(value) else "must be a finite number"
    if isinstance(default, str):
        return None if isinstance(value, str) else "must be a string"
    if isinstance(default, list):
        if not isinstance(value, list) or not value:
            return "must be a non-empty list"
        kind = default[0] if default else 0.0
        bad = [v for v in value if _typed_like(v, kind) is not None]
        return f"every entry {_typed_like(bad[0], kind)}" if bad else None
    return None


def check_node_parameters(values: dict[str, Any], node: str, key: str, source: str) -> None:
    """Scenario-given parameters of ``node`` against its table: names, types, finite numbers."""
    table = {k: p for k, p in _node_table(node).items() if k not in LAUNCHER_PARAMETERS}
    for name, value in values.items():
        where = f"{key}.{name}"
        if name not in table:
            raise _fail(source, where, f"not a parameter of {node}; {closest(str(name), sorted(table))}")
        why = _typed_like(value, table[name].default)
        if why:
            raise _fail(source, where, f"{why}, got {value!r}")


def _check_estimators(est: Estimator, adaptive: bool, source: str, vehicle: str = DEFAULT_VEHICLE) -> None:
    """The estimator sections as their nodes will take them (names, types, then the cores' ranges)."""
    from quad_model import load_params
    from state_estimator.config import ConfigError
    from state_estimator.ekf import EkfConfig
    from state_estimator.moment_estimator import MomentEstimatorConfig

    check_node_parameters(est.ekf, "ekf", "estimator.ekf", source)
    check_node_parameters(est.moment, "moment_estimator", "estimator.moment", source)
    try:
        EkfConfig.load(load_params(vehicle=vehicle).gravity, **est.ekf)
    except ConfigError as exc:
        raise _fail(source, "estimator.ekf", str(exc)) from None
    if adaptive or est.moment:
        try:
            MomentEstimatorConfig.load(**est.moment)
        except ConfigError as exc:
            raise _fail(source, "estimator.moment", str(exc)) from None


def scenario_from_mapping(raw: dict, source: str, default_name: str = "scenario") -> Scenario:
    """A scenario mapping (``base`` already merged) -> the validated Scenario; raises ScenarioError.
    The controller section is checked by its plug-in (quad_model.controller_plugin), the graph read
    from the nodes' declarations (``wiring``)."""
    raw = _scale_noise(raw, source)
    c = raw.get("controller")
    if c is None:
        raise _fail(source, "controller", "required key missing")
    try:
        sections = controller_sections()
    except ControllerError as exc:
        raise _fail(source, "controller.type", str(exc)) from None
    if not isinstance(c, dict) or c.get("type") not in sections:
        got = c.get("type") if isinstance(c, dict) else c
        raise _fail(source, "controller.type", f"must be one of {sorted(sections)}, got {got!r}")
    section = validate(sections[c["type"]], c, source, "controller", ScenarioError)
    if "duration" not in raw:
        duration = section.default_duration()
        if duration is not None:
            raw = {**raw, "duration": duration}
    model = validate(ScenarioModel, raw, source, error=ScenarioError)
    node = section.NODE
    check_node_parameters(section.params, node, "controller.params", source)
    flight = Flight(vehicle=model.vehicle, rotor_limits=model.rotor_limits,
                    corners=tuple(tuple(c) for c in track_corners(model.track_offset)),
                    track_shifted=bool(model.track_offset), duration=model.duration)
    try:
        section = section.resolved(flight, {k: p.default for k, p in _node_table(node).items()})
    except ControllerError as exc:
        raise _fail(source, f"controller.{exc.key}", " ".join(str(exc).split())) from None
    s = Scenario(name=model.name or default_name, source=source, raw=raw, model=model,
                 controller=section.model_dump(), section=section, flight=flight)
    try:
        s.wiring = graph_wiring(node, s._parameters([*SUPPLIERS, node]))
    except WiringError as exc:
        raise _fail(source, "controller", str(exc)) from None
    s.adaptive = "moment_estimator" in s.wiring.nodes
    _check_estimators(model.estimator, s.adaptive, source, model.vehicle)
    try:
        s.faults = parse_faults(raw.get("faults"), s.duration, s.nodes, s.publishers())
        s.on_death = parse_on_death(raw.get("on_death"), s.nodes)
    except FaultError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    return s
