"""The plant's part of a scenario as typed sections (quad_model.schema, pydantic): time, rates,
start, crash rule, disturbances, sensors and mocap, with their ranges and meanings.

Their defaults are the plant's own (quad_sim.settings and the cores' configurations), so there is
one value of each. Only what checks a mapping imports this module (the launcher, the cores'
``quad_sim.config_check``, a plant started by hand): a node started by the launcher gets parameters that
passed it already and spends no start-up time on pydantic.
"""
from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from quad_model.crash import CrashRules
from quad_model.schema import MAX_DURATION, Section, Vec3, closest

from .disturbances import SCALABLE, DisturbanceConfig
from .mocap import MocapConfig
from .sensors import SensorConfig
from .settings import DEFAULTS

_D, _S, _M, _C = DisturbanceConfig(), SensorConfig(), MocapConfig(), CrashRules()


def _vec(v) -> list[float]:
    return [float(x) for x in v]


class SideWeight(Section):
    """An added weight: its moment about the centre of mass and its mass."""

    moment: Vec3 = Field(_vec(_D.weight_moment), description="N m, body frame (FRD), of the weight about the centre; "
                                                             "each within +-1")
    mass: float = Field(_D.weight_mass, ge=0.0, le=1.0, description="kg, of the weight (the paper's bumper weight: 0.04)")


class ForwardPitch(Section):
    """Unmodeled pitch moment in forward flight, My = -gain vBx |vBx|, low-passed."""

    gain: float = Field(_D.forward_pitch_gain, ge=-1.0, le=1.0, description="N m s^2/m^2, pitch moment per squared "
                                                                            "forward speed")
    cutoff_hz: float = Field(_D.forward_pitch_cutoff_hz, gt=0.0, le=100.0, description="Hz, first-order low-pass of "
                                                                                       "that moment")


class Disturbances(Section):
    """The reality gap: what the plant has that the controllers' model lacks (all optional)."""

    constant_moment: Vec3 = Field(_vec(_D.constant_moment), description="N m, body frame, always acting; each within +-1")
    side_weight: SideWeight = Field(SideWeight(), description="an added weight")
    forward_pitch: ForwardPitch = Field(ForwardPitch(), description="pitch moment in forward flight")
    model_scale: dict[str, Annotated[float, Field(gt=0.0, le=10.0)]] = Field(
        dict(_D.model_scale), description=f"factors in (0, 10] on bebop.yaml coefficients in the plant only; keys: "
                                          f"{', '.join(SCALABLE)}")
    battery_sag: float = Field(_D.battery_sag, ge=0.0, lt=1.0, description="fraction of the model's w_max the rotors "
                                                                          "cannot reach")
    cmd_delay_ticks: int = Field(_D.cmd_delay_ticks, ge=0, le=100, description="control ticks between a command and "
                                                                              "its action")

    @field_validator("constant_moment", "side_weight", mode="after")
    @classmethod
    def _bounded(cls, v):
        moment = v if isinstance(v, list) else v.moment
        if any(abs(m) > 1.0 for m in moment):
            raise ValueError("moments must lie within +-1 N m (the Bebop's own authority is ~0.1 N m)")
        return v

    @field_validator("model_scale", mode="after")
    @classmethod
    def _scalable(cls, v: dict[str, float]) -> dict[str, float]:
        for k in v:
            if k not in SCALABLE:
                raise ValueError(f"{k!r} is not a scalable bebop.yaml coefficient; {closest(k, list(SCALABLE))}")
        return v

    def config(self) -> DisturbanceConfig:
        """The plant core's form of this section."""
        return DisturbanceConfig(
            constant_moment=np.array(self.constant_moment), weight_moment=np.array(self.side_weight.moment),
            weight_mass=self.side_weight.mass, forward_pitch_gain=self.forward_pitch.gain,
            forward_pitch_cutoff_hz=self.forward_pitch.cutoff_hz, model_scale=dict(self.model_scale),
            battery_sag=self.battery_sag, cmd_delay_ticks=self.cmd_delay_ticks)


