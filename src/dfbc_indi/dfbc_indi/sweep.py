"""Alpha sweep of SPEC section 6.2/6.3 in the batch simulator (perfect sensing), pure code.

Flies the DFBC for ``laps_flown`` laps of the 10-lap plan at alpha = alpha_start, +alpha_step,
... until the first flight that does not finish or alpha_max, with and without the side
weight. A flight does not finish when it crashes (SPEC section 6 crash rule) or when it loses
the track (farther than ``lost_track_error`` from the reference: in the open 10 x 10 m arena a
saturated tracker can cut corners for laps without crashing). It reports per alpha: finished or crashed, lap times, energy E(t) = integral ||u||^2 dt
(u normalized on the waypoint limits 3000..12000 rpm, as for the waypoint G&CNet), tracking
errors and how often the mixer saturated. ``dfbc-sweep`` is the console script.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from quad_model import BatchSimulator, Disturbance, load_params
from quad_model.params import VehicleParams
from quad_model.trim import hover_state

from .controller import ROTOR_LIMITS, DfbcController, DfbcSetup, LoopPolicy
from .indi import IndiGains
from .min_snap import MinSnapTrajectory


@dataclass(frozen=True)
class SweepSpec:
    """The 'sweep' section of dfbc.yaml. weight_mass [kg] scales the specific force by
    m / (m + weight_mass); weight_moment (3,) [N m] is the constant body moment it causes."""

    alpha_start: float = 0.7
    alpha_step: float = 0.05
    alpha_max: float = 2.0
    laps_flown: int = 4
    weight_mass: float = 0.04
    weight_moment: tuple = (-0.06, 0.0, 0.0)
    sim_dt: float = 0.001
    control_period: float = 0.002
    lost_track_error: float = 0.5   # m: a flight farther than this from its reference did not finish

    @classmethod
    def from_mapping(cls, data: dict | None, source: str = "<sweep>") -> "SweepSpec":
        data = dict(data or {})
        known = set(cls.__dataclass_fields__)
        extra = sorted(set(data) - known)
        if extra:
            raise ValueError(f"{source}: unknown sweep key(s) {extra}; known: {sorted(known)}")
        spec = cls(**data)
        if not (spec.alpha_start > 0 and spec.alpha_step > 0 and spec.alpha_max >= spec.alpha_start):
            raise ValueError(f"{source}: need 0 < alpha_start <= alpha_max and alpha_step > 0")
        if len(spec.weight_moment) != 3 or spec.weight_mass < 0:
            raise ValueError(f"{source}: weight_moment must have 3 entries and weight_mass >= 0")
        return spec

    def alphas(self) -> list[float]:
        """alpha_start, alpha_start + alpha_step, ... <= alpha_max (rounded to 1e-6)."""
        n = int(math.floor((self.alpha_max - self.alpha_start) / self.alpha_step + 1e-9)) + 1
        return [round(self.alpha_start + i * self.alpha_step, 6) for i in range(n)]


@dataclass
class FlightResult:
    """One batch flight. Times [s]; energies [s] (integral of ||u||^2); errors [m]."""

    alpha: float
    weight: bool
    outcome: str                   # 'finished', 'crashed' or 'lost_track' (max error > lost_track_error)
    finished: bool
    crash_time: float | None
    crash_reason: str
    duration: float
    planned_lap_times: list
    lap_times: list                # measured: closest pass of the start corner near each planned lap end
    lap_energy: list               # E(t) at the measured lap times
    energy: float
    rmse: float
    max_error: float
    saturated_fraction: float
    u_min: float
    u_max: float
    wall_s: float
    series: dict = field(default_factory=dict, repr=False)   # t (K,), x (K, 16), u (K, 4), ref (K, 3), E (K,)


def fly_dfbc(trajectory: MinSnapTrajectory, params: VehicleParams, gains: IndiGains, alpha: float,
        spec: SweepSpec, weight: bool, keep_series: bool = False) -> FlightResult:
    """Fly spec.laps_flown laps of ``trajectory`` at ``alpha`` in the batch simulator."""
    lim = params.limits(ROTOR_LIMITS)
    scale = params.mass / (params.mass + spec.weight_mass) if weight else 1.0
    ctrl = DfbcController(trajectory, params, lim, gains, alpha, t0=0.0)
    # one vehicle: the per-vehicle step (a batch of one costs ~3x more; same bits either way)
    policy = LoopPolicy([ctrl], params, force_scale=scale)
    dist = Disturbance(moment=np.asarray(spec.weight_moment, float), force_scale=scale) if weight else None
    planned = trajectory.lap_times(alpha)[:spec.laps_flown]
    duration = float(planned[-1])
    x0 = hover_state(params, trajectory.waypoints[0], float(trajectory.yaws[0]))[None]
    sim = BatchSimulator(params, lim, dt=spec.sim_dt)
    t_wall = time.perf_counter()
    res = sim.run(x0, policy, duration, control_period=spec.control_period, disturbance=dist, record_every=2)
    wall = time.perf_counter() - t_wall
    t, x, u = res.t, res.x[:, 0], res.u[:, 0]
    ref = trajectory.sample(t, alpha).pos
    flown = t <= (res.crash_time[0] if res.crashed[0] else np.inf)
    err = np.linalg.norm(x[:, 0:3] - ref, axis=1)[flown]
    # E(t): the recorded u is the command held from t[k] to t[k+1]
    e_t = np.concatenate([[0.0], np.cumsum(np.sum(u[:-1] ** 2, axis=1) * np.diff(t))])
    crash_time = float(res.crash_time[0]) if res.crashed[0] else None
    lap_t, lap_e = _lap_marks(t, x, e_t, trajectory.waypoints[0], planned, 0.5 * planned[0], crash_time)
    sat = policy.saturated_steps / max(1, len(policy.log_t))
    series = dict(t=t, x=x, u=u, ref=ref, E=e_t) if keep_series else {}
    max_err = float(err.max())
    outcome = "crashed" if crash_time is not None else (
        "lost_track" if max_err > spec.lost_track_error else "finished")
    return FlightResult(float(alpha), bool(weight), outcome, outcome == "finished", crash_time,
                        str(res.crash_reason[0]),
                        duration, [float(v) for v in planned], lap_t, lap_e, float(res.energy[0]),
                        float(np.sqrt(np.mean(err ** 2))), max_err, float(sat),
                        float(u.min()), float(u.max()), wall, series)


def _lap_marks(t, x, e_t, start, planned, half_lap, crash_time):
    """Measured lap times: the closest pass of the start corner within half a lap of each
    planned lap end; None for a lap whose planned end comes after a crash."""
    d = np.linalg.norm(x[:, 0:3] - start, axis=1)
    lap_t, lap_e = [], []
    for tp in planned:
        m = (t >= tp - half_lap) & (t <= tp + half_lap)
        if crash_time is not None and crash_time <= tp or not m.any():
            lap_t.append(None), lap_e.append(None)
            continue
        i = np.flatnonzero(m)[np.argmin(d[m])]
        lap_t.append(float(t[i])), lap_e.append(float(e_t[i]))
    return lap_t, lap_e


def run_sweep(setup: DfbcSetup, spec: SweepSpec, weights=(False, True), progress=print,
              stop_on: str = "failure") -> dict:
    """Sweep alpha for each weight setting until the first flight that does not finish
    (``stop_on='failure'``) or the first crash (``'crash'``); returns a JSON-able dict."""
    if stop_on not in ("failure", "crash"):
        raise ValueError(f"stop_on must be 'failure' or 'crash', got {stop_on!r}")
    params = load_params()
    trajectory = setup.plan()
    out = {"spec": asdict(spec), "track": setup.raw.get("track"), "planner": asdict(setup.planner),
           "gains": asdict(setup.gains), "runs": {}}
    for weight in weights:
        key = "weight" if weight else "nominal"
        runs = []
        for alpha in spec.alphas():
            r = fly_dfbc(trajectory, params, setup.gains, alpha, spec, weight)
            runs.append(r)
            progress(_line(r))
            if r.outcome == "crashed" or (stop_on == "failure" and not r.finished):
                break
        finished = [r.alpha for r in runs if r.finished]
        failed = next((r for r in runs if not r.finished), None)
        out["runs"][key] = {"largest_finished_alpha": max(finished) if finished else None,
                            "first_failed_alpha": None if failed is None else failed.alpha,
                            "first_failure": None if failed is None else failed.outcome,
                            "first_crash_alpha": next((r.alpha for r in runs if r.outcome == "crashed"), None),
                            "flights": [{k: v for k, v in asdict(r).items() if k != "series"} for r in runs]}
    return out


def _line(r: FlightResult) -> str:
    status = {"finished": "finished", "lost_track": "LOST TRACK",
              "crashed": f"CRASHED ({r.crash_reason} at {r.crash_time or 0:.2f} s)"}[r.outcome]
    laps = ", ".join("-" if v is None else f"{v:.2f}" for v in r.lap_times)
    return (f"{'weight ' if r.weight else 'nominal'} alpha={r.alpha:.2f} {status}: laps [{laps}] s, "
            f"E={r.energy:.2f}, rmse={100 * r.rmse:.1f} cm, max={100 * r.max_error:.1f} cm, "
            f"sat={100 * r.saturated_fraction:.1f}%, u in [{r.u_min:.2f}, {r.u_max:.2f}] ({r.wall_s:.0f} s)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="dfbc-sweep", description=__doc__.splitlines()[0])
    ap.add_argument("--config", help="DFBC YAML (default: the package's config/dfbc.yaml)")
    ap.add_argument("--which", choices=("both", "nominal", "weight"), default="both")
    ap.add_argument("--alpha-start", type=float)
    ap.add_argument("--alpha-step", type=float)
    ap.add_argument("--alpha-max", type=float)
    ap.add_argument("--laps", type=int, help="laps flown per run (default: the config's laps_flown)")
    ap.add_argument("--stop-on", choices=("failure", "crash"), default="failure",
                    help="end a sweep at the first flight that does not finish (default) or at the first crash")
    ap.add_argument("--out", help="write the results as JSON to this file")
    args = ap.parse_args(argv)
    setup = DfbcSetup.load(args.config)
    raw = dict(setup.raw.get("sweep") or {})
    for key, val in (("alpha_start", args.alpha_start), ("alpha_step", args.alpha_step),
                     ("alpha_max", args.alpha_max), ("laps_flown", args.laps)):
        if val is not None:
            raw[key] = val
    spec = SweepSpec.from_mapping(raw, "sweep")
    weights = {"both": (False, True), "nominal": (False,), "weight": (True,)}[args.which]
    result = run_sweep(setup, spec, weights, progress=lambda s: print(s, flush=True), stop_on=args.stop_on)
    for key, r in result["runs"].items():
        print(f"{key}: largest alpha that finishes {r['largest_finished_alpha']}, "
              f"first failure {r['first_failure']} at alpha {r['first_failed_alpha']}, "
              f"first crash at alpha {r['first_crash_alpha']}")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
