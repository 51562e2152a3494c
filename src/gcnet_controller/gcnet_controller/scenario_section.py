"""The scenario's ``controller: {type: gcnet, ...}`` section (quad_model.controller_plugin): the
network, its targets and how it switches them; checked against the model's metadata before any
process starts. Pure (no rclpy)."""
from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field

from quad_model.controller_plugin import ControllerError, ControllerSection, Flight
from quad_model.schema import Vec3, tag
from quad_model.schema import MAX_DURATION


class GcnetControl(ControllerSection):
    """The G&CNet controller."""

    NODE = "gcnet_controller"

    type: tag("gcnet") = Field(description="gcnet")
    model: str = Field(min_length=1, description="a shipped model name or an .onnx path")
    mode: Literal["timed", "gates"] | None = Field(None, description="timed: next target every switch_period; gates: "
                                                                       "on reaching a gate (absent: the node's default)")
    targets: Annotated[list[Vec3], Field(min_length=1, max_length=10000)] | Literal["track"] = Field(
        description="m, NED waypoints [[x, y, z], ...], or 'track' for the track's corners")
    switch_period: float | None = Field(None, gt=0.0, le=MAX_DURATION, description="s between targets (timed)")
    params: dict[str, Any] = Field({}, description="more parameters of gcnet_controller (docs/nodes.md)")

    def resolved(self, flight: Flight, node_defaults: dict[str, Any]) -> "GcnetControl":
        """'track' made the track's corners, an absent mode the node's default; the model checked
        against the scenario (``check_model``)."""
        targets = [list(c) for c in flight.corners] if self.targets == "track" else self.targets
        out = self.model_copy(update={"targets": targets, "mode": self.mode or node_defaults["mode"]})
        check_model(out.model, out.mode, flight)
        return out

    def start_position(self, flight: Flight) -> list[float]:
        return [float(v) for v in self.targets[0]]

    def node_parameters(self, flight: Flight) -> dict[str, Any]:
        out = {"model": self.model, "rotor_limits": flight.rotor_limits,
               "targets": [v for t in self.targets for v in t]}
        out.update({k: getattr(self, k) for k in ("mode", "switch_period") if getattr(self, k) is not None})
        return out


def check_model(model: str, mode: str, flight: Flight) -> None:
    """The model's metadata against the scenario: made for the scenario's vehicle
    (policy.check_vehicle), commanding the plant's rotor limits, a waypoint model passing gates and
    a hover model holding timed targets; ControllerError (key ``model`` or ``mode``) where not."""
    from quad_model import load_params

    from .models import model_path
    from .policy import GcnetPolicy, ModelError

    params = load_params(vehicle=flight.vehicle)
    try:
        policy = GcnetPolicy.load(model_path(model), expect_vehicle=params)
    except (ModelError, FileNotFoundError, OSError) as exc:
        raise ControllerError("model", " ".join(str(exc).split())) from None
    plant = params.limits(flight.rotor_limits)
    m = policy.limits
    if not (math.isclose(m.w_min, plant.w_min) and math.isclose(m.w_max, plant.w_max)):
        raise ControllerError("model", f"model {model} commands {m.w_min:g}..{m.w_max:g} rpm, the plant of this "
                                       f"scenario (rotor_limits: {flight.rotor_limits}) {plant.w_min:g}..{plant.w_max:g} rpm")
    want = "gates" if policy.task == "waypoint" else "timed"
    if mode != want:
        raise ControllerError("mode", f"model {model} is a {policy.task} model, which flies mode {want}, not {mode}")
