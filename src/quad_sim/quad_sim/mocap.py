"""Mock OptiTrack: poses from ground truth at a capture rate, with latency, noise and dropouts.

The capture clock runs at ``rate`` [Hz] on the plant's ticks; a pose captured at s is released
at the first tick t >= s + latency, stamped s (the time it was true), as a real motion-capture
system delivers it.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from quad_model.frames import euler_to_quat_one, quat_exp, quat_mul

from pydantic import Field, field_validator

from quad_model.schema import Section, validate


class Mocap(Section):
    """The motion-capture system: capture rate, latency, noise and lost captures."""

    inline: bool = Field(True, description="publish the poses from the plant's process (false: a mock_optitrack node)")
    rate: float = Field(120.0, gt=0.0, le=1000.0, description="Hz, capture rate")
    latency: float = Field(0.01, ge=0.0, le=1.0, description="s, from capture to release")
    position_noise: float = Field(0.0, ge=0.0, le=1.0, description="m, std per axis")
    attitude_noise_deg: float = Field(0.0, ge=0.0, le=45.0, description="deg, std per axis")
    dropouts: list[Annotated[list[float], Field(min_length=2, max_length=2)]] = Field(
        [], description="s, [[t_start, t_end], ...] windows in which nothing is captured")
    drop_probability: float = Field(0.0, ge=0.0, le=1.0, description="chance that a capture is lost")

    @field_validator("dropouts", mode="after")
    @classmethod
    def _windows(cls, v: list[list[float]]) -> list[list[float]]:
        for i, (t0, t1) in enumerate(v):
            if t1 <= t0:
                raise ValueError(f"window {i}: the end must come after the start")
        return v

    def config(self) -> "MocapConfig":
        return MocapConfig(self.rate, self.latency, self.position_noise, math.radians(self.attitude_noise_deg),
                           tuple((t0, t1) for t0, t1 in self.dropouts), self.drop_probability)


#: the defaults of the mocap section (the nodes' parameters take theirs from here)
DEFAULT = Mocap()


@dataclass(frozen=True)
class MocapConfig:
    """rate [Hz], latency [s], position noise [m] and attitude noise [rad] (std), dropout windows
    [[t0, t1], ...] [s] in which nothing is captured, and a per-capture drop probability
    (validated by :class:`Mocap`)."""

    rate: float = DEFAULT.rate
    latency: float = DEFAULT.latency
    position_noise: float = 0.0
    attitude_noise: float = 0.0
    dropouts: tuple = ()
    drop_probability: float = 0.0

    @classmethod
    def from_mapping(cls, data: Any, key: str = "mocap", source: str = "scenario") -> "MocapConfig":
        """A scenario's ``mocap`` mapping (None: the defaults) -> the validated configuration."""
        return validate(Mocap, data, source, key).config()


@dataclass
class MocapPose:
    """One released measurement: capture stamp [s], NED position (3,) [m], quaternion (x, y, z, w)."""

    stamp: float
    position: np.ndarray
    quaternion: np.ndarray


class MocapCore:
    """Feeds on ground truth each tick; returns the poses that become available at that tick."""

    def __init__(self, cfg: MocapConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        self._next_capture = 0.0
        self._pending: deque[MocapPose] = deque()

    def _dropped(self, t: float) -> bool:
        if any(t0 <= t < t1 for t0, t1 in self.cfg.dropouts):
            return True
        return self.cfg.drop_probability > 0 and self.rng.random() < self.cfg.drop_probability

    def tick(self, t: float, position: np.ndarray, euler: np.ndarray) -> list[MocapPose]:
        """True NED position (3,) and Euler (3,) at sim time t [s] -> poses released at t."""
        c = self.cfg
        if t + 1e-9 >= self._next_capture:
            self._next_capture += 1.0 / c.rate
            # the capture clock never falls behind by more than one period
            self._next_capture = max(self._next_capture, t)
            if not self._dropped(t):
                p = position + c.position_noise * self.rng.standard_normal(3)
                q = np.array(euler_to_quat_one(*euler))
                if c.attitude_noise > 0:
                    q = quat_mul(q, quat_exp(c.attitude_noise * self.rng.standard_normal(3)))
                self._pending.append(MocapPose(t, p, q))
        out = []
        while self._pending and self._pending[0].stamp + c.latency <= t + 1e-9:
            out.append(self._pending.popleft())
        return out
