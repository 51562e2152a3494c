"""Probe: FATROP on the energy-optimal OCP in stage-wise form, side by side with IPOPT (issue 30, item 4).

    .venv/bin/python bench/probe_fatrop.py [--scenario hover_nominal] [--N 100] [--n 3] [--max-iter 100]

Not the dataset path (that is IPOPT, gcnet_training.ocp): this prints what FATROP does with the
same Hermite-Simpson NLP, so the next attempt starts from figures. FATROP needs x_{k+1} - F(x_k, u_k)
gap-closing constraints and stage-local path constraints, so the separated form is re-arranged:
stage state s_k = [x_k (16, scaled), u_k (4), T], stage control w_k = [x_mid, u_mid, x_end, u_end]
(40), dynamics s_{k+1} = [x_end, u_end, T_k] (a copy), the Simpson and Hermite defects as 32 stage
equalities; the fixed terminal states sit on x_end of the last interval (stage N keeps only its
derivative conditions: 12 + 10 equalities would exceed its 21 variables, which FATROP refuses).
The optimum is IPOPT's (same NLP); per draw it prints FATROP from the straight-line guess, FATROP
from IPOPT's own optimum with a small barrier, and IPOPT: return status, iterations, ms, energy.
"""
from __future__ import annotations

import argparse
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

from gcnet_training.dataset import DEFAULT_WALK_STEP, walk_states  # noqa: E402
from gcnet_training.ocp import IT, NS, NU, NX, ROTOR_SCALE, EnergyOptimalOCP  # noqa: E402

NXS = NX + NU + 1        # stage state: x, u, T
NW = 2 * (NX + NU)       # stage control: x_mid, u_mid, x_end, u_end


def staged_nlp(ocp: EnergyOptimalOCP) -> tuple[dict, dict]:
    """The hover OCP in FATROP's stage order; returns (nlp, structure options)."""
    if ocp.scenario.target != "hover":
        raise ValueError("the probe builds the hover target only")
    N, s = ocp.N, ocp._scale
    inv, scl = ca.DM(1.0 / s), ca.DM(s)
    m_ext = ca.SX.sym("m_ext", 3)

    def fs(xs, u):
        return ocp.f(inv * xs, u, m_ext) * scl

    S = [ca.SX.sym(f"s{k}", NXS) for k in range(N + 1)]
    W = [ca.SX.sym(f"w{k}", NW) for k in range(N)]
    z, g, ng, energy = [], [], [], 0.0
    for k in range(N):
        z += [S[k], W[k]]
        xk, uk, Tk = S[k][:NX], S[k][NX:IT], S[k][IT]
        xm, um, xe, ue = W[k][:NX], W[k][NX:IT], W[k][IT:IT + NX], W[k][IT + NX:]
        fk, fm, fe = fs(xk, uk), fs(xm, um), fs(xe, ue)
        h = Tk / N
        g += [S[k + 1] - ca.vertcat(xe, ue, Tk), xe - xk - h / 6 * (fk + 4 * fm + fe),
              xm - 0.5 * (xk + xe) - h / 8 * (fk - fe)]
        ng.append(2 * NX)
        energy = energy + h / 6 * (ca.sumsqr(uk) + 4 * ca.sumsqr(um) + ca.sumsqr(ue))
    z.append(S[N])
    fT = ocp.f(inv * S[N][:NX], S[N][NX:IT], m_ext)
    g += [fT[3:6], fT[9:12], fT[12:16] * ROTOR_SCALE]
    ng.append(10)
    g = ca.vertcat(*g)
    structure = {"structure_detection": "manual", "N": N, "nx": [NXS] * (N + 1), "nu": [NW] * N + [0],
                 "ng": ng, "equality": [True] * g.shape[0]}
    return {"x": ca.vertcat(*z), "p": m_ext, "f": energy, "g": g}, structure


