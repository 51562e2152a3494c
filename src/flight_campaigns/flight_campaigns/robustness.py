"""``flight-robustness``: how large a reality gap of each kind each controller survives.

    flight-robustness sweep [--controllers hover_nominal,...] [--axes kw,tau,...] [--n 200] [--seed-sets 3]
    flight-robustness sag [--starts 10]                         # claim 5 as it is: the sag curve
    flight-robustness spot [--controllers ...] [--axes ...]     # graph spot checks of the maps swept
    flight-robustness report [--reports reports]

Each point of a map is one controller flown at one value of one gap axis (``quad_sim.gaps``: the
plant changes, the controller keeps the nominal model); the plant of a point is the one the ROS
plant flies for the same scenario overrides (``BatchPlant.from_overrides``), so graph spot checks
fly the same gap. Per point and seed set: ``n`` independent draws (default verdicts.yaml's
maps.draws, 200) from a generator of the point's own (``point_rng``: fresh for every point and
seed set, the same for the controllers of a kind at a point); the campaign is repeated on
``--seed-sets`` (default maps.seed_sets, 3). Per point: successes k of n (the report gives the
rate with its Wilson interval, pooled over the seed sets, and the sets' spread), the outcome of
every flight (success, crash, saturation-limited, steady offset, no reach: ``outcomes``),
crashes, arrival or lap time and energy.

Controllers and how they are judged:
- ``hover_nominal``, ``hover_adaptive``: the hover G&CNets from ``n`` initial states drawn from
  the ``near`` region of the hover problem's box, judged as ``gcnet-eval`` judges them
  (reach and hold within 0.1 m, 0.1 m/s and 5 deg by WINDOW + 2 s, held to the end).
- ``track_adaptive``: the adaptive waypoint G&CNet on the track (gates, as ``track_gcnet``),
  TRACK_LAPS laps within TRACK_DURATION from ``n`` starts drawn from maps.track_start_box around
  hover at the first corner; success: the laps without a crash.
- ``dfbc_alpha_1.0``, ``dfbc_alpha_1.5``: the DFBC baseline on the track at that alpha from ``n``
  starts drawn from the same box; success: the laps flown without a crash and never 0.5 m off
  the reference.
- ``dfbc_weight`` (not in the default list): the fifth claim's search. The DFBC with the side
  weight plus one gap (WEIGHT_GAPS), flown at every alpha of WEIGHT_ALPHAS; per point, the
  largest alpha that finishes and how the next one fails (which rotor sits at w_max, how long).

Sensing: the hover and track points of the batch axes fly on the true state at the graph's 500 Hz
(the EKF's error at the default noise is ~0.5 mm, ~1 cm/s, ~0.05 deg RMSE in graph flights), and
the adaptive networks get the moment the nominal model does not explain at each state, what an
ideal onboard moment estimator measures, delayed by the graph's estimator's 8 Hz Butterworth
filter (``estimator_lag``; without that lag the adaptive hover network held +30 % inertia in the
batch simulator and oscillated in the graph).
The axes that act through the estimator (mocap latency, sensor noise: ``Axis.estimator``) fly in
the graph's loop with the EKF and the moment estimator (``estimated_loop``), hover controllers
only; their vehicles start at rest at the initial states' positions and yaws, as the EKF starts.
The mocap latency axis has a cliff that is the EKF's, not the controllers': a pose is applied at
the first imu sample at least mocap_apply_delay (estimators.yaml, 20 ms) after its capture, so
from a latency of 20 ms on every pose is too late and the EKF never starts.

Points are written one JSON file each under ``--out`` (default out/robustness); a sweep run again
skips the points it has, so an interrupted sweep goes on where it stopped. Points are flown
``--chunk`` at a time in one batch (each with its own plant), ``--jobs`` batches at once in
worker processes (default: the cores), or on a Dask cluster (``--scheduler``), as the dataset
generation does. Spot checks go to ``<out>/spot`` (their bags to ``<out>/spot_bags``), also
resumable.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from quad_sim.gaps import AXES
from flight_bringup.lifetime import pool_worker_dies_with

from .robustness_flights import (CONTROLLERS, DFBC_CONTROLLERS, HOVER_CONTROLLERS, TRACK_CONTROLLERS,
                                 WEIGHT_ALPHAS, WEIGHT_CONTROLLER, WEIGHT_GAPS, WINDOW, fly_points)
from .robustness_points import load_points, point_path, save_point
from .verdicts import verdicts


def sweep(out: Path, controllers: list[str], axes: list[str], n: int, jobs: int = 1, progress=print,
          values: dict[str, list[float]] | None = None, window: float = WINDOW, chunk: int = 16,
          seeds: int | None = None, scheduler=None, seed_sets: int = 1) -> list[dict]:
    """Fly every point of every seed set (0 .. seed_sets - 1) not on disk yet (or flown with
    another n), ``chunk`` points of a controller per batch run and ``jobs`` runs at a time
    (processes); -> every point's figures, one record per point and seed set. n: draws per point
    (hover: initial states; track: starts); ``seeds``: the track points' draws when they differ
    (default n). ``values``: axis -> the values to fly (default: the axis's own).
    ``scheduler``: a Dask scheduler address (or distributed.Client) to fly the batch runs on that
    cluster instead of local processes; the points are the same either way (each run is
    deterministic)."""
    import concurrent.futures as cf
    import multiprocessing as mp

    def flights_per_point(c: str) -> int:
        if c == WEIGHT_CONTROLLER:
            return len(WEIGHT_ALPHAS)
        return (seeds or n) if c in DFBC_CONTROLLERS or c in TRACK_CONTROLLERS else n

    count = {c: flights_per_point(c) for c in controllers}

    def axis_values(c: str, a: str):
        if c == WEIGHT_CONTROLLER:
            return (values or {}).get(a, WEIGHT_GAPS.get(a, ()))
        if c not in HOVER_CONTROLLERS and AXES[a].estimator:
            return ()   # the track maps fly with perfect sensing only (see the module's docstring)
        return (values or {}).get(a, AXES[a].values)

    todo = [(c, a, v, s) for s in range(seed_sets) for c in controllers for a in axes for v in axis_values(c, a)]
    have = {}
    for k in todo:
        if point_path(out, *k).is_file():
            r = json.loads(point_path(out, *k).read_text())
            if r.get("n") == count[k[0]] and "k" in r:
                have[k] = r
    runs = []
    for s in range(seed_sets):
        for c in controllers:
            for est in (False, True):
                left = [(a, v) for cc, a, v, ss in todo
                        if cc == c and ss == s and (cc, a, v, ss) not in have and AXES[a].estimator == est]
                # a weight point is already 22 flights; estimator-loop vehicles cost ~100x batch ones
                size = 1 if c == WEIGHT_CONTROLLER else min(chunk, 2) if est else chunk
                runs += [(c, left[i:i + size], s) for i in range(0, len(left), size)]
    n_left = sum(len(keys) for _, keys, _ in runs)
    t0 = time.monotonic()
    flown = 0

    def land(results: list[dict]) -> None:
        nonlocal flown
        for r in results:
            have[(r["controller"], r["axis"], r["value"], r["seed_set"])] = r
            save_point(out, r)
            flown += 1
            verdict = r.get("verdict") or f"success {100 * r['success']:5.1f}%  crashes {r['crashes']:3d}"
            progress(f"[{flown}/{n_left}] set {r['seed_set']} {r['controller']:15s} "
                     f"{AXES[r['axis']].describe(r['value']):32s} {verdict}  ({time.monotonic() - t0:.0f} s in all)")

    if have:
        progress(f"{len(have)} of {len(todo)} points recorded earlier")
    if scheduler is not None and runs:
        from distributed import Client, as_completed

        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        try:
            futs = [client.submit(fly_points, c, keys, count[c], window, s, pure=False) for c, keys, s in runs]
            for fut in as_completed(futs):
                land(fut.result())
                fut.release()
        finally:
            if client is not scheduler:
                client.close()
    elif jobs <= 1 or len(runs) <= 1:
        for c, keys, s in runs:
            land(fly_points(c, keys, count[c], window, s))
    else:
        with cf.ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"), initializer=pool_worker_dies_with,
                                    initargs=(os.getpid(),)) as pool:
            futs = [pool.submit(fly_points, c, keys, count[c], window, s) for c, keys, s in runs]
            for fut in cf.as_completed(futs):
                land(fut.result())
    return [have[k] for k in todo]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="flight-robustness", description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=["sweep", "sag", "spot", "report", "axes"])
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--axes", default=",".join(AXES))
    rules = verdicts()
    ap.add_argument("--n", type=int, default=rules.maps.draws,
                    help=f"independent draws per point and seed set (default {rules.maps.draws}, verdicts.yaml)")
    ap.add_argument("--seeds", type=int, default=None, help="draws per track point (DFBC, track network) when "
                                                             "they should differ from --n")
    ap.add_argument("--seed-sets", type=int, default=rules.maps.seed_sets,
                    help=f"seed sets the campaign is repeated on (default {rules.maps.seed_sets})")
    ap.add_argument("--sags", default=None, help="sag: the sags to fly [%%] (comma-separated; default "
                                                  "verdicts.yaml's sag_curve.sag_percent, 0-40 in 1 %% steps)")
    ap.add_argument("--starts", type=int, default=rules.sag_curve.starts,
                    help=f"sag: starts per (sag, alpha) (default {rules.sag_curve.starts})")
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
    bad = [c for c in controllers if c not in (*CONTROLLERS, WEIGHT_CONTROLLER)] + [a for a in axes if a not in AXES]
    if bad:
        print(f"flight-robustness: unknown controller(s) or axis(es) {bad}; controllers: {list(CONTROLLERS)}, "
              f"axes: {list(AXES)}", file=sys.stderr)
        return 2
    if min(args.n, args.seed_sets, args.starts, args.seeds or 1) < 1:
        print(f"flight-robustness: --n, --seeds, --seed-sets and --starts must be >= 1, got {args.n}, {args.seeds}, "
              f"{args.seed_sets} and {args.starts}", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        if args.action == "sweep":
            t0 = time.monotonic()
            sweep(out, controllers, axes, args.n, max(1, args.jobs), chunk=max(1, args.chunk), seeds=args.seeds,
                  scheduler=args.scheduler, seed_sets=args.seed_sets)
            print(f"swept in {time.monotonic() - t0:.0f} s wall")
        if args.action == "sag":
            t0 = time.monotonic()
            from .robustness_sag import sag_sweep

            try:
                sags = None if args.sags is None else [float(v) for v in args.sags.split(",") if v]
            except ValueError:
                print(f"flight-robustness: --sags must be numbers separated by commas, got {args.sags!r}", file=sys.stderr)
                return 2
            sag_sweep(out, args.starts, max(1, args.jobs), sags)
            print(f"sag curve flown in {time.monotonic() - t0:.0f} s wall")
        if args.action == "spot":
            t0 = time.monotonic()
            from .robustness_spot import spot_sweep

            spot_sweep(out, [c for c in controllers if c != WEIGHT_CONTROLLER], axes)
            print(f"spot checks flown in {time.monotonic() - t0:.0f} s wall")
        from .robustness_report import write_report

        from .robustness_spot import load_spots

        from .robustness_sag import load_sag

        path = write_report(load_points(out), Path(args.reports), load_spots(out), load_sag(out))
    except KeyboardInterrupt:
        print("flight-robustness: interrupted; finished points are kept, run the same command to go on",
              file=sys.stderr)
        return 130
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
