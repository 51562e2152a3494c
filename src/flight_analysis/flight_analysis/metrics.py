"""Flight metrics on arrays (pure): energy, hover legs, gate passes and laps, tracking error.

Positions are NED [m]; times [s]; commands normalized u in [0, 1].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def energy_curve(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """E(t_k) = integral_0^t_k ||u||^2 dt for commands u (K, 4) held from t[k] (zero-order hold) -> (K,)."""
    if len(t) == 0:
        return np.zeros(0)
    inc = np.sum(u[:-1] ** 2, axis=1) * np.diff(t)
    return np.concatenate([[0.0], np.cumsum(inc)])


def energy_between(t: np.ndarray, u: np.ndarray, t0: float, t1: float) -> float:
    """Energy of the commands between t0 and t1 [s]."""
    e = energy_curve(t, u)
    return float(np.interp(t1, t, e) - np.interp(t0, t, e))


@dataclass
class HoverLeg:
    """One hover-to-hover leg: from the switch at t_switch towards ``target`` from ``origin``.

    arrival: time from the switch until the vehicle is within ``radius`` of the target [s]
    (nan if never); energy: E over [switch, switch + arrival]; overshoot: largest distance past
    the target along the leg [m]; dive: largest height lost below the target [m] (NED z up to
    +); final_error: distance to the target at the leg's end [m].
    """

    index: int
    t_switch: float
    origin: np.ndarray
    target: np.ndarray
    arrival: float
    energy: float
    overshoot: float
    dive: float
    final_error: float


def hover_legs(t: np.ndarray, p: np.ndarray, t_cmd: np.ndarray, u: np.ndarray,
               switches: list[tuple[float, np.ndarray]], radius: float = 0.1) -> list[HoverLeg]:
    """Split a timed hover-to-hover flight into legs. p (K, 3) truth; switches [(t, target)]."""
    legs = []
    for i in range(1, len(switches)):
        t0, target = switches[i]
        origin = switches[i - 1][1]
        t_end = switches[i + 1][0] if i + 1 < len(switches) else t[-1]
        sel = (t >= t0) & (t <= t_end)
        if sel.sum() < 2:
            continue
        tt, pp = t[sel], p[sel]
        d = np.linalg.norm(pp - target, axis=1)
        inside = np.flatnonzero(d < radius)
        arrival = float(tt[inside[0]] - t0) if inside.size else float("nan")
        leg = target - origin
        n = np.linalg.norm(leg)
        past = (pp - target) @ (leg / n) if n > 1e-9 else np.zeros(len(pp))
        legs.append(HoverLeg(
            index=i, t_switch=float(t0), origin=origin, target=target, arrival=arrival,
            energy=energy_between(t_cmd, u, t0, t0 + arrival) if inside.size else float("nan"),
            overshoot=float(max(0.0, past.max())), dive=float(max(0.0, np.max(pp[:, 2] - target[2]))),
            final_error=float(d[-1])))
    return legs


def gate_passes(t: np.ndarray, p: np.ndarray, corners: np.ndarray, radius: float = 1.2,
                start_index: int = 1) -> list[tuple[int, float, float]]:
    """Successive passes of the track's corners in order: [(corner index, time, miss distance)].

    A corner counts as passed at the closest approach while within ``radius``; then the next
    corner is watched. The flight starts at corners[0], so the first corner watched is 1.
    """
    out = []
    k = start_index % len(corners)
    best = (np.inf, None)
    for ti, pi in zip(t, p):
        d = float(np.linalg.norm(pi - corners[k]))
        if d < radius:
            if d < best[0]:
                best = (d, ti)
        elif best[1] is not None:
            out.append((k, float(best[1]), best[0]))
            k = (k + 1) % len(corners)
            best = (np.inf, None)
    if best[1] is not None:
        out.append((k, float(best[1]), best[0]))
    return out


def lap_times(passes: list[tuple[int, float, float]], t_start: float = 0.0) -> list[float]:
    """Times [s] at which laps end (passes of corner 0), from t_start."""
    return [tp - t_start for k, tp, _ in passes if k == 0]


def tracking_error(t_ref: np.ndarray, p_ref: np.ndarray, t: np.ndarray, p: np.ndarray) -> dict:
    """Position error against a reference sampled at its own times: RMSE and max [m]."""
    if len(t_ref) == 0:
        return {"rmse": float("nan"), "max": float("nan")}
    pi = np.stack([np.interp(t_ref, t, p[:, i]) for i in range(3)], axis=1)
    e = np.linalg.norm(pi - p_ref, axis=1)
    return {"rmse": float(np.sqrt(np.mean(e ** 2))), "max": float(e.max())}


def saturation(u: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    """(4,) fraction of samples each rotor command sits at 0 or 1."""
    return np.mean((u <= tol) | (u >= 1.0 - tol), axis=0)
