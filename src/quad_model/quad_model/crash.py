"""Crash rule of SPEC section 6, vectorized over a batch of vehicles."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CRASH_NONE = ""
CRASH_GROUND = "ground"
CRASH_ARENA = "arena"
CRASH_TILT = "tilt"
CRASH_NONFINITE = "nonfinite"


@dataclass(frozen=True)
class CrashRules:
    """When a flight counts as crashed.

    ground_z: NED height of the floor [m] (z >= ground_z is contact); None disables it.
    arena_center, arena_half_size: the 10 x 10 m arena in x, y [m]; None disables it.
    max_tilt: |phi| or |theta| limit [rad]; tilt_hold: how long it must be exceeded [s].
    """

    ground_z: float | None = 0.0
    arena_center: tuple[float, float] = (0.0, 0.0)
    arena_half_size: float | None = 5.0
    max_tilt: float = math.radians(80.0)
    tilt_hold: float = 0.1


class CrashMonitor:
    """Stateful crash detector for B vehicles (tilt must be sustained, so it keeps a timer)."""

    def __init__(self, rules: CrashRules, batch: int):
        self.rules = rules
        self._tilt_time = np.zeros(batch)

    def check(self, x: np.ndarray, dt: float) -> np.ndarray:
        """(B, >=16) states after a step of dt [s] -> (B,) reason strings ('' where fine)."""
        r = self.rules
        reason = np.full(x.shape[0], CRASH_NONE, dtype=object)
        finite = np.all(np.isfinite(x), axis=-1)
        tilted = np.any(np.abs(x[:, 6:8]) > r.max_tilt, axis=-1) & finite
        self._tilt_time = np.where(tilted, self._tilt_time + dt, 0.0)
        reason[self._tilt_time > r.tilt_hold + 1e-12] = CRASH_TILT
        if r.arena_half_size is not None:
            off = np.abs(x[:, 0:2] - np.asarray(r.arena_center))
            reason[np.any(off > r.arena_half_size, axis=-1) & finite] = CRASH_ARENA
        if r.ground_z is not None:
            reason[(x[:, 2] >= r.ground_z) & finite] = CRASH_GROUND
        reason[~finite] = CRASH_NONFINITE
        return reason

    def check_one(self, x: list[float], dt: float) -> str:
        """The rule of ``check`` for one vehicle (batch of 1) on Python floats: a 16-state list
        after a step of dt [s] -> reason ('' where fine). numpy costs ~10x more at B = 1."""
        r = self.rules
        if not all(map(math.isfinite, x)):
            self._tilt_time[0] = 0.0
            return CRASH_NONFINITE
        tilted = abs(x[6]) > r.max_tilt or abs(x[7]) > r.max_tilt
        self._tilt_time[0] = self._tilt_time[0] + dt if tilted else 0.0
        if r.ground_z is not None and x[2] >= r.ground_z:
            return CRASH_GROUND
        if r.arena_half_size is not None and (abs(x[0] - r.arena_center[0]) > r.arena_half_size
                                              or abs(x[1] - r.arena_center[1]) > r.arena_half_size):
            return CRASH_ARENA
        return CRASH_TILT if self._tilt_time[0] > r.tilt_hold + 1e-12 else CRASH_NONE
