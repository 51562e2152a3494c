"""Probe: why a hover network does or does not hold the target (issue 30, the Crazyflie's networks).

    .venv/bin/python bench/probe_hover_hold.py MODEL.onnx [--fresh FRESH.npz] [--n 200]

Prints, for the model's vehicle:
1. the OCP's first control u(0) from hover displaced by a small step in each state, against the
   network's, as the change of rotor 1's command per step (the OCP's optimum near the target is
   bang-bang: a 2 cm offset moves u(0) by about +-0.5, so a network fit by MSE can only smooth it into
   a finite gain, and how steep it learns that gain decides whether it holds);
2. the largest real parts of the eigenvalues of the network's closed loop linearized at hover;
3. flights from the first ``--n`` states of ``--fresh`` (a ``gcnet-make`` fresh.npz, or the model's
   own box draws when absent, unsolved: a few may have no solution and crash) for 8 s: over their
   last 2 s, the median of each flight's largest position, speed and attitude errors, what the
   reach-and-hold criterion (``gcnet_training.evaluate``'s tolerances, printed beside them) judges.
Figures only; nothing is decided or written.
"""
from __future__ import annotations

import argparse

import numpy as np

from gcnet_controller.policy import GcnetPolicy
from gcnet_training.evaluate import ANG_TOL, CRASH_RULES, POS_TOL, VEL_TOL, _wrap
from gcnet_training.ocp import EnergyOptimalOCP
from gcnet_training.scenarios import load_ocp_scenario
from quad_model import BatchSimulator, hover_rpm, load_params
from quad_model.dynamics import state_derivative
from quad_model.state import STATE_NAMES

#: the displacement of each state (m, m/s, rad, rad/s, rpm)
STEPS = np.array([0.02] * 3 + [0.02] * 3 + [0.01] * 3 + [0.02] * 3 + [20.0] * 4)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model")
    ap.add_argument("--fresh", default=None)
    ap.add_argument("--n", type=int, default=200)
    args = ap.parse_args()
    pol = GcnetPolicy.load(args.model)
    vehicle = pol.vehicle[0]
    p = load_params(vehicle=vehicle)
    scen = load_ocp_scenario(pol.metadata["scenario"], vehicle=vehicle)
    lim = scen.limits
    x0 = np.zeros(16)
    x0[12:] = hover_rpm(p)

    def net(x):
        return np.asarray(pol(np.atleast_2d(x)), dtype=float)

    ocp = EnergyOptimalOCP(scen, N=100)
    print(f"{args.model} ({vehicle}): change of rotor 1's command u1 for a step in each state at hover")
    print(f"{'state':>6} {'step':>6} {'OCP u(0)':>9} {'network':>9}")
    for i, name in enumerate(STATE_NAMES[:16]):
        up, dn = x0.copy(), x0.copy()
        up[i] += STEPS[i]
        dn[i] -= STEPS[i]
        su, sd = ocp.solve(up), ocp.solve(dn)
        d_ocp = (su.u[0][0] - sd.u[0][0]) / 2 if su.success and sd.success else float("nan")
        d_net = (net(up)[0, 0] - net(dn)[0, 0]) / 2
        print(f"{name:>6} {STEPS[i]:6g} {d_ocp:9.4f} {d_net:9.4f}")

    J = np.zeros((16, 16))
    for i in range(16):
        e = np.zeros(16)
        e[i] = STEPS[i] * 0.1
        J[:, i] = (state_derivative((x0 + e)[None], net(x0 + e), p, lim)[0]
                   - state_derivative((x0 - e)[None], net(x0 - e), p, lim)[0]) / (2 * e[i])
    ev = np.linalg.eigvals(J)
    print("closed loop linearized at hover, largest real parts:", np.round(ev[np.argsort(-ev.real)][:4], 3))

    if args.fresh:
        with np.load(args.fresh) as z:
            starts = z["x0"][z["success"].astype(bool)][:args.n]
    else:
        starts = scen.sample_uniform(np.random.default_rng(0), args.n)
    sim = BatchSimulator(p, pol.limits, dt=1e-3, crash_rules=CRASH_RULES)
    res = sim.run(starts[:, :16], lambda t, x: net(x), 8.0, record_every=20)
    last = res.x[-100:]                                          # the last 2 s (a sample each 20 ms)
    ok = ~res.crashed
    pos = np.linalg.norm(last[..., 0:3], axis=-1).max(0)[ok]
    vel = np.linalg.norm(last[..., 3:6], axis=-1).max(0)[ok]
    ang = np.degrees(np.abs(_wrap(last[..., 6:9])).max(0)[ok])
    print(f"{len(starts)} flights, {int(res.crashed.sum())} crashed; over the last 2 s, medians of the largest: "
          f"position {np.median(pos):.3f} m, speed {np.median(vel):.3f} m/s, roll/pitch/yaw "
          f"{', '.join(f'{a:.1f}' for a in np.median(ang, axis=0))} deg (hold: within {POS_TOL} m, {VEL_TOL} m/s, "
          f"{np.degrees(ANG_TOL):.0f} deg)")


if __name__ == "__main__":
    main()
