"""The defaults of the plant's scenario keys that no core configuration holds: time, rates, start
and the mocap's placement. Plain values (no pydantic): the plant node declares its parameters with
them at no import cost, and the scenario schema (quad_sim.sections) takes its defaults from them."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PlantDefaults:
    """duration [s], seed, rotor_limits (a set of bebop.yaml), control_rate and physics_rate [Hz],
    lockstep, cmd_timeout [s of wall time], start_yaw [rad], hover_start (3,) [m, NED: where a
    plant started by hand hovers; a scenario starts at its first waypoint], mocap_inline."""

    duration: float = 10.0
    seed: int = 0
    rotor_limits: str = "hover"
    control_rate: float = 500.0
    physics_rate: float = 1000.0
    lockstep: bool = True
    cmd_timeout: float = 1.0
    start_yaw: float = 0.0
    hover_start: tuple[float, float, float] = (0.0, 0.0, -1.5)
    mocap_inline: bool = True


DEFAULTS = PlantDefaults()
