"""Target handling of SPEC section 3: from the world state to the network's input frame.

Two modes over a list of waypoints g_0..g_{n-1} (NED, m):
- ``timed`` (hover networks): the target is g_i with i = floor(t / period) mod n; the input
  is the state with the target subtracted from the position (target yaw 0).
- ``gates`` (waypoint network): the input frame of gate k has its origin at g_k and its x axis
  along the direction from g_{k-1} to g_k (the approach, as in the OCP's sampling box), so the
  position, velocity and yaw are rotated into it. Within ``switch_radius`` of g_k the next
  gate becomes the origin and the frame turns with the track (90 deg on a rectangle).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class TargetUpdate:
    """What changed at a step: the new index, the lap count, or nothing (index None)."""

    index: int | None = None
    lap: int | None = None


class TargetTracker:
    """Keeps the current target and turns a world state (16,) into network inputs (16,)."""

    def __init__(self, waypoints: np.ndarray, mode: str = "timed", period: float = 4.0,
                 switch_radius: float = 1.2):
        w = np.asarray(waypoints, dtype=float).reshape(-1, 3)
        if len(w) == 0:
            raise ValueError("at least one target waypoint is needed")
        if mode not in ("timed", "gates"):
            raise ValueError(f"target mode must be 'timed' or 'gates', got {mode!r}")
        if mode == "gates" and len(w) < 2:
            raise ValueError("gate mode needs at least two waypoints (the frame follows the track)")
        if not period > 0 or not switch_radius > 0:
            raise ValueError("period and switch_radius must be positive")
        self.waypoints = w
        self.mode = mode
        self.period = period
        self.switch_radius = switch_radius
        self.index = 0
        self.passes = 0
        d = w - np.roll(w, 1, axis=0)  # approach direction into each gate, from the previous one
        self.headings = np.arctan2(d[:, 1], d[:, 0])

    @property
    def target(self) -> np.ndarray:
        return self.waypoints[self.index]

    @property
    def frame_yaw(self) -> float:
        """Yaw [rad] of the current input frame in the world (0 in timed mode)."""
        return float(self.headings[self.index]) if self.mode == "gates" else 0.0

    def update(self, t: float, x: np.ndarray) -> TargetUpdate:
        """Advance the target for time t [s] and world state x (>= 3,); returns what changed."""
        n = len(self.waypoints)
        if self.mode == "timed":
            new = int(math.floor(t / self.period + 1e-9)) % n
            if new != self.index:
                self.index = new
                return TargetUpdate(new, (int(t // (self.period * n))) if new == 0 else None)
            return TargetUpdate()
        if np.linalg.norm(x[0:3] - self.target) < self.switch_radius:
            passed = self.index
            self.index = (self.index + 1) % n
            self.passes += 1
            # a lap ends on coming back to gate 0 (the first pass of it is the start)
            lap = (self.passes - 1) // n if passed == 0 and self.passes > 1 else None
            return TargetUpdate(self.index, lap)
        return TargetUpdate()

    def network_input(self, x: np.ndarray) -> np.ndarray:
        """World state (16,) -> state in the current target frame (16,)."""
        out = np.array(x[:16], dtype=float)
        yaw = self.frame_yaw
        if yaw == 0.0:   # timed mode, and gates met head-on: the frame is the world's, shifted
            out[0:3] -= self.target
            out[8] = math.remainder(x[8], 2.0 * math.pi)
            return out
        c, s = math.cos(yaw), math.sin(yaw)
        rz_t = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world -> frame
        out[0:3] = rz_t @ (x[0:3] - self.target)
        out[3:6] = rz_t @ x[3:6]
        out[8] = math.remainder(x[8] - yaw, 2.0 * math.pi)
        return out
