"""Sensor models of the plant: IMU (specific force and gyro) and rotor-speed readings."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pydantic import Field, field_validator

from quad_model.schema import Section, Vec3, validate


class Sensors(Section):
    """Noise (standard deviation per sample) and constant biases of the onboard sensors; all zero
    gives perfect sensing."""

    accel_noise: float = Field(0.0, ge=0.0, le=10.0, description="m/s^2, std per sample of the specific force")
    gyro_noise: float = Field(0.0, ge=0.0, le=1.0, description="rad/s, std per sample of the body rates")
    rotor_noise: float = Field(0.0, ge=0.0, le=1000.0, description="rpm, std per sample of the rotor speeds")
    accel_bias: Vec3 = Field([0.0, 0.0, 0.0], description="m/s^2, constant accelerometer bias (FRD); each within +-1")
    gyro_bias: Vec3 = Field([0.0, 0.0, 0.0], description="rad/s, constant gyro bias (FRD); each within +-1")

    @field_validator("accel_bias", "gyro_bias", mode="after")
    @classmethod
    def _bounded(cls, v: list[float]) -> list[float]:
        if any(abs(b) > 1.0 for b in v):
            raise ValueError("biases must lie within +-1 (m/s^2 or rad/s)")
        return v

    def config(self) -> "SensorConfig":
        return SensorConfig(self.accel_noise, self.gyro_noise, self.rotor_noise,
                            np.array(self.accel_bias), np.array(self.gyro_bias))


#: perfect sensing (the plant node's parameters take their defaults from here)
PERFECT = Sensors()


@dataclass(frozen=True)
class SensorConfig:
    """The sensor model's configuration (validated by :class:`Sensors`): accel_noise [m/s^2],
    gyro_noise [rad/s], rotor_noise [rpm] std per sample; accel_bias (3,) [m/s^2], gyro_bias (3,)
    [rad/s]."""

    accel_noise: float = 0.0
    gyro_noise: float = 0.0
    rotor_noise: float = 0.0
    accel_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def from_mapping(cls, data: Any, key: str = "sensors", source: str = "scenario") -> "SensorConfig":
        """A scenario's ``sensors`` mapping (None: perfect sensing) -> the validated configuration."""
        return validate(Sensors, data, source, key).config()


class SensorModel:
    """Draws noisy readings from the true values with its own seeded generator."""

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng

    def imu(self, specific_force: np.ndarray, gyro: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """True (3,) specific force [m/s^2] and body rates [rad/s] -> measured ones."""
        c = self.cfg
        f = specific_force + c.accel_bias + c.accel_noise * self.rng.standard_normal(3)
        g = gyro + c.gyro_bias + c.gyro_noise * self.rng.standard_normal(3)
        return f, g

    def rotors(self, w_rpm: np.ndarray) -> np.ndarray:
        """True (4,) rotor speeds [rpm] -> measured [rpm]."""
        return w_rpm + self.cfg.rotor_noise * self.rng.standard_normal(4)
