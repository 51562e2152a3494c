"""Offline scenarios (SPEC section 2): sampling boxes, targets and rotor limits, from one YAML.

``config/scenarios.yaml`` is the only place these numbers live. ``load_ocp_scenario(name)`` gives a
frozen :class:`OcpScenario`; errors name the file and the key at fault.
"""
from __future__ import annotations

import ast
import math
import operator
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from quad_model import VehicleParams, load_params
from quad_model.params import DEFAULT_VEHICLE
from quad_model.config_files import find_config
from quad_model.params import RotorLimits
from quad_model.state import M_EXT_NAMES, NX, NX_ADAPTIVE, STATE_NAMES

SCENARIOS_FILE_NAME = "scenarios.yaml"
TARGET_KINDS = ("hover", "waypoint")
FULL_REGION = "full"   # the sampling box of SPEC section 2; other regions are named in the YAML


class OcpScenarioError(ValueError):
    """A scenario name, file or box entry is bad (the message names the key)."""


@dataclass(frozen=True)
class OcpScenario:
    """One offline problem: its target, rotor limits and uniform sampling box of initial states.

    ``box_low``/``box_high``: (nx,) bounds in the units of quad_model.state (rpm for rotors,
    N m for M_ext); nx = 16 nominal, 19 adaptive (M_ext appended).
    """

    name: str
    target: str
    limits_name: str
    limits: RotorLimits
    adaptive: bool
    box_low: np.ndarray
    box_high: np.ndarray
    target_psi: float
    max_tilt: float
    region: str = FULL_REGION
    target_min_vx: float = 0.0   # waypoint: lower bound of vx at T [m/s] (SPEC: vx > 0)
    #: the vehicle the problem is posed for (its file's parameters); None: the default vehicle
    vehicle: VehicleParams | None = field(default=None, compare=False, repr=False)

    @property
    def params(self) -> VehicleParams:
        """The vehicle's model parameters (the OCP's dynamics, the dataset's record)."""
        return self.vehicle if self.vehicle is not None else load_params()

    def target_dict(self) -> dict[str, float | str]:
        """The target as recorded in dataset manifests (JSON-ready)."""
        d: dict[str, float | str] = {"kind": self.target, "psi": self.target_psi}
        if self.target == "waypoint":
            d["min_vx"] = self.target_min_vx
        return d

    @property
    def nx(self) -> int:
        return NX_ADAPTIVE if self.adaptive else NX

    @property
    def state_names(self) -> tuple[str, ...]:
        return STATE_NAMES + (M_EXT_NAMES if self.adaptive else ())

    def box_dict(self) -> dict[str, list[float]]:
        """The box as {state name: [low, high]} (JSON-ready, for the manifest)."""
        return {n: [float(lo), float(hi)] for n, lo, hi in zip(self.state_names, self.box_low, self.box_high)}

    def sample_uniform(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """(count, nx) initial states drawn uniformly from the box."""
        return self.box_low + (self.box_high - self.box_low) * rng.random((count, self.nx))


_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
        ast.USub: operator.neg, ast.UAdd: operator.pos}


def parse_number(raw: Any, key: str, source: str = "<scenarios>") -> float:
    """A YAML number or an arithmetic expression of numbers and ``pi`` ("2*pi/9") -> float."""
    if isinstance(raw, bool):
        raise OcpScenarioError(f"{source}: key {key!r} must be a number, got {raw!r}")
    if isinstance(raw, (int, float)):
        value = float(raw)
    elif isinstance(raw, str):
        try:
            value = float(_eval(ast.parse(raw.strip(), mode="eval").body))
        except (SyntaxError, ValueError, ZeroDivisionError) as exc:
            raise OcpScenarioError(f"{source}: key {key!r}: cannot read {raw!r} as a number ({exc})") from None
    else:
        raise OcpScenarioError(f"{source}: key {key!r} must be a number, got {raw!r}")
    if not math.isfinite(value):
        raise OcpScenarioError(f"{source}: key {key!r} must be finite, got {raw!r}")
    return value


def _eval(node: ast.AST) -> float:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return node.value
    if isinstance(node, ast.Name) and node.id == "pi":
        return math.pi
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval(node.left), _eval(node.right))
    if isinstance(node, ast.UnaryOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval(node.operand))
    raise ValueError("only numbers, pi and + - * / are allowed")


def default_scenarios_path() -> Path:
    """Where scenarios.yaml is: the source tree, else an installed share/gcnet_training/config."""
    return find_config("gcnet_training", SCENARIOS_FILE_NAME, __file__, OcpScenarioError)


