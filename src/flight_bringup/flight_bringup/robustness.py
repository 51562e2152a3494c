"""``flight-robustness``: how large a reality gap of each kind each controller survives.

    flight-robustness sweep [--controllers hover_nominal,hover_adaptive] [--axes kw,tau,...] [--n 50]
    flight-robustness report [--reports reports]

Each point of a map is one controller flown at one value of one gap axis (``quad_sim.gaps``: the
plant changes, the controller keeps the nominal model) from ``n`` initial states in the batch
simulator, with the graph's 500 Hz control; the plant of a point is the one the ROS plant flies
for the same scenario overrides (``BatchPlant.from_overrides``), so graph spot checks fly the
same gap. Per point: success fraction, crashes, arrival time and energy.

Controllers: the hover G&CNets, nominal and adaptive, from initial states drawn (fixed seed)
from the ``near`` region of the hover problem's box, judged as ``gcnet-eval`` judges them (reach
and hold within 0.1 m, 0.1 m/s and 5 deg by WINDOW + 2 s, held to the end); the DFBC baseline
at alpha 1.0 and 1.5 on the track (``fly_dfbc_points``: success = the laps flown without a
crash and never 0.5 m off the reference; with perfect sensing its flights are deterministic, so
its seeds only spread the start position by 5 cm). The adaptive network gets the moment the nominal model does not explain at each
state, what an ideal onboard moment estimator measures (our estimator's 8 Hz filter lag is not
modelled here). The estimator is not in the loop: the state is the true one (the EKF's error
at the default noise is ~0.5 mm, ~1 cm/s, ~0.05 deg RMSE in graph flights).

Points are written one JSON file each under ``--out`` (default out/robustness); a sweep run again
skips the points it has, so an interrupted sweep goes on where it stopped. Points are flown
``--chunk`` at a time in one batch (each with its own plant), ``--jobs`` batches at once in
worker processes (default: the cores), or on a Dask cluster (``--scheduler``), as the dataset
generation does.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from quad_sim.gaps import AXES, BatchPlant

#: s, the hover window (the hold must start by WINDOW + 2 s; near-region optimal times are ~1-2 s)
WINDOW = 3.0
SEED = 20_261_216
HOVER_CONTROLLERS = {"hover_nominal": "hover_nominal", "hover_adaptive": "hover_adaptive"}
#: the DFBC baseline at these time scales of its plan (controller name -> alpha)
DFBC_CONTROLLERS = {"dfbc_alpha_1.0": 1.0, "dfbc_alpha_1.5": 1.5}
CONTROLLERS = (*HOVER_CONTROLLERS, *DFBC_CONTROLLERS)
#: m, spread of the DFBC's start position over its seeds (seed 0 starts exactly at the corner)
DFBC_START_SPREAD = 0.05


def hover_states(n: int, adaptive: bool, seed: int = SEED) -> np.ndarray:
    """(n, 16) initial states from the near region of the hover box (the same for every point)."""
    from gcnet_training.scenarios import load_scenario

    sc = load_scenario("hover_adaptive" if adaptive else "hover_nominal", region="near")
    return sc.sample_uniform(np.random.default_rng(seed), n)[:, :16]


def fly_points(controller: str, keys: list[tuple[str, float]], n: int, window: float = WINDOW) -> list[dict]:
    """Points (axis, value) of one controller's maps, flown together in one batch (each point's
    n vehicles with its own plant: ``BatchPlant.stack``) -> their figures (JSON-ready). A flight
    lasts window + 4 s; the batch simulator's cost is mostly per step, so stacking points is
    what makes a map cheap."""
    from gcnet_controller.models import model_path
    from gcnet_controller.policy import GcnetPolicy
    from gcnet_training.evaluate import fly
    from quad_model import load_params

    if controller in DFBC_CONTROLLERS:
        return fly_dfbc_points(controller, keys, n)
    if controller not in HOVER_CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; known: {list(CONTROLLERS)}")
    policy = GcnetPolicy.load(model_path(HOVER_CONTROLLERS[controller]))
    p = load_params()
    plants = [BatchPlant.from_overrides(AXES[a].overrides(v), p, policy.limits) for a, v in keys]
    x0 = np.tile(hover_states(n, policy.adaptive), (len(keys), 1))
    t0 = time.perf_counter()
    m = fly(policy, x0, np.full(len(x0), window), np.ones(len(x0)), plant=BatchPlant.stack(plants, n))
    wall = round((time.perf_counter() - t0) / len(keys), 2)
    out = []
    for i, (axis, value) in enumerate(keys):
        sl = slice(i * n, (i + 1) * n)
        ok, crashed = m.success[sl], m.crashed[sl]
        fine = ~crashed
        out.append({"controller": controller, "axis": axis, "value": value, "n": n, "window_s": window,
                    "success": float(np.mean(ok)), "crashes": int(crashed.sum()),
                    "arrival_median_s": float(np.nanmedian(m.arrival[sl][ok])) if ok.any() else None,
                    "energy_median": float(np.median(m.energy[sl][fine])) if fine.any() else None,
                    "final_error_median_m": float(np.median(m.final_pos_err[sl][fine])) if fine.any() else None,
                    "wall_s": wall})
    return out


def fly_dfbc_points(controller: str, keys: list[tuple[str, float]], seeds: int) -> list[dict]:
    """The DFBC on the track (dfbc.yaml's laps_flown laps at the controller's alpha), perfect
    sensing, ``seeds`` start positions per point (seed 0 at the first corner, the others within
    DFBC_START_SPREAD of it); success: flown to the end without a crash and never farther than
    dfbc.yaml's lost_track_error from the reference."""
    from dfbc_indi.controller import ROTOR_LIMITS, BatchPolicy, DfbcController, DfbcSetup
    from dfbc_indi.min_snap import plan_track
    from dfbc_indi.sweep import SweepSpec
    from quad_model import BatchSimulator, Disturbance, hover_state, load_params

    alpha = DFBC_CONTROLLERS[controller]
    setup = DfbcSetup.load()
    spec = SweepSpec.from_mapping(setup.raw.get("sweep"))
    traj = plan_track(setup.track, setup.planner)
    p = load_params()
    lim = p.limits(ROTOR_LIMITS)
    plants = [BatchPlant.from_overrides(AXES[a].overrides(v), p, lim) for a, v in keys]
    st = BatchPlant.stack(plants, seeds)
    B = len(keys) * seeds
    rng = np.random.default_rng(SEED)
    start = np.asarray(traj.waypoints[0], dtype=float)
    offsets = rng.uniform(-DFBC_START_SPREAD, DFBC_START_SPREAD, (seeds, 3))
    offsets[0] = 0.0
    x0 = np.array([hover_state(p, start + offsets[b % seeds], float(traj.yaws[0])) for b in range(B)])
    ctrls = [DfbcController(traj, p, lim, setup.gains, alpha, t0=0.0) for _ in range(B)]
    inner = BatchPolicy(ctrls, [st.vehicle(b) for b in range(B)], st.force_scale)
    path = st.command_path(B)
    planned = traj.lap_times(alpha)[:spec.laps_flown]
    sim = BatchSimulator(st.params, lim, dt=spec.sim_dt)
    dist = Disturbance(moment=st.moment, force_scale=st.force_scale)
    t0 = time.perf_counter()
    res = sim.run(x0, lambda t, x: path(inner(t, x)), float(planned[-1]), control_period=spec.control_period,
                  disturbance=dist, record_every=2)
    wall = round((time.perf_counter() - t0) / len(keys), 2)
    ref = traj.sample(res.t, alpha).pos
    err = np.linalg.norm(res.x[:, :, 0:3] - ref[:, None, :], axis=2)          # (K, B)
    flown = res.t[:, None] <= np.where(res.crashed, res.crash_time, np.inf)[None, :]
    max_err = np.where(flown, err, 0.0).max(axis=0)
    u = res.u
    sat = (u <= 1e-3) | (u >= np.reshape(st.u_max, (1, -1, 1)) - 1e-3)          # (K, B, 4) at a rotor limit
    ok = ~res.crashed & (max_err <= spec.lost_track_error)
    out = []
    for i, (axis, value) in enumerate(keys):
        sl = slice(i * seeds, (i + 1) * seeds)
        fine = ~res.crashed[sl]
        per_rotor = sat[:, sl].mean(axis=(0, 1))
        out.append({"controller": controller, "axis": axis, "value": value, "n": seeds, "alpha": alpha,
                    "success": float(np.mean(ok[sl])), "crashes": int(res.crashed[sl].sum()),
                    "arrival_median_s": float(planned[-1]) if ok[sl].any() else None,
                    "energy_median": float(np.median(res.energy[sl][fine])) if fine.any() else None,
                    "final_error_median_m": float(np.median(max_err[sl][fine])) if fine.any() else None,
                    "saturated_fraction": float(sat[:, sl].any(axis=2).mean()),
                    "most_saturated_rotor": int(np.argmax(per_rotor)) + 1,
                    "most_saturated_rotor_fraction": float(per_rotor.max()), "wall_s": wall})
    return out


