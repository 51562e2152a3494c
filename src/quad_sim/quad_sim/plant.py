"""Pure plant core: one Bebop integrated at a fixed step, with disturbances and sensors.

Time advances in ticks of ``substeps`` physics steps (e.g. 2 x 1 ms per 500 Hz control tick);
the command is held over a tick.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from quad_model.crash import CRASH_NONE, CrashMonitor, CrashRules
from quad_model.kernels import rk4_stepper
from quad_model.single import body_velocity_one, specific_force_one
from quad_model.params import VehicleParams, RotorLimits
from quad_model.state import NX

from .disturbances import DisturbanceConfig, DisturbanceState
from .sensors import SensorConfig, SensorModel


@dataclass
class Readings:
    """What the plant publishes at a tick. accel (3,) specific force [m/s^2], gyro (3,) [rad/s],
    rotors (4,) [rpm], all measured; truth (16,) the true state; m_ext (3,) true external moment."""

    t: float
    accel: np.ndarray
    gyro: np.ndarray
    rotors: np.ndarray
    truth: np.ndarray
    m_ext: np.ndarray


class PlantCore:
    """One simulated vehicle. ``step(u)`` advances one tick; ``readings()`` gives its sensors."""

    def __init__(self, params: VehicleParams, limits: RotorLimits, x0: np.ndarray,
                 physics_dt: float = 1e-3, substeps: int = 2,
                 disturbances: DisturbanceConfig | None = None,
                 sensors: SensorConfig | None = None, crash_rules: CrashRules | None = None,
                 seed: int = 0):
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (NX,):
            raise ValueError(f"initial state must have shape ({NX},), got {x0.shape}")
        self.nominal = params
        self.limits = limits
        self.dist_cfg = disturbances or DisturbanceConfig()
        self.params = self.dist_cfg.plant_params(params)
        self.force_scale = self.dist_cfg.force_scale(params)
        self.dist = DisturbanceState(self.dist_cfg)
        # compiled from the same equations where a C compiler is at hand, bit for bit the Python step
        self._rk4, self.dynamics_impl = rk4_stepper(self.params, limits)
        self.u_max = self.dist_cfg.u_max(limits)
        self._delayed: deque = deque()   # commands not yet acting (cmd_delay_ticks)
        self.dt = physics_dt
        self.substeps = substeps
        self.x = x0.copy()
        self.t = 0.0
        self.tick_index = 0
        self.m_ext = np.zeros(3)
        self.sensors = SensorModel(sensors or SensorConfig(), np.random.default_rng([seed, 1]))
        self.crash = CrashMonitor(crash_rules or CrashRules(), 1)
        self.crash_reason = CRASH_NONE

    @property
    def tick_period(self) -> float:
        return self.dt * self.substeps

    def step(self, u: np.ndarray) -> str:
        """Hold command u (4,) in [0, 1] over one tick (capped by the battery sag, acting
        cmd_delay_ticks late); returns the crash reason ('' if none)."""
        if self.crash_reason:
            return self.crash_reason
        u = np.clip(np.asarray(u, dtype=float), 0.0, self.u_max)
        n = self.dist_cfg.cmd_delay_ticks
        if n:
            if not self._delayed:  # before the first command: it acts from the start
                self._delayed.extend([u] * n)
            self._delayed.append(u)
            u = self._delayed.popleft()
        u = u.tolist()
        x = self.x.tolist()
        for _ in range(self.substeps):
            self.m_ext = self.dist.moment(body_velocity_one(x)[0], self.dt)
            x = self._rk4(x, u, self.m_ext.tolist(), self.force_scale, self.dt)
        # crashes are judged once a tick (2 ms at 500 Hz): fine for ground, arena and tilt
        reason = self.crash.check_one(x, self.tick_period)
        if reason:
            self.crash_reason = reason
        else:
            self.x = np.array(x)
        self.tick_index += 1
        self.t = self.tick_index * self.tick_period
        return self.crash_reason

    def readings(self) -> Readings:
        """Sensor readings and truth at the current tick."""
        f_true = np.array(specific_force_one(self.x.tolist(), self.params, self.force_scale))
        accel, gyro = self.sensors.imu(f_true, self.x[9:12])
        return Readings(self.t, accel, gyro, self.sensors.rotors(self.x[12:16]), self.x.copy(), self.m_ext.copy())
