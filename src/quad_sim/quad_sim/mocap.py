"""Mock OptiTrack: poses from ground truth at a capture rate, with latency, noise and dropouts.

The capture clock runs at ``rate`` [Hz] on the plant's ticks; a pose captured at s is released
at the first tick t >= s + latency, stamped s (the time it was true), as a real motion-capture
system delivers it.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from quad_model.frames import euler_to_quat_one, quat_exp, quat_mul



@dataclass(frozen=True)
class MocapConfig:
    """rate [Hz], latency [s], position noise [m] and attitude noise [rad] (std), dropout windows
    [[t0, t1], ...] [s] in which nothing is captured, and a per-capture drop probability
    (validated by quad_sim.sections.Mocap, whose defaults these are)."""

    rate: float = 120.0
    latency: float = 0.01
    position_noise: float = 0.0
    attitude_noise: float = 0.0
    dropouts: tuple = ()
    drop_probability: float = 0.0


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
