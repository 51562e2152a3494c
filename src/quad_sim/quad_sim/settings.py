"""The plant's part of a scenario: time, rates, start, crash rule, disturbances, sensors and mocap,
as typed sections (quad_model.schema) with the one set of defaults the plant node declares too."""
from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, ValidationInfo, field_validator

from quad_model.schema import Section, Vec3

from .disturbances import Disturbances
from .mocap import Mocap
from .sensors import Sensors

#: s of sim time: the longest flight a scenario may ask for (an hour; a typo like 1e9 is refused)
MAX_DURATION = 3600.0
#: m, NED: where the plant node starts when nobody says (a scenario starts at its first waypoint)
HOVER_START = [0.0, 0.0, -1.5]


class Start(Section):
    """Where the flight starts, hovering."""

    position: Vec3 | None = Field(None, description="m, NED start position; absent: the flight's first waypoint")
    yaw: float = Field(0.0, ge=-2 * math.pi, le=2 * math.pi, description="rad, start heading")


class Crash(Section):
    """When the plant ends a flight as crashed (besides a tilt beyond 80 deg for 0.1 s)."""

    ground_z: float = Field(0.0, ge=-100.0, le=100.0, description="m, NED height of the floor (z >= ground_z is contact)")
    arena_half_size: float = Field(5.0, gt=0.0, le=1000.0, description="m, half side of the square arena in x, y")


class PlantSettings(Section):
    """The scenario keys the plant flies by."""

    duration: float = Field(10.0, gt=0.0, le=MAX_DURATION, description="s of sim time to fly")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="seed of the sensor noise and the mocap")
    rotor_limits: Literal["hover", "waypoint"] = Field("hover", description="rotor speed limit set of bebop.yaml")
    control_rate: float = Field(500.0, gt=0.0, le=10000.0, description="Hz: sensors, estimator and controller")
    physics_rate: float = Field(1000.0, gt=0.0, le=100000.0, description="Hz: RK4 integration, an integer multiple "
                                                                           "of control_rate")
    lockstep: bool = Field(True, description="wait for each tick's command (false: pace ticks to the wall clock)")
    cmd_timeout: float = Field(1.0, gt=0.0, le=60.0, description="s of wall time a lockstep tick waits for its command")
    start: Start = Field(Start(), description="the start")
    crash: Crash = Field(Crash(), description="the crash rule")
    disturbances: Disturbances = Field(Disturbances(), description="the reality gap (quad_sim.disturbances)")
    sensors: Sensors = Field(Sensors(), description="IMU and rotor-speed noise and biases")
    mocap: Mocap = Field(Mocap(), description="the motion-capture system")

    @field_validator("physics_rate", mode="after")
    @classmethod
    def _rates(cls, physics_rate: float, info: ValidationInfo) -> float:
        control_rate = info.data.get("control_rate")
        if control_rate is not None:   # (else control_rate itself was refused)
            ratio = physics_rate / control_rate
            if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(f"must be an integer multiple of control_rate ({control_rate:g} Hz)")
        return physics_rate


#: the defaults (the plant node declares its parameters with these)
DEFAULTS = PlantSettings()
