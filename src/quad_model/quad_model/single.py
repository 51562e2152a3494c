"""One vehicle on Python floats: the plant node's hot path (numpy costs ~10x more per call at B = 1).

Same equations as everything else (``dynamics.rhs_components``), evaluated with ``math``.
States are lists of 16 floats.
"""
from __future__ import annotations

from typing import Sequence

from .dynamics import MATH_OPS, body_forces, rhs_components, rotation_entries
from .params import VehicleParams, RotorLimits


def rk4_step_one(x: Sequence[float], u: Sequence[float], p: VehicleParams, lim: RotorLimits,
                 m_ext: Sequence[float], force_scale: float, dt: float) -> list[float]:
    """One RK4 step of dt [s] for a 16-state list with command u (4,) and external moment [N m]."""
    def f(s):
        return rhs_components(s, u, p, lim, m_ext, force_scale, MATH_OPS)

    k1 = f(x)
    k2 = f([a + 0.5 * dt * b for a, b in zip(x, k1)])
    k3 = f([a + 0.5 * dt * b for a, b in zip(x, k2)])
    k4 = f([a + dt * b for a, b in zip(x, k3)])
    return [a + dt / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


def body_velocity_one(x: Sequence[float]) -> list[float]:
    """Body-frame velocity R^T v [m/s] of a state list."""
    R = rotation_entries(x[6], x[7], x[8], MATH_OPS)
    return [R[0][i] * x[3] + R[1][i] * x[4] + R[2][i] * x[5] for i in range(3)]


def specific_force_one(x: Sequence[float], p: VehicleParams, force_scale: float = 1.0) -> list[float]:
    """Body specific force [m/s^2] of a state list (what an ideal accelerometer reads)."""
    return [force_scale * f for f in body_forces(body_velocity_one(x), x[12:16], p)]