def read_scenarios_file(path: str | os.PathLike | None = None) -> tuple[dict, str]:
    """Parsed YAML mapping and its source name."""
    file = Path(path) if path is not None else default_scenarios_path()
    try:
        data = yaml.safe_load(file.read_text())
    except OSError as exc:
        raise OcpScenarioError(f"cannot read scenario file {file}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise OcpScenarioError(f"{file}: malformed YAML: {exc}") from None
    if not isinstance(data, dict):
        raise OcpScenarioError(f"{file}: top level must be a mapping")
    return data, str(file)


def scenario_names(path: str | os.PathLike | None = None) -> list[str]:
    data, source = read_scenarios_file(path)
    scen = data.get("scenarios")
    if not isinstance(scen, dict) or not scen:
        raise OcpScenarioError(f"{source}: key 'scenarios' must map scenario names to definitions")
    return sorted(scen)


def _region_box(box: dict, regions, region: str, where: str, source: str,
                names: tuple[str, ...]) -> tuple[dict, str]:
    """The box of ``region``: the full box with the region's entries replacing its own.

    Returns (box, YAML key of the region) so that errors name the entry at fault.
    """
    if regions is not None and not isinstance(regions, dict):
        raise OcpScenarioError(f"{source}: key '{where}.regions' must map region names to partial boxes")
    regions = regions or {}
    if FULL_REGION in regions:
        raise OcpScenarioError(f"{source}: key '{where}.regions.{FULL_REGION}' is reserved for the box itself")
    if region == FULL_REGION:
        return box, f"{where}.box"
    if region not in regions:
        raise OcpScenarioError(f"unknown region {region!r} of scenario {where.split('.', 1)[1]!r}; known: "
                            f"{sorted([FULL_REGION, *regions])}")
    key = f"{where}.regions.{region}"
    part = regions[region]
    if not isinstance(part, dict) or not part:
        raise OcpScenarioError(f"{source}: key {key!r} must map state names to [low, high]")
    extra = sorted(set(part) - set(names))
    if extra:
        raise OcpScenarioError(f"{source}: key {key!r} has unknown state(s) {', '.join(map(repr, extra))}")
    return {**box, **part}, key


def _rotor_scale(data: Mapping, params: VehicleParams, source: str) -> float:
    """What the file's rotor speeds (its ``rotor_reference`` vehicle's) are multiplied by for the
    vehicle ``params``: its hover rpm over the reference's (exactly 1 for the reference itself)."""
    from quad_model import hover_rpm

    ref = data.get("rotor_reference", DEFAULT_VEHICLE)
    if not isinstance(ref, str):
        raise OcpScenarioError(f"{source}: key 'rotor_reference' must be a vehicle name, got {ref!r}")
    if params.name == ref:
        return 1.0
    return hover_rpm(params) / hover_rpm(load_params(vehicle=ref))


def ocp_scenario_from_mapping(name: str, data: Mapping, params: VehicleParams, source: str = "<scenarios>",
                              region: str = FULL_REGION) -> OcpScenario:
    """Validate one scenario of a parsed scenarios file (``data`` is the whole file's mapping).

    ``region``: 'full' (the box) or a name under the scenario's ``regions`` (a smaller box,
    e.g. near the target, whose entries replace those of the box).
    """
    scenarios = data.get("scenarios")
    if not isinstance(scenarios, dict) or not scenarios:
        raise OcpScenarioError(f"{source}: key 'scenarios' must map scenario names to definitions")
    if name not in scenarios:
        raise OcpScenarioError(f"unknown scenario {name!r}; known: {sorted(scenarios)}")
    entry = scenarios[name]
    where = f"scenarios.{name}"
    if not isinstance(entry, dict):
        raise OcpScenarioError(f"{source}: key {where!r} must be a mapping")
    required = {"target", "rotor_limits", "adaptive", "box"}
    missing = sorted(required - set(entry))
    extra = sorted(set(entry) - required - {"regions"})
    if missing:
        raise OcpScenarioError(f"{source}: key {where!r} is missing {', '.join(map(repr, missing))}")
    if extra:
        raise OcpScenarioError(f"{source}: key {where!r} has unknown key(s) {', '.join(map(repr, extra))}")
    target = entry["target"]
    if target not in TARGET_KINDS:
        raise OcpScenarioError(f"{source}: key '{where}.target' must be one of {TARGET_KINDS}, got {target!r}")
    if not isinstance(entry["adaptive"], bool):
        raise OcpScenarioError(f"{source}: key '{where}.adaptive' must be true or false, got {entry['adaptive']!r}")
    try:
        limits = params.limits(str(entry["rotor_limits"]))
    except ValueError as exc:
        raise OcpScenarioError(f"{source}: key '{where}.rotor_limits': {exc}") from None
    adaptive = entry["adaptive"]
    names = STATE_NAMES + (M_EXT_NAMES if adaptive else ())
    box = entry["box"]
    if not isinstance(box, dict):
        raise OcpScenarioError(f"{source}: key '{where}.box' must map state names to [low, high]")
    box, box_key = _region_box(box, entry.get("regions"), region, where, source, names)
    missing = [n for n in names if n not in box]
    extra = sorted(set(box) - set(names))
    if missing:
        raise OcpScenarioError(f"{source}: key '{where}.box' is missing {', '.join(map(repr, missing))}")
    if extra:
        raise OcpScenarioError(f"{source}: key '{where}.box' has unknown state(s) {', '.join(map(repr, extra))}")
    low, high = np.zeros(len(names)), np.zeros(len(names))
    rotor_scale = _rotor_scale(data, params, source)
    for i, n in enumerate(names):
        key, pair = f"{box_key}.{n}", box[n]
        scale = rotor_scale if n.startswith("w") else 1.0
        if pair == "limits" and n.startswith("w"):
            pair, scale = [limits.w_min, limits.w_max], 1.0
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise OcpScenarioError(f"{source}: key {key!r} must be [low, high], got {pair!r}")
        low[i], high[i] = (parse_number(v, key, source) * scale for v in pair)
        if not low[i] <= high[i]:
            raise OcpScenarioError(f"{source}: key {key!r} needs low <= high, got {pair!r}")
    max_tilt = parse_number(data.get("max_tilt", "80*pi/180"), "max_tilt", source)
    if not 0.0 < max_tilt < math.pi / 2:
        raise OcpScenarioError(f"{source}: key 'max_tilt' must lie in (0, pi/2), got {max_tilt}")
    for i in (6, 7):
        if max(abs(low[i]), abs(high[i])) >= max_tilt:
            raise OcpScenarioError(f"{source}: key '{box_key}.{names[i]}' reaches the tilt limit {max_tilt:.4f} rad")
    for i in range(12, 16):
        if low[i] < limits.w_min or high[i] > limits.w_max:
            raise OcpScenarioError(f"{source}: key '{box_key}.{names[i]}' leaves the rotor limits "
                                f"{limits.w_min}..{limits.w_max} rpm")
    targets = data.get("targets", {}) or {}
    tgt = targets.get(target, {}) or {}
    if not isinstance(tgt, dict):
        raise OcpScenarioError(f"{source}: key 'targets.{target}' must be a mapping")
    target_psi = parse_number(tgt.get("psi", 0.0), f"targets.{target}.psi", source)
    if target == "hover" and target_psi != 0.0:
        raise OcpScenarioError(f"{source}: key 'targets.hover.psi' must be 0 (the hover target is at zero yaw)")
    min_vx = parse_number(tgt.get("min_vx", 0.0), f"targets.{target}.min_vx", source)
    if target == "hover" and "min_vx" in tgt:
        raise OcpScenarioError(f"{source}: key 'targets.hover.min_vx' does not apply (the hover target is at rest)")
    if not 0.0 <= min_vx <= 10.0:
        raise OcpScenarioError(f"{source}: key 'targets.{target}.min_vx' must be in [0, 10] m/s, got {min_vx}")
    low.flags.writeable = False
    high.flags.writeable = False
    return OcpScenario(name=name, target=target, limits_name=str(entry["rotor_limits"]), limits=limits,
                    adaptive=adaptive, box_low=low, box_high=high, target_psi=target_psi, max_tilt=max_tilt,
                    region=region, target_min_vx=min_vx, vehicle=params)


def load_ocp_scenario(name: str, params: VehicleParams | None = None,
                      path: str | os.PathLike | None = None, region: str = FULL_REGION,
                      vehicle: str | None = None) -> OcpScenario:
    """The named scenario ('hover_nominal', 'hover_adaptive', 'waypoint_adaptive') from the YAML,
    with the sampling box of ``region`` ('full' or one of the scenario's ``regions``), posed for
    ``params`` or the shipped vehicle file named ``vehicle`` (default: the default vehicle): its
    rotor limits and its dynamics."""
    if vehicle is not None:
        if params is not None:
            raise OcpScenarioError("give the vehicle's params or its name, not both")
        params = load_params(vehicle=vehicle)
    if not isinstance(name, str):
        raise OcpScenarioError(f"scenario name must be a string, got {name!r}")
    if not isinstance(region, str):
        raise OcpScenarioError(f"region name must be a string, got {region!r}")
    if path is None and params is None:
        return _load_default(name, region)
    data, source = read_scenarios_file(path)
    return ocp_scenario_from_mapping(name, data, params if params is not None else load_params(), source, region)


@lru_cache(maxsize=16)
def _load_default(name: str, region: str) -> OcpScenario:
    data, source = read_scenarios_file(None)
    return ocp_scenario_from_mapping(name, data, load_params(), source, region)