def spot_check(controller: str, axis: str, value: float, out: Path) -> dict:
    """One point flown through the ROS 2 graph (hover_point, the same gap as scenario overrides,
    default sensor noise) and in the batch simulator from the graph's start state (hovering at the
    target): their verdicts (success: reach and hold as in the sweep; crash) and final errors."""
    from flight_analysis.bag_reader import read_flight
    from gcnet_controller.models import model_path
    from gcnet_controller.policy import GcnetPolicy
    from gcnet_training.evaluate import ANG_TOL, HOLD_MARGIN, HOVER_TAIL, POS_TOL, VEL_TOL, fly
    from quad_model import hover_state, load_params

    from .launcher import run_scenario
    from .scenario import load_scenario

    a = AXES[axis]
    model = HOVER_CONTROLLERS[controller]
    policy = GcnetPolicy.load(model_path(model))
    p = load_params()
    plant = BatchPlant.from_overrides(a.overrides(value), p, policy.limits)
    duration = WINDOW + HOVER_TAIL
    m = fly(policy, hover_state(p, [0.0, 0.0, 0.0], 0.0)[None], np.full(1, WINDOW), np.ones(1), plant=plant)
    s = load_scenario("hover_point", {**a.overrides(value), "duration": duration,
                                      "controller": {"model": model}})
    run = run_scenario(s, out, f"{controller}_{axis}_{value:g}", progress=False)
    fl = read_flight(run.bag, only={"truth"})
    x, t = fl.truth.v, fl.truth.t
    target = np.array(s.controller["targets"][0])
    err = np.linalg.norm(x[:, 0:3] - target, axis=1)
    inside = (err < POS_TOL) & (np.linalg.norm(x[:, 3:6], axis=1) < VEL_TOL) & (np.max(np.abs(x[:, 6:9]), axis=1) < ANG_TOL)
    outside = t[~inside]
    last_out = float(outside[-1]) if len(outside) else 0.0
    graph_ok = not run.summary["crashed"] and last_out < t[-1] - 1e-9 and last_out <= WINDOW + HOLD_MARGIN
    return {"controller": controller, "axis": axis, "value": value,
            "batch": {"success": bool(m.success[0]), "crashed": bool(m.crashed[0]),
                      "final_error_m": float(m.final_pos_err[0])},
            "graph": {"success": bool(graph_ok), "crashed": bool(run.summary["crashed"]),
                      "final_error_m": float(err[-1]), "bag": str(run.bag)}}


