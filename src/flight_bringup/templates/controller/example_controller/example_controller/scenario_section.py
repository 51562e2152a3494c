"""The scenario's ``controller: {type: example, ...}`` section: the keys a scenario gives this
controller, checked (as every scenario key: unknown keys refused, nothing coerced) before anything
starts, and what they make of the node's parameters. Pure (no rclpy)."""
from __future__ import annotations

from typing import Any

from pydantic import Field

from quad_model.controller_plugin import ControllerSection, Flight
from quad_model.schema import Vec3, tag


class ExampleControl(ControllerSection):
    """The template's hover controller (cascaded PD)."""

    NODE = "example_controller"   # its node: the flight_ros.nodes entry point in setup.py

    type: tag("example") = Field(description="example")
    target: Vec3 = Field(description="m, NED: the point to hold")
    params: dict[str, Any] = Field({}, description="more parameters of example_controller (yaw)")

    def start_position(self, flight: Flight) -> list[float]:
        return list(self.target)   # start hovering at the target, unless the scenario's start says otherwise

    def node_parameters(self, flight: Flight) -> dict[str, Any]:
        return {"target": list(self.target), "rotor_limits": flight.rotor_limits}
