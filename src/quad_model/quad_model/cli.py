"""``bebop_batch_sim``: fly a batch of Bebops at hover trim and print a summary.

The open-loop trim command holds the ideal vehicle still; the disturbed vehicles (external
moments, an added weight) show how quickly an uncorrected reality gap ends a flight.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from .batch_sim import BatchSimulator, Disturbance
from .params import load_params
from .trim import hover_command, hover_rpm, hover_state


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bebop_batch_sim", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0, help="flight time [s]")
    ap.add_argument("--limits", default="hover", help="rotor limit set in bebop.yaml")
    ap.add_argument("--dt", type=float, default=1e-3, help="integration step [s]")
    ap.add_argument("--params", default=None, help="parameter YAML (default: the project's)")
    args = ap.parse_args(argv)

    p = load_params(args.params)
    lim = p.limits(args.limits)
    u_h = hover_command(p, lim)
    cases = [("ideal trim", np.zeros(3), 1.0),
             ("Mx_ext = +0.01 N m", np.array([0.01, 0.0, 0.0]), 1.0),
             ("My_ext = -0.02 N m", np.array([0.0, -0.02, 0.0]), 1.0),
             ("side weight (-0.06 N m, +40 g)", np.array([-0.06, 0.0, 0.0]), p.mass / (p.mass + 0.04))]
    x0 = np.tile(hover_state(p, position=(0.0, 0.0, -1.5)), (len(cases), 1))
    dist = Disturbance(moment=np.array([c[1] for c in cases]),
                       force_scale=np.array([c[2] for c in cases]))
    sim = BatchSimulator(p, lim, dt=args.dt)
    t0 = time.perf_counter()
    res = sim.run(x0, lambda t, x: np.full((x.shape[0], 4), u_h), args.duration, disturbance=dist,
                  stop_when_all_crashed=False)
    wall = time.perf_counter() - t0

    print(f"Bebop batch simulation: {len(cases)} vehicles, {args.duration:.1f} s, dt = {args.dt * 1e3:.1f} ms, RK4")
    print(f"hover trim: {hover_rpm(p):.1f} rpm, u = {u_h:.4f} (limits {lim.w_min:.0f}..{lim.w_max:.0f} rpm)")
    print(f"{'case':34s} {'result':>16s} {'flown [s]':>9s} {'drift [m]':>9s} {'energy':>8s}")
    for i, (name, _, _) in enumerate(cases):
        flown = res.crash_time[i] if res.crashed[i] else args.duration
        drift = float(np.linalg.norm(res.final_state[i, :3] - x0[i, :3]))
        status = f"crash ({res.crash_reason[i]})" if res.crashed[i] else "flying"
        print(f"{name:34s} {status:>16s} {flown:9.2f} {drift:9.3f} {res.energy[i]:8.3f}")
    steps = len(cases) * int(round(args.duration / args.dt))
    print(f"wall time {wall:.2f} s ({steps / wall:,.0f} vehicle-steps/s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
