"""Vectorized batch simulator: B Bebops stepped at once under a policy callback.

The policy maps (t [s], states (B, 16)) to commands (B, 4) in [0, 1]; it is called every
``control_period`` and its command is held in between (zero-order hold, as on the vehicle).
A vehicle that crashes (SPEC section 6) is frozen at its last finite state and stops
accumulating energy; the others fly on.

Two ways to fly the same loop (``backend``): ``numpy`` (the reference: arrays of the batch
through ``dynamics.state_derivative``, ``integrators.rk4_step`` and ``CrashMonitor``) and
``compiled`` (``batch_kernel``: the same traced equations, RK4, crash rule and energy in C
loops, every stretch of steps between two policy calls or records in one call, over the
cores). They agree bit for bit but for numpy's own float64 ``tan`` (1e-12; ``batch_kernel``).
``auto`` takes the compiled loop where a C compiler is at hand and FLIGHT_COMPILED is not 0,
else numpy (``backend_note`` says which and why).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .compiled import try_compiled
from .crash import CRASH_NONE, CrashMonitor, CrashRules
from .dynamics import state_derivative
from .integrators import INTEGRATORS
from .params import VehicleParams, RotorLimits
from .state import NX

BACKENDS = ("numpy", "compiled", "auto")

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
    """Steps B vehicles with a fixed-step integrator (RK4 by default) at ``dt`` [s].

    backend: 'numpy', 'compiled' (RK4 only; OSError where it cannot be built) or 'auto'
    (compiled where it can be, else numpy); threads: the compiled loop's threads (default
    FLIGHT_THREADS, else 1: parallel runs are processes, one a core)."""

    def __init__(self, params: VehicleParams, limits: RotorLimits, dt: float = 1e-3,
                 crash_rules: CrashRules | None = None, integrator: str = "rk4", backend: str = "numpy",
                 threads: int | None = None):
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"unknown integrator {integrator!r}; known: {sorted(INTEGRATORS)}")
        if backend not in BACKENDS:
            raise ValueError(f"unknown batch simulator backend {backend!r}; known: {list(BACKENDS)}")
        self.params = params
        self.limits = limits
        self.dt = dt
        self.crash_rules = crash_rules if crash_rules is not None else CrashRules()
        self._step = INTEGRATORS[integrator]
        self._kernel = None
        self.backend, self.backend_note = "numpy", "numpy"
        if backend != "numpy":
            self._kernel, why = _compiled_kernel(limits, self.crash_rules, integrator, threads)
            if self._kernel is not None:
                self.backend, self.backend_note = "compiled", f"compiled C, {self._kernel.threads} thread(s)"
            elif backend == "compiled":
                raise OSError(f"compiled batch simulator unavailable: {why}")
            else:
                self.backend_note = f"numpy ({why})"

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
        if self._kernel is not None:
            return self._run_compiled(x, policy, n_steps, hold, dist, scale, record_every, stop_when_all_crashed)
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

    def _run_compiled(self, x: np.ndarray, policy: Policy, n_steps: int, hold: int, dist: Disturbance,
                      scale: np.ndarray, record_every: int, stop_when_all_crashed: bool) -> BatchResult:
        """``run``'s loop with the steps between two policy calls or records in one kernel call
        (one step per call under a state-dependent moment_fn): the numpy loop's results."""
        from .batch_kernel import REASONS

        kern, batch, dt = self._kernel, x.shape[0], self.dt
        x = np.ascontiguousarray(x, dtype=float)
        prm = kern.param_table(self.params, batch)
        fs = np.ascontiguousarray(np.broadcast_to(scale, (batch,)), dtype=float)
        active = np.ones(batch, dtype=bool)
        tilt, energy = np.zeros(batch), np.zeros(batch)
        reason = np.zeros(batch, dtype=np.int32)
        crash_step = np.full(batch, -1, dtype=np.int64)
        no_moment = np.zeros((batch, 3))
        ts, xs, us = [], [], []
        u = np.zeros((batch, 4))
        k = 0
        while k < n_steps:
            t = k * dt
            if k % hold == 0:
                u = np.ascontiguousarray(self._command(policy, t, x))
            if k % record_every == 0:
                ts.append(t), xs.append(x.copy()), us.append(u.copy())
            m = dist.total_moment(t, x)
            m = no_moment if m is None else np.ascontiguousarray(np.broadcast_to(m, (batch, 3)), dtype=float)
            # up to the next policy call or record (the moment of a moment_fn changes every step)
            seg = 1 if dist.moment_fn is not None else min(n_steps, (k // hold + 1) * hold,
                                                           (k // record_every + 1) * record_every) - k
            x = x.copy()            # the policy and the records may keep the array they were given
            kern.run(x, u, m, fs, prm, seg, k, dt, batch == 1, active, tilt, energy, reason, crash_step)
            k += seg
            if stop_when_all_crashed and not active.any():
                k = int(crash_step.max()) + 1      # where the numpy loop stops: the last crash's step
                break
        ts.append(min(n_steps, k) * dt), xs.append(x.copy()), us.append(u.copy())
        crashed = ~active
        crash_time = np.where(crashed, crash_step.astype(float) * dt + dt, np.nan)
        crash_reason = np.array(REASONS, dtype=object)[reason]
        return BatchResult(np.array(ts), np.array(xs), np.array(us), crashed, crash_time, crash_reason, energy, x)

    def _command(self, policy: Policy, t: float, x: np.ndarray) -> np.ndarray:
        u = np.asarray(policy(t, x), dtype=float)
        if u.shape != (x.shape[0], 4):
            raise ValueError(f"policy returned shape {u.shape}, expected ({x.shape[0]}, 4)")
        if not np.all(np.isfinite(u)):
            bad = np.flatnonzero(~np.all(np.isfinite(u), axis=-1))
            raise ValueError(f"policy returned non-finite commands at t={t:.4f} s for vehicles {bad[:10].tolist()}")
        # the rotors cannot be driven beyond their limits: saturation is physical, not a fix-up
        return np.clip(u, 0.0, 1.0)


def _compiled_kernel(limits: RotorLimits, rules: CrashRules, integrator: str, threads: int | None):
    """-> (the compiled batch loop, '') or (None, why not)."""
    if integrator != "rk4":
        return None, f"the compiled loop integrates with rk4, not {integrator}"
    from .batch_kernel import batch_kernel

    return try_compiled(lambda: batch_kernel(limits, rules, threads), off="FLIGHT_COMPILED=0")
