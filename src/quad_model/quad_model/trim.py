"""Hover trim: the rotor speed and command that hold the Bebop still."""
from __future__ import annotations

import math

import numpy as np

from .params import VehicleParams, RotorLimits
from .state import NX


def hover_rpm(p: VehicleParams) -> float:
    """Rotor speed [rpm] at which four rotors carry gravity: sqrt(g / (4 kw))."""
    return math.sqrt(p.gravity / (4.0 * p.kw))


def hover_command(p: VehicleParams, lim: RotorLimits) -> float:
    """Normalized command u that holds hover_rpm in steady state for the given limits."""
    return float(lim.to_u(hover_rpm(p)))


def hover_state(p: VehicleParams, position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
    """(16,) state at rest at ``position`` [m] with heading ``yaw`` [rad], rotors at hover rpm."""
    x = np.zeros(NX)
    x[0:3] = position
    x[8] = yaw
    x[12:16] = hover_rpm(p)
    return x
