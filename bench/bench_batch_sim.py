"""Batch simulator throughput (vehicle-steps/s) for B = 1, 100, 1000 at dt = 1 ms, RK4.

Prints figures only; never a pass/fail verdict. Run: make bench, or
.venv/bin/python bench/bench_batch_sim.py
"""
from __future__ import annotations

import time

import numpy as np

from quad_model import BatchSimulator, hover_command, hover_state, load_params


def main() -> None:
    p = load_params()
    lim = p.limits("hover")
    u = hover_command(p, lim)
    sim = BatchSimulator(p, lim, dt=1e-3)
    rng = np.random.default_rng(0)
    print(f"{'B':>6s} {'steps':>7s} {'wall [s]':>9s} {'vehicle-steps/s':>16s} {'us/step':>8s}")
    for batch, steps in ((1, 2000), (100, 1000), (1000, 300)):
        x0 = np.tile(hover_state(p, position=(0, 0, -2)), (batch, 1))
        x0[:, 12:16] += rng.uniform(-50, 50, (batch, 4))

        def policy(t, x):
            return np.full((x.shape[0], 4), u)

        sim.run(x0, policy, 0.01)  # warm-up
        t0 = time.perf_counter()
        sim.run(x0, policy, steps * 1e-3, record_every=10)
        wall = time.perf_counter() - t0
        print(f"{batch:6d} {steps:7d} {wall:9.3f} {batch * steps / wall:16,.0f} {wall / steps * 1e6:8.1f}")


if __name__ == "__main__":
    main()
