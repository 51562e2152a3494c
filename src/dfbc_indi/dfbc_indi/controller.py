"""The DFBC: a minimum-snap plan flown by the INDI tracker, and its batch-simulator adapter.

Also the one place that turns dfbc.yaml into these objects, so the node, the sweep and the
tests build the same controller from the same file.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from quad_model.dynamics import specific_force
from quad_model.params import VehicleParams, RotorLimits
from quad_model.state import ATT, POS, RATES, ROTORS, VEL

from .indi import IndiGains, IndiTracker, Measurement, ReferencePoint, TrackerOutput
from .min_snap import (MinSnapTrajectory, PlannerOptions, TrackSpec, load_config, plan_track,
                       planner_from_config, track_from_config)

if TYPE_CHECKING:
    from .batch import BatchDfbc

ROTOR_LIMITS = "waypoint"     # the DFBC flies the waypoint problem's 3000..12000 rpm


@dataclass
class DfbcSetup:
    """Everything dfbc.yaml describes: the track, planner options and tracker gains."""

    track: TrackSpec
    planner: PlannerOptions
    gains: IndiGains
    raw: dict

    @classmethod
    def load(cls, path: str | Path | None = None) -> "DfbcSetup":
        cfg = load_config(path)
        src = str(path) if path else "dfbc.yaml"
        return cls(track_from_config(cfg, src), planner_from_config(cfg, src),
                   IndiGains.from_mapping(cfg.get("tracker"), src), cfg)

    def plan(self) -> MinSnapTrajectory:
        return plan_track(self.track, self.planner)


class DfbcController:
    """Tracks ``trajectory`` time-scaled by ``alpha`` from the start time t0 (set by the first
    ``step`` unless given): the reference at time t is the plan's p(alpha (t - t0))."""

    def __init__(self, trajectory: MinSnapTrajectory, params: VehicleParams, limits: RotorLimits,
                 gains: IndiGains | None = None, alpha: float = 1.0, t0: float | None = None):
        if not alpha > 0:
            raise ValueError(f"alpha must be positive, got {alpha}")
        self.trajectory = trajectory
        self.alpha = float(alpha)
        self.tracker = IndiTracker(params, limits, gains)
        self.t0 = t0
        # the reference on the control grid, sampled once (vectorized): a per-tick sample of the
        # piecewise polynomials costs ~0.4 ms, half of the whole step
        self._grid_dt = self.tracker.g.control_period
        self._table = trajectory.sample(np.arange(int(self.duration / self._grid_dt) + 2) * self._grid_dt, self.alpha)

    def reference(self, t: float) -> ReferencePoint:
        """Reference at time t [s] (t0 must be known)."""
        rel = t - self.t0
        k = int(round(rel / self._grid_dt))
        if 0 <= k < len(self._table.t) and abs(rel - k * self._grid_dt) < 1e-9:
            return ReferencePoint.from_sample(self._table, k)
        return ReferencePoint.from_sample(self.trajectory.sample(rel, self.alpha))

    @property
    def duration(self) -> float:
        """Time [s] the scaled plan lasts."""
        return self.trajectory.duration / self.alpha

    def step(self, t: float, m: Measurement) -> tuple[TrackerOutput, ReferencePoint]:
        if self.t0 is None:
            self.t0 = float(t)
        ref = self.reference(t)
        return self.tracker.step(t, m, ref), ref


def measurement_from_state(x: np.ndarray, params: VehicleParams, force_scale: float = 1.0) -> Measurement:
    """Perfect sensing of one (16,) true state; the accelerometer reads the true specific force."""
    f = specific_force(x, params, force_scale)
    return Measurement(x[POS].copy(), x[VEL].copy(), x[ATT].copy(), x[RATES].copy(), f, x[ROTORS].copy())


class BatchPolicy:
    """BatchSimulator policy: the DFBC of every vehicle, perfect sensing, stepped as one batch
    (``batch.BatchDfbc``, to the bit what one ``DfbcController.step`` per vehicle gives).

    ``controllers``: a list of DfbcControllers (one trajectory and gains; their tables and t0 are
    taken, a t0 left None is set to the first call's time; their own trackers are not stepped)
    or a BatchDfbc. ``params`` and ``force_scale`` are the plant's (one for all, a list, or one
    VehicleParams with (B,) array fields), so that the accelerometer reads what the plant's
    specific force really is (an added mass scales it, a thrust-coefficient gap changes it).
    Records every reference sample.
    """

    def __init__(self, controllers: "list[DfbcController] | BatchDfbc", params: VehicleParams | list[VehicleParams],
                 force_scale: float | np.ndarray = 1.0):
        from .batch import BatchDfbc, SensingParams

        if isinstance(controllers, BatchDfbc):
            self.controllers: list[DfbcController] = []
            self.batch = controllers
        else:
            self.controllers = list(controllers)
            self.batch = BatchDfbc.from_controllers(self.controllers)
        n = self.batch.n
        self.params = params if isinstance(params, list) else [params] * n
        self.sensing = SensingParams.of(params, n)
        self.force_scale = np.broadcast_to(np.asarray(force_scale, dtype=float), (n,))
        self.log_t: list[float] = []
        self.log_ref: list[np.ndarray] = []     # (B, 3) reference positions
        self.saturated_steps = 0
        self._t0_open = [c for c in self.controllers if c.t0 is None]

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        if x.shape[0] != self.batch.n:
            raise ValueError(f"policy holds {self.batch.n} controllers, got {x.shape[0]} states")
        out = self.batch.step_state(t, x, self.sensing, self.force_scale)
        if self._t0_open:     # what DfbcController.step would have set
            for c in self._t0_open:
                c.t0 = float(t)
            self._t0_open = []
        self.saturated_steps += int(np.count_nonzero(out.saturated))
        self.log_t.append(t)
        self.log_ref.append(out.ref_pos)
        return out.u


class LoopPolicy:
    """The per-vehicle path BatchPolicy replaces: one ``DfbcController.step`` per vehicle and
    tick (kept as the reference for tests and benchmarks; same interface)."""

    def __init__(self, controllers: list[DfbcController], params: VehicleParams | list[VehicleParams],
                 force_scale: float | np.ndarray = 1.0):
        self.controllers = controllers
        self.params = params if isinstance(params, list) else [params] * len(controllers)
        self.force_scale = np.broadcast_to(np.asarray(force_scale, dtype=float), (len(controllers),))
        self.log_t: list[float] = []
        self.log_ref: list[np.ndarray] = []     # (B, 3) reference positions
        self.saturated_steps = 0

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        if x.shape[0] != len(self.controllers):
            raise ValueError(f"policy holds {len(self.controllers)} controllers, got {x.shape[0]} states")
        u = np.empty((x.shape[0], 4))
        refs = np.empty((x.shape[0], 3))
        for i, (c, xi) in enumerate(zip(self.controllers, x)):
            out, ref = c.step(t, measurement_from_state(xi, self.params[i], float(self.force_scale[i])))
            u[i] = out.u
            refs[i] = ref.pos
            self.saturated_steps += int(out.saturated)
        self.log_t.append(t)
        self.log_ref.append(refs)
        return u
