"""The DFBC's batch policy: the per-vehicle loop (one DfbcController.step per vehicle,
controller.LoopPolicy) and the vectorized BatchDfbc (controller.BatchPolicy) side by side in one
run, cost per vehicle per control tick, for B = 1, 100, 1000.

Both policies see the same (B, 16) states (track starts around the plan's first corner, mixed
alphas 1.0..1.5) at successive control ticks; the simulator is left out, so the figures are the
controller's alone. The B = 1 row is also what a batch of one would cost the graph's node, which
keeps the scalar DfbcController.step.

Prints figures only; never a pass/fail verdict. Only same-run ratios compare (other jobs share
this machine's cores). Run: .venv/bin/python bench/bench_batch_dfbc.py [--sizes 1,100,1000]
"""
from __future__ import annotations

import argparse
import copy
import time

import numpy as np

from quad_model import load_params
from quad_model.trim import hover_state

from dfbc_indi.controller import ROTOR_LIMITS, BatchPolicy, DfbcController, DfbcSetup, LoopPolicy
from dfbc_indi.indi import IndiTracker

#: per B: (ticks for the loop, ticks for the batch), ~1 s a measurement
TICKS = {1: (2000, 2000), 100: (40, 400), 1000: (6, 100)}


def _controllers(plan, p, lim, gains, alphas):
    """One DfbcController per vehicle; vehicles of one alpha share its reference table (a copy
    with its own tracker: building 1000 tables would cost ~3 GB and minutes)."""
    first = {}
    out = []
    for a in alphas:
        if a not in first:
            first[a] = DfbcController(plan, p, lim, gains, a, t0=0.0)
            out.append(first[a])
            continue
        c = copy.copy(first[a])
        c.tracker = IndiTracker(p, lim, gains)
        out.append(c)
    return out


def _cost(policy, x: np.ndarray, ticks: int, dt: float) -> float:
    """Seconds per vehicle per tick over ``ticks`` calls (after 3 warm-up calls)."""
    for k in range(3):
        policy(k * dt, x)
    t0 = time.perf_counter()
    for k in range(3, 3 + ticks):
        policy(k * dt, x)
    return (time.perf_counter() - t0) / ticks / len(x)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,100,1000")
    args = ap.parse_args(argv)
    setup = DfbcSetup.load()
    plan = setup.plan()
    p = load_params()
    lim = p.limits(ROTOR_LIMITS)
    dt = setup.gains.control_period
    rng = np.random.default_rng(0)
    print(f"{'B':>6} {'loop us/veh/tick':>17} {'batch us/veh/tick':>18} {'ratio':>7} {'max|du|':>9}")
    for B in [int(s) for s in args.sizes.split(",")]:
        alphas = [1.0 + 0.1 * (b % 6) for b in range(B)]
        x = np.tile(hover_state(p, np.asarray(plan.waypoints[0], float), float(plan.yaws[0])), (B, 1))
        x = x + rng.uniform(-1, 1, (B, 16)) * np.r_[[0.2] * 3, [0.3] * 3, [0.1] * 3, [0.3] * 3, [300.0] * 4]
        n_loop, n_batch = TICKS.get(B, (max(2, 4000 // B), max(20, 40000 // B)))
        loop = LoopPolicy(_controllers(plan, p, lim, setup.gains, alphas), p)
        batch = BatchPolicy(_controllers(plan, p, lim, setup.gains, alphas), p)
        same_l, same_b = loop(0.0, x), batch(0.0, x)
        c_loop = _cost(loop, x, n_loop, dt)
        c_batch = _cost(batch, x, n_batch, dt)
        print(f"{B:>6} {c_loop * 1e6:>17.1f} {c_batch * 1e6:>18.2f} {c_loop / c_batch:>6.1f}x "
              f"{np.max(np.abs(same_l - same_b)):>9.1e}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
