"""Vectorized batch simulator: B Bebops stepped at once under a policy callback.

The policy maps (t [s], states (B, 16)) to commands (B, 4) in [0, 1]; it is called every
``control_period`` and its command is held in between (zero-order hold, as on the vehicle).
A vehicle that crashes (SPEC section 6) is frozen at its last finite state and stops
accumulating energy; the others fly on.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .crash import CRASH_NONE, CrashMonitor, CrashRules
from .dynamics import state_derivative
from .integrators import INTEGRATORS
from .params import BebopParams, RotorLimits
from .state import NX

Policy = Callable[[float, np.ndarray], np.ndarray]
MomentFn = Callable[[float, np.ndarray], np.ndarray]


@dataclass
class Disturbance:
    """Per-vehicle disturbances that the policy's model does not know.

    moment: constant external moment, (3,) or (B, 3) [N m].
    moment_fn: extra moment as a function of (t [s], states (B, 16)) -> (B, 3) [N m],
        e.g. an unmodeled pitch moment in forward flight.
    force_scale: factor on the specific force, scalar or (B,) (an added mass m_a: m / (m + m_a)).
    """

    moment: np.ndarray | None = None
    moment_fn: MomentFn | None = None
    force_scale: float | np.ndarray = 1.0

    def total_moment(self, t: float, x: np.ndarray) -> np.ndarray | None:
        """(B, 16) states -> (B, 3) external moment [N m], or None when there is none."""
        if self.moment is None and self.moment_fn is None:
            return None
        m = np.zeros((x.shape[0], 3))
        if self.moment is not None:
            m = m + np.asarray(self.moment, dtype=float)
        if self.moment_fn is not None:
            m = m + np.asarray(self.moment_fn(t, x), dtype=float)
        return m


@dataclass
class BatchResult:
    """Recorded batch run. t: (K,) [s]; x: (K, B, 16); u: (K, B, 4) command applied from t[k]."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    crashed: np.ndarray            # (B,) bool
    crash_time: np.ndarray         # (B,) [s], nan where no crash
    crash_reason: np.ndarray       # (B,) str, '' where no crash
    energy: np.ndarray             # (B,) integral of ||u||^2 dt over the flown time [s]
    final_state: np.ndarray = field(repr=False, default=None)  # (B, 16)


class BatchSimulator:
    """Steps B vehicles with a fixed-step integrator (RK4 by default) at ``dt`` [s]."""

    def __init__(self, params: BebopParams, limits: RotorLimits, dt: float = 1e-3,
                 crash_rules: CrashRules | None = None, integrator: str = "rk4"):
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"unknown integrator {integrator!r}; known: {sorted(INTEGRATORS)}")
        self.params = params
        self.limits = limits
        self.dt = dt
        self.crash_rules = crash_rules if crash_rules is not None else CrashRules()
        self._step = INTEGRATORS[integrator]

    def run(self, x0: np.ndarray, policy: Policy, duration: float,
            control_period: float | None = None, disturbance: Disturbance | None = None,
            record_every: int = 10, stop_when_all_crashed: bool = True) -> BatchResult:
        """Fly (B, 16) initial states for ``duration`` [s]; record every ``record_every`` steps."""
        x = np.array(x0, dtype=float, ndmin=2)
        if x.shape[-1] != NX:
            raise ValueError(f"initial states must have shape (B, {NX}), got {x.shape}")
        batch = x.shape[0]
        n_steps = int(round(duration / self.dt))
        hold = 1 if control_period is None else max(1, int(round(control_period / self.dt)))
        dist = disturbance or Disturbance()
        scale = np.asarray(dist.force_scale, dtype=float)
        monitor = CrashMonitor(self.crash_rules, batch)
        active = np.ones(batch, dtype=bool)
        crash_time = np.full(batch, np.nan)
        crash_reason = np.full(batch, CRASH_NONE, dtype=object)
        energy = np.zeros(batch)
        ts, xs, us = [], [], []
        u = np.zeros((batch, 4))
        for k in range(n_steps):
            t = k * self.dt
            if k % hold == 0:
                u = self._command(policy, t, x)
            if k % record_every == 0:
                ts.append(t), xs.append(x.copy()), us.append(u.copy())
            m_ext = dist.total_moment(t, x)

            def f(xx, m_ext=m_ext, u=u):
                return state_derivative(xx, u, self.params, self.limits, m_ext, scale)

            x_new = self._step(f, x, self.dt)
            energy += np.where(active, np.sum(u * u, axis=-1) * self.dt, 0.0)
            reason = monitor.check(x_new, self.dt)
            newly = active & (reason != CRASH_NONE)
            crash_reason[newly] = reason[newly]
            crash_time[newly] = t + self.dt
            active &= ~newly
            # crashed vehicles are frozen at their last state so the policy never sees NaN
            x = np.where(active[:, None], x_new, x)
            if stop_when_all_crashed and not active.any():
                break
        ts.append(min(n_steps, k + 1) * self.dt), xs.append(x.copy()), us.append(u.copy())
        return BatchResult(np.array(ts), np.array(xs), np.array(us), ~active, crash_time,
                           crash_reason, energy, x)

    def _command(self, policy: Policy, t: float, x: np.ndarray) -> np.ndarray:
        u = np.asarray(policy(t, x), dtype=float)
        if u.shape != (x.shape[0], 4):
            raise ValueError(f"policy returned shape {u.shape}, expected ({x.shape[0]}, 4)")
        if not np.all(np.isfinite(u)):
            bad = np.flatnonzero(~np.all(np.isfinite(u), axis=-1))
            raise ValueError(f"policy returned non-finite commands at t={t:.4f} s for vehicles {bad[:10].tolist()}")
        # the rotors cannot be driven beyond their limits: saturation is physical, not a fix-up
        return np.clip(u, 0.0, 1.0)
