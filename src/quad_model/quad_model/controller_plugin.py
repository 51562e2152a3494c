"""The contract of a controller plug-in: what a package gives the flight stack so that a scenario
can fly its controller, found by name, with no file of the stack changed (docs/adding_a_controller.md).

A controller is two entry points of its package:

- ``flight_ros.nodes``: ``<node name> = <module>:<NodeClass>``, the node (a
  ``flight_ros.controller.LockstepController``) that declares its parameters and its streams
  (``PUBLISHES`` / ``SUBSCRIBES``, or ``streams(params)`` where they depend on the parameters);
- ``flight_stack.controllers``: ``<type> = <module>:<Section>``, the scenario's ``controller:``
  section of that ``type`` (a :class:`ControllerSection`): its keys, checked as every scenario key
  is, and what they make of the node's parameters.

The bring-up reads the graph from the declarations: the controller's subscriptions pull in the
nodes that publish them (the EKF for ``state/odom``, the moment estimator for ``moment_ext``), the
recorder records every topic the graph's nodes publish, and each topic's signed messages count only
from the nodes that declare it.

Pure: no rclpy (the sections are read before anything starts).
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, ClassVar

from pydantic import Field

from .schema import Section

#: the entry point group of the scenario sections of controllers (type -> Section class)
ENTRY_POINT_GROUP = "flight_stack.controllers"


class ControllerError(ValueError):
    """A controller section is inconsistent with the rest of the scenario: ``key`` (under
    ``controller.``) and the problem, which the scenario's loader reports in one line."""

    def __init__(self, key: str, problem: str):
        super().__init__(problem)
        self.key = key


@dataclass(frozen=True)
class Flight:
    """What a controller section may read of the rest of its scenario.

    vehicle: the vehicle file's name (quad_model config/vehicles); rotor_limits: the plant's rotor
    limits' name (hover / waypoint); corners (M, 3) [m, NED]: the track's corners, shifted by the
    scenario's ``track_offset``; track_shifted: whether the scenario shifted them; duration [s]: the
    flight's."""

    vehicle: str
    rotor_limits: str
    corners: tuple[tuple[float, float, float], ...]
    track_shifted: bool = False
    duration: float = 0.0


class ControllerSection(Section):
    """Base of a scenario's ``controller:`` section. A subclass names its node (``NODE``, the
    ``flight_ros.nodes`` entry point that flies it), adds its own keys as fields (with
    descriptions: docs/scenario_keys.md is made from them) and says what they make of the node's
    parameters. ``params`` are further parameters of the node, checked against its table."""

    #: the node that flies this controller (its ``flight_ros.nodes`` entry point name)
    NODE: ClassVar[str] = ""

    type: str = Field(description="the controller: a flight_stack.controllers entry point")
    params: dict[str, Any] = Field({}, description="more parameters of the controller's node (docs/nodes.md)")

    def resolved(self, flight: Flight, node_defaults: dict[str, Any]) -> "ControllerSection":
        """This section with what the scenario left open filled in (``node_defaults``: the node's
        parameter defaults); raises ControllerError where it cannot fly this scenario."""
        return self

    def default_duration(self) -> float | None:
        """s, the flight's duration when the scenario gives none (None: the plant's default)."""
        return None

    def start_position(self, flight: Flight) -> list[float]:
        """m, NED: where the vehicle starts hovering when the scenario's ``start`` gives no position."""
        return [float(v) for v in flight.corners[0]]

    def node_parameters(self, flight: Flight) -> dict[str, Any]:
        """The node's ROS parameters this section sets (``params`` and ``vehicle`` are added)."""
        return {}


def controller_sections() -> dict[str, type[ControllerSection]]:
    """type -> section class of every installed controller (entry point group ENTRY_POINT_GROUP);
    a plug-in whose entry point does not load or is not a ControllerSection raises ControllerError."""
    out: dict[str, type[ControllerSection]] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            cls = ep.load()
        except Exception as exc:   # a broken plug-in: say which, in one line
            raise ControllerError("type", f"controller plug-in {ep.name!r} ({ep.value}) does not load: "
                                          f"{type(exc).__name__}: {exc}") from None
        if not (isinstance(cls, type) and issubclass(cls, ControllerSection) and cls.NODE):
            raise ControllerError("type", f"controller plug-in {ep.name!r} ({ep.value}) is not a ControllerSection "
                                          "with a NODE")
        out[ep.name] = cls
    return dict(sorted(out.items()))