def staged_bounds(ocp: EnergyOptimalOCP) -> tuple[np.ndarray, np.ndarray]:
    """The OCP's bounds in stage order (x_end, u_end unbounded but on the last interval)."""
    N = ocp.N
    lo, hi = ocp._lbx.reshape(2 * N + 1, NS), ocp._ubx.reshape(2 * N + 1, NS)
    LB, UB = [], []
    for k in range(N):
        LB += [lo[2 * k], lo[2 * k + 1][:IT], np.full(NX + NU, -np.inf)]
        UB += [hi[2 * k], hi[2 * k + 1][:IT], np.full(NX + NU, np.inf)]
    last_lo, last_hi = lo[2 * N].copy(), hi[2 * N].copy()
    fixed = last_lo == last_hi
    LB[-1][fixed[:IT]], UB[-1][fixed[:IT]] = last_lo[:IT][fixed[:IT]], last_hi[:IT][fixed[:IT]]
    last_lo[fixed], last_hi[fixed] = -np.inf, np.inf
    return np.concatenate(LB + [last_lo]), np.concatenate(UB + [last_hi])


def to_stages(z: np.ndarray, N: int) -> np.ndarray:
    """Sample layout (2N+1, NS) -> stage vector."""
    zs = z.reshape(2 * N + 1, NS)
    out = []
    for k in range(N):
        out += [zs[2 * k], zs[2 * k + 1][:IT], zs[2 * k + 2][:IT]]
    return np.concatenate(out + [zs[2 * N]])


def from_stages(v: np.ndarray, N: int) -> np.ndarray:
    """Stage vector -> sample layout, flattened."""
    zs, o = np.empty((2 * N + 1, NS)), 0
    for k in range(N):
        zs[2 * k] = v[o:o + NXS]
        zs[2 * k + 1, :IT], zs[2 * k + 1, IT] = v[o + NXS:o + NXS + IT], v[o + IT]
        o += NXS + NW
    zs[2 * N] = v[o:o + NXS]
    return zs.reshape(-1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="hover_nominal")
    ap.add_argument("--N", type=int, default=100)
    ap.add_argument("--n", type=int, default=3, help="draws of the benchmark's walk (shard 0)")
    ap.add_argument("--max-iter", type=int, default=100, help="FATROP iteration limit")
    ap.add_argument("--convexify", default=None, help="casadi's convexify_strategy (regularize, eigen-reflect, ...)")
    a = ap.parse_args()
    ocp = EnergyOptimalOCP(a.scenario, a.N)
    nlp, structure = staged_nlp(ocp)
    base = {**structure, "expand": True, "print_time": False}
    if a.convexify:
        base["convexify_strategy"] = a.convexify
    fat = {"print_level": 0, "tol": 1e-8, "max_iter": a.max_iter}
    t0 = time.perf_counter()
    cold = ca.nlpsol("fatrop_cold", "fatrop", nlp, {**base, "fatrop": fat})
    near = ca.nlpsol("fatrop_near", "fatrop", nlp, {**base, "fatrop": {**fat, "mu_init": 1e-8, "bound_push": 1e-9,
                                                                         "bound_frac": 1e-9}})
    print(f"FATROP probe: {a.scenario}, N={a.N}, stage nx {NXS}, nu {NW}; build {time.perf_counter() - t0:.1f} s; "
          f"FATROP max_iter {a.max_iter}, convexify {a.convexify}")
    lbx, ubx = staged_bounds(ocp)
    s = ocp._scale
    for i, x0 in enumerate(walk_states(ocp.scenario, 12345, 0, a.n, DEFAULT_WALK_STEP)):
        lb, ub = lbx.copy(), ubx.copy()
        lb[:NX] = ub[:NX] = x0[:NX] * s
        t = time.perf_counter()
        ref = ocp.solve(x0)
        t_ipopt = time.perf_counter() - t
        row = [f"draw {i}: IPOPT {ref.status} {ref.iterations} it {t_ipopt * 1e3:.0f} ms E {ref.energy:.6f}"]
        for label, solver, guess in (("FATROP cold", cold, ocp.initial_guess(x0)), ("FATROP from IPOPT's optimum", near, ref.z)):
            t = time.perf_counter()
            r = solver(x0=to_stages(guess, a.N), p=np.zeros(3), lbx=lb, ubx=ub, lbg=0, ubg=0)
            dt = time.perf_counter() - t
            st = solver.stats()
            e = float(ocp._energy_fn(from_stages(np.asarray(r["x"]).reshape(-1), a.N)))
            row.append(f"{label}: status {st['return_status']} {st['iter_count']} it {dt * 1e3:.0f} ms "
                       f"({dt / max(st['iter_count'], 1) * 1e3:.1f} ms/it) E {e:.6f} ({100 * (e - ref.energy) / ref.energy:+.4f} %)")
        print("\n    ".join(row), flush=True)


if __name__ == "__main__":
    main()
