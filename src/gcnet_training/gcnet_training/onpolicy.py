"""On-policy initial states for a G&CNet (data aggregation in the manner of DAgger).

A network trained on optimal trajectories meets, in closed loop, states slightly off them: its
own small errors move it off the optimal manifold, where no training sample shows it the
optimal feedback, and the errors compound (the covariate shift of imitation learning; Ross,
Gordon and Bagnell 2011). Flying the network from initial states of its training set and
solving the OCP again from states its flights visit adds exactly those states, each with its
own energy-optimal trajectory to the target. The result is an ordinary dataset (shards,
manifest, split) whose initial states are given rather than drawn from random walks.
"""
from __future__ import annotations

import math

import numpy as np

from gcnet_controller.policy import GcnetPolicy
from quad_model import BatchSimulator, Disturbance, load_params
from quad_model.state import NX

from .evaluate import CRASH_RULES, fly_unsolved

MAX_TILT = math.radians(70.0)   # visited states tilted further are left out (OCP bound: 80 deg)


def visited_states(policy: GcnetPolicy, x0: np.ndarray, T_opt: np.ndarray, per_flight: int, seed: int,
                   min_dist: float = 0.3, t_frac: tuple[float, float] = (0.05, 1.0),
                   dt: float = 1e-3, include_start: bool = False) -> tuple[np.ndarray, dict]:
    """States that closed-loop flights of ``policy`` visit, as new OCP initial states.

    x0: (B, nx) initial states (nx = 16, or 19 with M_ext for an adaptive policy: the M_ext of
    a flight is its real, constant disturbance and its input, and is kept in its states);
    T_opt: (B,) flight windows [s], the optimal times of the x0 (or, for states without a
    solution, a time by which every flight should have arrived). From each flight up to
    ``per_flight`` states are drawn at random instants in [t_frac[0], t_frac[1]] * T_opt, before
    any crash, at least ``min_dist`` [m] from the target, tilted less than 70 deg, and
    (waypoint) before the closest approach; ``include_start`` puts x0 itself before them.
    Returns ((M, nx) states in flight and time order, so that neighbours warm-start each
    other, and statistics).
    """
    x0 = np.asarray(x0, dtype=float)
    T_opt = np.asarray(T_opt, dtype=float)
    B = len(x0)
    if per_flight < 1:
        raise ValueError(f"per_flight must be >= 1, got {per_flight}")
    if x0.ndim != 2 or x0.shape[1] != policy.n_inputs or T_opt.shape != (B,):
        raise ValueError(f"x0 must be (B, {policy.n_inputs}) and T_opt (B,), got {x0.shape}, {T_opt.shape}")
    m_ext = x0[:, NX:] if policy.adaptive else None
    sim = BatchSimulator(load_params(vehicle=policy.vehicle[0]), policy.limits, dt=dt, crash_rules=CRASH_RULES)

    def control(_t: float, x: np.ndarray) -> np.ndarray:
        return policy(x if m_ext is None else np.hstack([x, m_ext]))

    record = max(1, int(round(0.01 / dt)))
    res = sim.run(x0[:, :NX], control, float(np.max(T_opt)) * t_frac[1], control_period=None,
                  disturbance=Disturbance(moment=m_ext) if m_ext is not None else None,
                  record_every=record)
    t = res.t[:, None]                                        # (K, 1)
    xs = res.x                                                # (K, B, 16)
    dist = np.linalg.norm(xs[:, :, 0:3], axis=2)              # (K, B)
    ok = (t >= t_frac[0] * T_opt) & (t <= t_frac[1] * T_opt) & (dist >= min_dist)
    ok &= np.max(np.abs(xs[:, :, 6:8]), axis=2) < MAX_TILT
    ok &= ~(res.crashed & (t >= np.nan_to_num(res.crash_time, nan=np.inf) - 0.05))
    if policy.task == "waypoint":
        ok &= np.arange(len(t))[:, None] < np.argmin(dist, axis=0)[None, :]
    rng = np.random.default_rng(seed)
    rows = []
    for b in range(B):
        idx = np.flatnonzero(ok[:, b])
        pick = np.sort(rng.choice(idx, size=min(per_flight, len(idx)), replace=False))
        s = xs[pick, b, :]
        s = s if m_ext is None else np.hstack([s, np.repeat(m_ext[b][None], len(pick), axis=0)])
        if include_start:
            s = np.vstack([x0[b][None], s])
        if len(s):
            rows.append(s)
    states = np.concatenate(rows) if rows else np.zeros((0, x0.shape[1]))
    stats = {"flights": B, "crashed": int(res.crashed.sum()), "flights_used": len(rows), "states": len(states)}
    return states, stats


def failing_starts(policy: GcnetPolicy, x0: np.ndarray, window: float) -> np.ndarray:
    """(B,) bool: which flights of ``policy`` from the unsolved (B, nx) states x0 fail their
    task, judged by gcnet_training.evaluate.fly_unsolved with a window [s] (the longest optimal
    time of a dataset: only flights that fail however long they may take)."""
    return ~fly_unsolved(policy, x0, window).success
