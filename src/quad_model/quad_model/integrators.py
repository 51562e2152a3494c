"""Fixed-step integrators for x' = f(x); x is any numpy array (a batch steps at once)."""
from __future__ import annotations

from typing import Callable

import numpy as np

Derivative = Callable[[np.ndarray], np.ndarray]


def euler_step(f: Derivative, x: np.ndarray, dt: float) -> np.ndarray:
    """Explicit Euler step (first order)."""
    return x + dt * f(x)


def rk4_step(f: Derivative, x: np.ndarray, dt: float) -> np.ndarray:
    """Classical fourth-order Runge-Kutta step."""
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


INTEGRATORS: dict[str, Callable[[Derivative, np.ndarray, float], np.ndarray]] = {
    "euler": euler_step,
    "rk4": rk4_step,
}
