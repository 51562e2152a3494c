"""Target handling of SPEC section 3: from the world state to the network's input frame.

Two modes over a list of waypoints g_0..g_{n-1} (NED, m):
- ``timed`` (hover networks): the target is g_i with i = floor(t / period) mod n; the input
  is the state with the target subtracted from the position (target yaw 0).
- ``gates`` (waypoint network): the input frame of gate k has its origin at g_k and its x axis
  along the direction from g_{k-1} to g_k (the approach, as in the OCP's sampling box), so the
  position, velocity and yaw are rotated into it. Within ``switch_radius`` of g_k the next
  gate becomes the origin and the frame turns with the track (90 deg on a rectangle).

``TargetTracker`` serves one vehicle (the graph's node), ``BatchTargets`` B of them at once (the
robustness sweep's batches). Both compute with the same element-wise operations in the same order
(no BLAS dot or matrix product, whose summation order and fused multiply-adds differ from written
sums in the last bit; the frames' cos and sin from one table), so a batch gives, to the bit, what
one tracker per vehicle gives (tests/unit/test_targets.py).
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
        # each frame's rotation world -> frame, from math's cos and sin (what BatchTargets uses too)
        self.cos_h = np.array([math.cos(h) for h in self.headings])
        self.sin_h = np.array([math.sin(h) for h in self.headings])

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
        g = self.target
        dx, dy, dz = float(x[0]) - g[0], float(x[1]) - g[1], float(x[2]) - g[2]
        if math.sqrt(dx * dx + dy * dy + dz * dz) < self.switch_radius:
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
        c, s = self.cos_h[self.index], self.sin_h[self.index]
        g = self.target
        dx, dy = out[0] - g[0], out[1] - g[1]
        out[0], out[1], out[2] = c * dx + s * dy, -s * dx + c * dy, out[2] - g[2]   # world -> frame
        vx, vy = out[3], out[4]
        out[3], out[4] = c * vx + s * vy, -s * vx + c * vy
        out[8] = math.remainder(x[8] - yaw, 2.0 * math.pi)
        return out


class BatchTargets:
    """Gate-mode targets of B vehicles on one track: ``TargetTracker``'s steps on arrays (B,), to the
    bit what B trackers give. ``index`` (B,) the current gate, ``passes`` (B,) gates passed."""

    def __init__(self, waypoints: np.ndarray, batch: int, switch_radius: float = 1.2):
        self.one = TargetTracker(waypoints, "gates", switch_radius=switch_radius)   # checks and tables
        self.index = np.zeros(batch, dtype=int)
        self.passes = np.zeros(batch, dtype=int)

    def update(self, x: np.ndarray) -> np.ndarray:
        """World states x (B, >= 3): switch the vehicles within the radius of their gate -> (B,) the
        lap each just completed (as TargetUpdate.lap), -1 where none did."""
        one, n = self.one, len(self.one.waypoints)
        g = one.waypoints[self.index]
        dx, dy, dz = x[:, 0] - g[:, 0], x[:, 1] - g[:, 1], x[:, 2] - g[:, 2]
        hit = np.sqrt(dx * dx + dy * dy + dz * dz) < one.switch_radius
        passed = self.index.copy()
        self.index = np.where(hit, (self.index + 1) % n, self.index)
        self.passes = self.passes + hit
        return np.where(hit & (passed == 0) & (self.passes > 1), (self.passes - 1) // n, -1)

    def network_input(self, x: np.ndarray) -> np.ndarray:
        """World states (B, 16) -> states in each vehicle's gate frame (B, 16)."""
        one = self.one
        out = np.array(x[:, :16], dtype=float)
        g = one.waypoints[self.index]
        yaw = one.headings[self.index]
        c, s = one.cos_h[self.index], one.sin_h[self.index]
        dx, dy, dz = out[:, 0] - g[:, 0], out[:, 1] - g[:, 1], out[:, 2] - g[:, 2]
        vx, vy = out[:, 3].copy(), out[:, 4].copy()
        head_on = yaw == 0.0   # the tracker's shortcut there: the world's frame, shifted
        out[:, 0] = np.where(head_on, dx, c * dx + s * dy)
        out[:, 1] = np.where(head_on, dy, -s * dx + c * dy)
        out[:, 2] = dz
        out[:, 3] = np.where(head_on, vx, c * vx + s * vy)
        out[:, 4] = np.where(head_on, vy, -s * vx + c * vy)
        two_pi = 2.0 * math.pi
        out[:, 8] = [math.remainder(a - h, two_pi) for a, h in zip(x[:, 8].tolist(), yaw.tolist())]
        return out
