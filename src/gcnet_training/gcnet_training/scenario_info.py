"""What a trained network is about: scenario name -> task, variant, inputs, rotor limits.

A thin view of gcnet_training.scenarios (config/scenarios.yaml, the one place of the
scenarios) with the names a network and its metadata use.
"""
from __future__ import annotations

from dataclasses import dataclass

from quad_model import RotorLimits, load_params
from quad_model.params import DEFAULT_VEHICLE
from quad_model.state import M_EXT_NAMES, M_EXT_UNITS, NX, NX_ADAPTIVE, STATE_NAMES, STATE_UNITS

from .scenarios import load_ocp_scenario


@dataclass(frozen=True)
class ScenarioInfo:
    """name, task ('hover'|'waypoint'), variant ('nominal'|'adaptive'), rotor limits name, and the
    vehicle (its file's name) whose rotor limits those are."""

    name: str
    task: str
    variant: str
    limits_name: str
    vehicle: str = DEFAULT_VEHICLE

    @property
    def adaptive(self) -> bool:
        return self.variant == "adaptive"

    @property
    def n_inputs(self) -> int:
        return NX_ADAPTIVE if self.adaptive else NX

    @property
    def input_names(self) -> tuple[str, ...]:
        return STATE_NAMES + (M_EXT_NAMES if self.adaptive else ())

    @property
    def input_units(self) -> tuple[str, ...]:
        return STATE_UNITS + (M_EXT_UNITS if self.adaptive else ())

    def limits(self) -> RotorLimits:
        return load_params(vehicle=self.vehicle).limits(self.limits_name)


def scenario_info(name: str, vehicle: str | None = None) -> ScenarioInfo:
    """The ScenarioInfo of a scenario of config/scenarios.yaml for ``vehicle`` (default: the default
    vehicle); unknown names raise ValueError."""
    s = load_ocp_scenario(name)
    return ScenarioInfo(name=s.name, task=s.target, variant="adaptive" if s.adaptive else "nominal",
                        limits_name=s.limits_name, vehicle=vehicle or DEFAULT_VEHICLE)


def manifest_vehicle(manifest: dict) -> tuple[str, str]:
    """(vehicle name, content hash; "" unknown) a dataset was computed for: its manifest's model
    record (a manifest from before the vehicle was recorded: the default vehicle, hash unknown)."""
    model = manifest.get("model") or {}
    return str(model.get("name") or DEFAULT_VEHICLE), str(model.get("content_hash") or "")
