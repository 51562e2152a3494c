"""Batch simulator throughput (vehicle-steps/s), numpy loop and compiled loop side by side in one
run, for B = 1, 100, 1000, 10000 at dt = 1 ms, RK4, a hover-trim policy at the graph's 500 Hz.

The compiled loop is shown on one thread (its default: sweeps run a process per core) and on
every core of this process. ``--sweep`` also flies representative robustness-sweep batches
(``flight_campaigns.robustness_flights.fly_points``: hover, DFBC and track points of the thrust
coefficient axis) with FLIGHT_BATCH_SIM=numpy and =compiled, one after the other.

Prints figures only; never a pass/fail verdict. Only same-run ratios compare (this machine's
speed drifts between days, and other jobs share its cores). Run: make bench, or
.venv/bin/python bench/bench_batch_sim.py [--sweep] [--sizes 1,100,1000,10000]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from quad_model import BatchSimulator, hover_command, hover_state, load_params

#: B -> steps flown per measurement (numpy's cost sets them: ~1-3 s a row)
STEPS = {1: 2000, 100: 1000, 1000: 300, 10000: 100}


def _rate(sim: BatchSimulator, x0: np.ndarray, policy, steps: int) -> float:
    sim.run(x0, policy, 0.01, control_period=2e-3)          # warm-up (and the kernel's build)
    t0 = time.perf_counter()
    sim.run(x0, policy, steps * 1e-3, control_period=2e-3, record_every=10)
    return len(x0) * steps / (time.perf_counter() - t0)


def plant_table(sizes: list[int]) -> None:
    p = load_params()
    lim = p.limits("hover")
    u = hover_command(p, lim)
    rng = np.random.default_rng(0)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    sims = {"numpy": BatchSimulator(p, lim, backend="numpy"),
            "compiled 1 thread": BatchSimulator(p, lim, backend="compiled", threads=1),
            f"compiled {cores} threads": BatchSimulator(p, lim, backend="compiled", threads=cores)}
    print(f"vehicle-steps/s (RK4, dt 1 ms, policy at 500 Hz), {cores} core(s) for this process")
    print(f"{'B':>6s} {'steps':>6s} " + " ".join(f"{k:>20s}" for k in sims) + f" {'ratio 1 thr':>12s} {'ratio all':>10s}")

    def policy(t, x):
        return np.full((x.shape[0], 4), u)

    for batch in sizes:
        steps = STEPS.get(batch, max(100, 1_000_000 // batch))
        x0 = np.tile(hover_state(p, position=(0, 0, -2)), (batch, 1))
        x0[:, 12:16] += rng.uniform(-50, 50, (batch, 4))
        rates = [_rate(sim, x0, policy, steps) for sim in sims.values()]
        print(f"{batch:6d} {steps:6d} " + " ".join(f"{r:20,.0f}" for r in rates)
              + f" {rates[1] / rates[0]:11.1f}x {rates[2] / rates[0]:9.1f}x")


def sweep_batches() -> None:
    """Robustness-sweep batches as the sweep flies them, numpy then compiled (same run)."""
    from flight_campaigns.robustness_flights import fly_points

    cases = (("hover_nominal", [("kw", v) for v in (-10, 0, 10, 20)], 100),
             ("dfbc_alpha_1.0", [("kw", -10)], 5),
             ("track_adaptive", [("kw", -10)], 5))
    print("\nrobustness-sweep batches (fly_points), wall [s]")
    print(f"{'controller':16s} {'points x n':>10s} {'numpy':>8s} {'compiled':>9s} {'ratio':>6s}  same figures")
    before = os.environ.get("FLIGHT_BATCH_SIM")
    try:
        for controller, keys, n in cases:
            walls, figs = [], []
            for backend in ("numpy", "compiled"):
                os.environ["FLIGHT_BATCH_SIM"] = backend
                t0 = time.perf_counter()
                pts = fly_points(controller, keys, n)
                walls.append(time.perf_counter() - t0)
                figs.append([(q["success"], q["crashes"], q["energy_median"]) for q in pts])
            same = "yes" if figs[0] == figs[1] else f"no: {figs[0]} vs {figs[1]}"
            print(f"{controller:16s} {f'{len(keys)} x {n}':>10s} {walls[0]:8.1f} {walls[1]:9.1f} "
                  f"{walls[0] / walls[1]:5.1f}x  {same}")
    finally:
        if before is None:
            os.environ.pop("FLIGHT_BATCH_SIM", None)
        else:
            os.environ["FLIGHT_BATCH_SIM"] = before


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,100,1000,10000", help="batch sizes, comma-separated")
    ap.add_argument("--sweep", action="store_true", help="also fly robustness-sweep batches both ways (~1 min)")
    args = ap.parse_args()
    try:
        sizes = [int(s) for s in args.sizes.split(",") if s]
    except ValueError:
        ap.error(f"--sizes must be comma-separated integers, got {args.sizes!r}")
    if any(b < 1 for b in sizes):
        ap.error(f"--sizes must be positive, got {args.sizes!r}")
    plant_table(sizes)
    if args.sweep:
        sweep_batches()


if __name__ == "__main__":
    main()