def point_path(out: Path, controller: str, axis: str, value: float) -> Path:
    return out / controller / axis / f"{value:g}.json"


def _save(out: Path, r: dict) -> None:
    path = point_path(out, r["controller"], r["axis"], r["value"])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(r, indent=1))
    tmp.replace(path)   # a point is on disk whole or not at all


def sweep(out: Path, controllers: list[str], axes: list[str], n: int, jobs: int = 1, progress=print,
          values: dict[str, list[float]] | None = None, window: float = WINDOW, chunk: int = 16,
          seeds: int = 10, scheduler=None) -> list[dict]:
    """Fly every point not on disk yet (or flown with another n), ``chunk`` points of a controller
    per batch run and ``jobs`` runs at a time (processes); -> every point's figures. n: initial
    states per hover point; seeds: start positions per DFBC point. ``values``: axis -> the values
    to fly (default: the axis's own). ``scheduler``: a Dask scheduler address (or
    distributed.Client) to fly the batch runs on that cluster instead of local processes; the
    points are the same either way (each run is deterministic)."""
    import concurrent.futures as cf
    import multiprocessing as mp

    count = {c: seeds if c in DFBC_CONTROLLERS else n for c in controllers}
    todo = [(c, a, v) for c in controllers for a in axes for v in (values or {}).get(a, AXES[a].values)]
    have = {}
    for k in todo:
        if point_path(out, *k).is_file():
            r = json.loads(point_path(out, *k).read_text())
            if r.get("n") == count[k[0]]:
                have[k] = r
    runs = []
    for c in controllers:
        left = [(a, v) for cc, a, v in todo if cc == c and (cc, a, v) not in have]
        runs += [(c, left[i:i + chunk]) for i in range(0, len(left), chunk)]
    n_left = sum(len(keys) for _, keys in runs)
    t0 = time.monotonic()
    flown = 0

    def land(results: list[dict]) -> None:
        nonlocal flown
        for r in results:
            have[(r["controller"], r["axis"], r["value"])] = r
            _save(out, r)
            flown += 1
            progress(f"[{flown}/{n_left}] {r['controller']:15s} {AXES[r['axis']].describe(r['value']):32s} success "
                     f"{100 * r['success']:5.1f}%  crashes {r['crashes']:3d}  ({time.monotonic() - t0:.0f} s in all)")

    if have:
        progress(f"{len(have)} of {len(todo)} points recorded earlier")
    if scheduler is not None and runs:
        from distributed import Client, as_completed

        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        try:
            futs = [client.submit(fly_points, c, keys, count[c], window, pure=False) for c, keys in runs]
            for fut in as_completed(futs):
                land(fut.result())
                fut.release()
        finally:
            if client is not scheduler:
                client.close()
    elif jobs <= 1 or len(runs) <= 1:
        for c, keys in runs:
            land(fly_points(c, keys, count[c], window))
    else:
        with cf.ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
            futs = [pool.submit(fly_points, c, keys, count[c], window) for c, keys in runs]
            for fut in cf.as_completed(futs):
                land(fut.result())
    return [have[k] for k in todo]


