"""Benchmark of the energy-optimal OCP: solves/s with 1 and 2 workers, convergence, accuracy vs 2N.

    .venv/bin/python bench/bench_ocp.py [--scenario hover_nominal] [--N 100] [--n 60] [--sample 10]

Each worker solves one shard's reflected random walk with warm starts, exactly as dataset
generation does. Prints solves/s (after the solver is built; wall clock, and from CPU time what whole cores would
give, which is what matters on a shared machine), the converged fraction, where the
time goes (CasADi function evaluations vs IPOPT's own work, mostly the MUMPS factorizations),
and the relative energy difference of a sample to the same problems at 2N.
Goal of issue 3: >= 15 solves/s on 2 cores, >= 99.5% converged, energies within 0.2% of 2N.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from gcnet_training.dataset import DEFAULT_WALK_STEP, walk_states  # noqa: E402
from gcnet_training.ocp import EnergyOptimalOCP  # noqa: E402
from gcnet_training.scenarios import load_ocp_scenario  # noqa: E402

FN_KEYS = ("t_wall_nlp_f", "t_wall_nlp_g", "t_wall_nlp_grad_f", "t_wall_nlp_jac_g", "t_wall_nlp_hess_l")


def run_walk(args: tuple[str, int, int, int, float]) -> dict:
    """Solve one shard-like walk; return timings and the solutions needed for the accuracy check."""
    scenario, N, shard, n, step = args
    t0 = time.perf_counter()
    ocp = EnergyOptimalOCP(scenario, N)
    ocp.solver(False)
    ocp.solver(True)
    build = time.perf_counter() - t0
    X0 = walk_states(ocp.scenario, 12345, shard, n, step)
    prev, ok, iters, warm_ok, fn_time, solve_time = None, 0, 0, 0, 0.0, 0.0
    kept = []
    t1 = time.perf_counter()
    c1 = time.process_time()
    for x0 in X0:
        sol = ocp.solve(x0, warm_from=prev)
        stats = ocp.solver(sol.warm).stats()
        fn_time += sum(stats.get(k, 0.0) for k in FN_KEYS)
        solve_time += sol.solve_time
        iters += sol.iterations
        if sol.success:
            ok += 1
            warm_ok += int(sol.warm)
            prev = sol
            kept.append((sol.x0, sol.x, sol.u, sol.T, sol.energy))
    wall = time.perf_counter() - t1
    cpu = time.process_time() - c1
    return {"n": n, "ok": ok, "wall": wall, "cpu": cpu, "build": build, "iters": iters, "warm_ok": warm_ok,
            "fn_time": fn_time, "solve_time": solve_time, "kept": kept}


def report(label: str, results: list[dict], wall: float) -> None:
    n = sum(r["n"] for r in results)
    ok = sum(r["ok"] for r in results)
    it = sum(r["iters"] for r in results)
    st = sum(r["solve_time"] for r in results)
    fn = sum(r["fn_time"] for r in results)
    cpu = sum(r["cpu"] for r in results)
    print(f"{label}: {n / wall:6.2f} solves/s wall ({n / cpu * len(results):6.2f} solves/s if each worker had "
          f"a whole core: {cpu / n * 1e3:.0f} ms CPU/solve)   converged {ok}/{n} = {100 * ok / n:.2f}%   "
          f"{st / n * 1e3:.0f} ms wall/solve, {it / n:.1f} iterations/solve, "
          f"warm-start successes {sum(r['warm_ok'] for r in results)}/{n}, "
          f"solver build {np.mean([r['build'] for r in results]):.1f} s")
    print(f"    time in IPOPT calls {st:.1f} s: CasADi function/derivative evaluations {100 * fn / st:.0f}%, "
          f"IPOPT + MUMPS {100 * (st - fn) / st:.0f}%; Python outside IPOPT "
          f"{100 * max(wall * len(results) - st, 0) / (wall * len(results)):.0f}% of worker time")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="hover_nominal")
    ap.add_argument("--N", type=int, default=100)
    ap.add_argument("--n", type=int, default=60, help="solves per worker")
    ap.add_argument("--sample", type=int, default=10, help="solutions re-solved at 2N")
    ap.add_argument("--walk-step", type=float, default=DEFAULT_WALK_STEP, help="random-walk step [box widths]")
    ap.add_argument("--one-worker-only", action="store_true", help="skip the 2-worker run")
    a = ap.parse_args()
    load_ocp_scenario(a.scenario)
    print(f"OCP benchmark: {a.scenario}, N={a.N}, {a.n} warm-started solves per worker, walk step {a.walk_step}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    one = run_walk((a.scenario, a.N, 0, a.n, a.walk_step))
    report("1 worker ", [one], one["wall"])
    two: list[dict] = []
    if not a.one_worker_only:
        with mp.get_context("fork").Pool(2) as pool:
            two = pool.map(run_walk, [(a.scenario, a.N, 1, a.n, a.walk_step), (a.scenario, a.N, 2, a.n, a.walk_step)])
        # wall of the parallel part: the slower worker's solve loop (both start after building)
        report("2 workers", two, max(r["wall"] for r in two))

    kept = one["kept"] + [k for r in two for k in r["kept"]]
    rng = np.random.default_rng(0)
    pick = rng.choice(len(kept), size=min(a.sample, len(kept)), replace=False)
    fine = EnergyOptimalOCP(a.scenario, 2 * a.N)
    rel = []
    for i in pick:
        x0, x, u, T, e = kept[i]
        sol = fine.solve_from_guess(x0, fine.guess_from_trajectory(x, u, T))
        if sol.success:
            rel.append((e - sol.energy) / sol.energy)
    rel = np.array(rel)
    print(f"accuracy: {len(rel)}/{len(pick)} re-solved at N={2 * a.N}; energy(N) - energy(2N): "
          f"median |rel| {100 * np.median(np.abs(rel)):.4f}%, max |rel| {100 * np.max(np.abs(rel)):.4f}%, "
          f"mean {100 * np.mean(rel):+.4f}%")


if __name__ == "__main__":
    main()
