"""Sensor models of the plant: IMU (specific force and gyro) and rotor-speed readings."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np



@dataclass(frozen=True)
class SensorConfig:
    """The sensor model's configuration and the defaults of the scenario's ``sensors`` section
    (quad_sim.sections.Sensors): accel_noise [m/s^2], gyro_noise [rad/s], rotor_noise [rpm] std
    per sample; accel_bias (3,) [m/s^2], gyro_bias (3,) [rad/s]. All zero gives perfect sensing."""

    accel_noise: float = 0.0
    gyro_noise: float = 0.0
    rotor_noise: float = 0.0
    accel_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))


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