def load_points(out: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(out.glob("*/*/*.json"))]


def tolerated(points: list[dict], controller: str, axis: str, threshold: float = 0.9) -> tuple[float, float] | None:
    """The contiguous range of values around the nominal where success >= threshold."""
    a = AXES[axis]
    by_v = {p["value"]: p["success"] for p in points if p["controller"] == controller and p["axis"] == axis}
    vals = sorted(by_v)
    if a.nominal not in by_v or by_v[a.nominal] < threshold:
        return None
    i = vals.index(a.nominal)
    lo = hi = i
    while lo > 0 and by_v[vals[lo - 1]] >= threshold:
        lo -= 1
    while hi < len(vals) - 1 and by_v[vals[hi + 1]] >= threshold:
        hi += 1
    return vals[lo], vals[hi]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="flight-robustness", description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=["sweep", "report", "axes"])
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--axes", default=",".join(AXES))
    ap.add_argument("--n", type=int, default=50, help="initial states per hover point")
    ap.add_argument("--seeds", type=int, default=10, help="start positions per DFBC point (its flights are "
                                                           "deterministic: 1 gives the map, more its spread)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="batch runs at once (processes)")
    ap.add_argument("--chunk", type=int, default=16, help="points per batch run")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:8786); default: local processes")
    ap.add_argument("--out", default="out/robustness", help="where the points go")
    ap.add_argument("--reports", default="out/reports", help="where the report goes (committed: reports)")
    args = ap.parse_args(argv)
    if args.action == "axes":
        for a in AXES.values():
            print(f"{a.name:12s} {a.label} [{a.unit}]: {', '.join(f'{v:g}' for v in a.values)}")
        return 0
    controllers = [c for c in args.controllers.split(",") if c]
    axes = [a for a in args.axes.split(",") if a]
    bad = [c for c in controllers if c not in CONTROLLERS] + [a for a in axes if a not in AXES]
    if bad:
        print(f"flight-robustness: unknown controller(s) or axis(es) {bad}; controllers: {list(CONTROLLERS)}, "
              f"axes: {list(AXES)}", file=sys.stderr)
        return 2
    if args.n < 1 or args.seeds < 1:
        print(f"flight-robustness: --n and --seeds must be >= 1, got {args.n} and {args.seeds}", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        if args.action == "sweep":
            t0 = time.monotonic()
            sweep(out, controllers, axes, args.n, max(1, args.jobs), chunk=max(1, args.chunk), seeds=args.seeds,
                  scheduler=args.scheduler)
            print(f"swept in {time.monotonic() - t0:.0f} s wall")
        from flight_analysis.robustness_report import write_report

        path = write_report(load_points(out), Path(args.reports))
    except KeyboardInterrupt:
        print("flight-robustness: interrupted; finished points are kept, run the same command to go on",
              file=sys.stderr)
        return 130
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