class Sensors(Section):
    """Noise (standard deviation per sample) and constant biases of the onboard sensors; all zero
    gives perfect sensing."""

    accel_noise: float = Field(_S.accel_noise, ge=0.0, le=10.0, description="m/s^2, std per sample of the specific force")
    gyro_noise: float = Field(_S.gyro_noise, ge=0.0, le=1.0, description="rad/s, std per sample of the body rates")
    rotor_noise: float = Field(_S.rotor_noise, ge=0.0, le=1000.0, description="rpm, std per sample of the rotor speeds")
    accel_bias: Vec3 = Field(_vec(_S.accel_bias), description="m/s^2, constant accelerometer bias (FRD); each within +-1")
    gyro_bias: Vec3 = Field(_vec(_S.gyro_bias), description="rad/s, constant gyro bias (FRD); each within +-1")

    @field_validator("accel_bias", "gyro_bias", mode="after")
    @classmethod
    def _bounded(cls, v: list[float]) -> list[float]:
        if any(abs(b) > 1.0 for b in v):
            raise ValueError("biases must lie within +-1 (m/s^2 or rad/s)")
        return v

    def config(self) -> SensorConfig:
        return SensorConfig(self.accel_noise, self.gyro_noise, self.rotor_noise,
                            np.array(self.accel_bias), np.array(self.gyro_bias))


class Mocap(Section):
    """The motion-capture system: capture rate, latency, noise and lost captures."""

    inline: bool = Field(DEFAULTS.mocap_inline, description="publish the poses from the plant's process (false: a "
                                                            "mock_optitrack node)")
    rate: float = Field(_M.rate, gt=0.0, le=1000.0, description="Hz, capture rate")
    latency: float = Field(_M.latency, ge=0.0, le=1.0, description="s, from capture to release")
    position_noise: float = Field(_M.position_noise, ge=0.0, le=1.0, description="m, std per axis")
    attitude_noise_deg: float = Field(math.degrees(_M.attitude_noise), ge=0.0, le=45.0, description="deg, std per axis")
    dropouts: list[Annotated[list[float], Field(min_length=2, max_length=2)]] = Field(
        [list(w) for w in _M.dropouts], description="s, [[t_start, t_end], ...] windows in which nothing is captured")
    drop_probability: float = Field(_M.drop_probability, ge=0.0, le=1.0, description="chance that a capture is lost")

    @field_validator("dropouts", mode="after")
    @classmethod
    def _windows(cls, v: list[list[float]]) -> list[list[float]]:
        for i, (t0, t1) in enumerate(v):
            if t1 <= t0:
                raise ValueError(f"window {i}: the end must come after the start")
        return v

    def config(self) -> MocapConfig:
        return MocapConfig(self.rate, self.latency, self.position_noise, math.radians(self.attitude_noise_deg),
                           tuple((t0, t1) for t0, t1 in self.dropouts), self.drop_probability)


class Start(Section):
    """Where the flight starts, hovering."""

    position: Vec3 | None = Field(None, description="m, NED start position; absent: the flight's first waypoint")
    yaw: float = Field(DEFAULTS.start_yaw, ge=-2 * math.pi, le=2 * math.pi, description="rad, start heading")


class Crash(Section):
    """When the plant ends a flight as crashed (besides a tilt beyond 80 deg for 0.1 s)."""

    ground_z: float = Field(_C.ground_z, ge=-100.0, le=100.0, description="m, NED height of the floor (z >= ground_z "
                                                                          "is contact)")
    arena_half_size: float = Field(_C.arena_half_size, gt=0.0, le=1000.0, description="m, half side of the square "
                                                                                      "arena in x, y")


class PlantSettings(Section):
    """The scenario keys the plant flies by."""

    duration: float = Field(DEFAULTS.duration, gt=0.0, le=MAX_DURATION, description="s of sim time to fly")
    seed: int = Field(DEFAULTS.seed, ge=0, le=2**31 - 1, description="seed of the sensor noise and the mocap")
    rotor_limits: Literal["hover", "waypoint"] = Field(DEFAULTS.rotor_limits, description="rotor speed limit set of "
                                                                                          "the vehicle's file")
    control_rate: float = Field(DEFAULTS.control_rate, gt=0.0, le=10000.0, description="Hz: sensors, estimator and "
                                                                                       "controller")
    physics_rate: float = Field(DEFAULTS.physics_rate, gt=0.0, le=100000.0, description="Hz: RK4 integration, an "
                                                                                        "integer multiple of control_rate")
    lockstep: bool = Field(DEFAULTS.lockstep, description="wait for each tick's command (false: pace ticks to the wall "
                                                          "clock)")
    cmd_timeout: float = Field(DEFAULTS.cmd_timeout, gt=0.0, le=60.0, description="s of wall time a lockstep tick waits "
                                                                                  "for its command")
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
