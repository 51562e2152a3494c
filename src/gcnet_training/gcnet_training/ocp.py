"""Energy-optimal control problem of SPEC section 2, Hermite-Simpson collocation, CasADi + IPOPT.

minimize E = integral_0^T ||u||^2 dt over u(t) in [0, 1]^4 and free T, from x0 to the target set,
with |phi|, |theta| <= max_tilt at every node and midpoint.

The symbolic dynamics are not written here: they come from ``quad_model.dynamics.rhs_components``
(the one copy of the equations) called on CasADi symbols. Formulation choices are the measured
ones of FINDINGS.md: separated Hermite-Simpson form (node and midpoint states are decision
variables), rotor speeds scaled by 1e-4 inside the decision vector, fully expanded (SX) graph,
tol 1e-8, a straight-line initial guess, and warm starts with multipliers from a neighbouring
solution. One :class:`EnergyOptimalOCP` (a cold and a warm IPOPT instance on the same NLP)
serves every initial state of its (scenario, N); the initial state is fixed through the bounds
and M_ext is an NLP parameter.

Decision vector: the 2N+1 samples node0, mid0, node1, ..., nodeN, each [scaled state(16), u(4), T].
T [s] is carried by every sample with equality constraints between neighbours instead of being
one variable: one shared T is a dense column of the constraint Jacobian (every defect depends on
it), which costs MUMPS fill-in; carried along, the KKT matrix stays banded (measured: ~35% less
CPU per solve, identical solutions).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np

from quad_model import VehicleParams, hover_rpm
from quad_model.dynamics import rhs_components
from quad_model.params import RotorLimits
from quad_model.state import NX

from .ocp_settings import DEFAULT_N
from .scenarios import OcpScenario, load_ocp_scenario

CASADI_OPS = SimpleNamespace(sin=ca.sin, cos=ca.cos, tan=ca.tan)
# rotor speeds ~1e4 rpm: scaled to ~1 inside the NLP (unscaled: 4x the iterations, FINDINGS.md)
ROTOR_SCALE = 1e-4
NU = 4
NS = NX + NU + 1  # entries per collocation sample in the decision vector: state, u, T
IT = NX + NU      # index of T within a sample
SUCCESS_STATUSES = ("Solve_Succeeded",)
DEFAULT_T_BOUNDS = (0.05, 30.0)  # s
DEFAULT_MAX_VIOLATION = 1e-6     # largest constraint or bound violation of an accepted solution

# mu_strategy adaptive: ~2x fewer iterations in the tail of cold solves; MUMPS scaling off:
# ~40% less time per iteration on these well-scaled KKT systems (both measured, see bench/)
BASE_IPOPT_OPTIONS: dict[str, Any] = {"tol": 1e-8, "max_iter": 1000, "print_level": 0, "sb": "yes",
                                      "linear_solver": "mumps", "mu_strategy": "adaptive",
                                      "mumps_scaling": 0, "mumps_permuting_scaling": 0}
# FINDINGS.md's warm-start recipe; with mu_strategy adaptive IPOPT's mu oracle sets the first
# barrier parameter itself, so mu_init is kept for the record but changes nothing (measured)
WARM_IPOPT_OPTIONS: dict[str, Any] = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
                                      "warm_start_bound_frac": 1e-9, "warm_start_slack_bound_push": 1e-9,
                                      "warm_start_slack_bound_frac": 1e-9, "warm_start_mult_bound_push": 1e-9,
                                      "mu_init": 1e-4}


def symbolic_dynamics(p: VehicleParams, lim: RotorLimits) -> ca.Function:
    """CasADi Function f(x (16,) rpm units, u (4,), m_ext (3,) N m) -> dx/dt (16,), from quad_model."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    m = ca.SX.sym("m_ext", 3)
    d = rhs_components([x[i] for i in range(NX)], [u[i] for i in range(NU)], p, lim,
                       [m[i] for i in range(3)], 1.0, CASADI_OPS)
    return ca.Function("f", [x, u, m], [ca.vertcat(*d)], ["x", "u", "m_ext"], ["xdot"])


def _scale_vector() -> np.ndarray:
    s = np.ones(NX)
    s[12:16] = ROTOR_SCALE
    return s


@dataclass
class OCPSolution:
    """One solved (or failed) problem. Arrays hold the 2N+1 node and midpoint samples.

    t (2N+1,) [s]; x (2N+1, nx) physical units (rpm; adaptive: constant M_ext appended);
    u (2N+1, 4) in [0, 1]; T [s]; energy = Simpson integral of ||u||^2 [s].
    """

    x0: np.ndarray
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    T: float
    energy: float
    success: bool
    status: str
    iterations: int
    solve_time: float
    warm: bool
    max_violation: float
    z: np.ndarray = field(repr=False)
    lam_x: np.ndarray = field(repr=False)
    lam_g: np.ndarray = field(repr=False)


class EnergyOptimalOCP:
    """Minimum-energy, free-time OCP of one scenario with N Hermite-Simpson intervals."""

    def __init__(self, scenario: OcpScenario | str, N: int = DEFAULT_N, params: VehicleParams | None = None,
                 T_bounds: tuple[float, float] = DEFAULT_T_BOUNDS,
                 max_violation: float = DEFAULT_MAX_VIOLATION) -> None:
        if isinstance(scenario, str):
            scenario = load_ocp_scenario(scenario)
        if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 2:
            raise ValueError(f"N (number of collocation intervals) must be an integer >= 2, got {N!r}")
        if not 0.0 < T_bounds[0] < T_bounds[1]:
            raise ValueError(f"T_bounds must satisfy 0 < low < high, got {T_bounds}")
        self.scenario = scenario
        self.N = int(N)
        self.params = params if params is not None else scenario.params
        self.lim = scenario.limits
        self.T_bounds = (float(T_bounds[0]), float(T_bounds[1]))
        self.max_violation = max_violation
        self.f = symbolic_dynamics(self.params, self.lim)
        self._scale = _scale_vector()
        self._build()
        self._solvers: dict[bool, ca.Function] = {}

    # ---------------------------------------------------------------- construction
    def _build(self) -> None:
        N, s = self.N, self._scale
        nz = (2 * N + 1) * NS
        z = ca.SX.sym("z", nz)
        m_ext = ca.SX.sym("m_ext", 3)
        inv = ca.DM(1.0 / s)
        scl = ca.DM(s)

        def sample(j):
            return z[j * NS:j * NS + NX], z[j * NS + NX:j * NS + IT], z[j * NS + IT]

        def fs(xs, u):  # dynamics on the scaled state
            return self.f(inv * xs, u, m_ext) * scl

        g, energy = [], 0.0
        xk, uk, Tk = sample(0)
        fk = fs(xk, uk)
        Lk = ca.sumsqr(uk)
        for k in range(N):
            xm, um, Tm = sample(2 * k + 1)
            xn, un, Tn = sample(2 * k + 2)
            fm, fn = fs(xm, um), fs(xn, un)
            Ln = ca.sumsqr(un)
            h = Tk / N
            g.append(xn - xk - h / 6.0 * (fk + 4.0 * fm + fn))
            g.append(xm - 0.5 * (xk + xn) - h / 8.0 * (fk - fn))
            g.append(ca.vertcat(Tm - Tk, Tn - Tk))
            energy = energy + h / 6.0 * (Lk + 4.0 * ca.sumsqr(um) + Ln)
            xk, uk, Tk, fk, Lk = xn, un, Tn, fn, Ln
        n_dyn = 2 * N * (NX + 1)
        # terminal derivative conditions, in physical units
        fT = self.f(inv * xk, uk, m_ext)
        if self.scenario.target == "hover":
            g.append(fT[3:6])
            g.append(fT[9:12])
            g.append(fT[12:16] * ROTOR_SCALE)
        else:
            psi_t = self.scenario.target_psi
            g.append(fT[9:12])
            # velocity along the heading: vx sin(psi) - vy cos(psi) = 0 (with vx >= min_vx by bounds)
            g.append(xk[3] * math.sin(psi_t) - xk[4] * math.cos(psi_t))
        g = ca.vertcat(*g)
        self.n_g = g.shape[0]
        self.n_z = nz
        self.n_dyn = n_dyn
        self._nlp = {"x": z, "p": m_ext, "f": energy, "g": g}
        self._energy_fn = ca.Function("energy", [z], [energy])

        lbx = np.full(nz, -np.inf)
        ubx = np.full(nz, np.inf)
        S = lbx.reshape(2 * N + 1, NS), ubx.reshape(2 * N + 1, NS)
        tilt = self.scenario.max_tilt
        S[0][:, 6:8] = -tilt
        S[1][:, 6:8] = tilt
        S[0][:, NX:IT] = 0.0
        S[1][:, NX:IT] = 1.0
        # rotors cannot leave [w_min, w_max] in the continuous model; a loose box keeps IPOPT there
        S[0][:, 12:16] = 0.5 * self.lim.w_min * ROTOR_SCALE
        S[1][:, 12:16] = 1.5 * self.lim.w_max * ROTOR_SCALE
        S[0][:, IT], S[1][:, IT] = self.T_bounds
        last_lo, last_hi = S[0][-1], S[1][-1]
        if self.scenario.target == "hover":
            for i in range(12):
                last_lo[i] = last_hi[i] = 0.0
        else:
            for i in (0, 1, 2, 5, 9, 10, 11):
                last_lo[i] = last_hi[i] = 0.0
            last_lo[8] = last_hi[8] = self.scenario.target_psi
            last_lo[3] = self.scenario.target_min_vx   # velocities are not scaled
        self._lbx, self._ubx = lbx, ubx
        self._lbg = np.zeros(self.n_g)
        self._ubg = np.zeros(self.n_g)

    def solver(self, warm: bool) -> ca.Function:
        """The IPOPT instance (cold or warm-start options), built on first use."""
        if warm not in self._solvers:
            opts = dict(BASE_IPOPT_OPTIONS)
            if warm:
                opts.update(WARM_IPOPT_OPTIONS)
            self._solvers[warm] = ca.nlpsol("ocp", "ipopt", self._nlp,
                                            {"ipopt": opts, "print_time": False, "expand": True})
        return self._solvers[warm]

    @property
    def options(self) -> dict[str, Any]:
        """Everything that defines the solves (for a dataset manifest)."""
        return self.describe_options(self.scenario, self.N, self.T_bounds, self.max_violation)

    @staticmethod
    def describe_options(scenario: OcpScenario, N: int, T_bounds: tuple[float, float] = DEFAULT_T_BOUNDS,
                         max_violation: float = DEFAULT_MAX_VIOLATION) -> dict[str, Any]:
        """The options an OCP of (scenario, N) would use, without building it."""
        return {"N": int(N), "transcription": "hermite-simpson-separated, T carried per sample", "rotor_scale": ROTOR_SCALE,
                "T_bounds": list(T_bounds), "max_tilt": scenario.max_tilt,
                "ipopt": dict(BASE_IPOPT_OPTIONS), "ipopt_warm": dict(WARM_IPOPT_OPTIONS),
                "warm_start": "previous successful solution of the shard's walk, with multipliers; "
                              "cold straight-line retry on failure",
                "success_statuses": list(SUCCESS_STATUSES), "max_violation": max_violation}

    # ---------------------------------------------------------------- solving
    def _split(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.shape != (self.scenario.nx,):
            raise ValueError(f"initial state of scenario {self.scenario.name!r} must have "
                             f"{self.scenario.nx} entries, got {x0.shape}")
        if not np.all(np.isfinite(x0)):
            raise ValueError("initial state must be finite")
        return x0[:NX], (x0[NX:NX + 3] if self.scenario.adaptive else np.zeros(3))

    def target_state(self, x0: np.ndarray) -> np.ndarray:
        """(16,) a point of the target set used by the straight-line guess."""
        xt = np.zeros(NX)
        xt[12:16] = hover_rpm(self.params)
        if self.scenario.target == "waypoint":
            speed = max(1.0, float(np.linalg.norm(x0[3:6])))
            psi = self.scenario.target_psi
            xt[3], xt[4], xt[8] = speed * math.cos(psi), speed * math.sin(psi), psi
        return xt

    def T_guess(self, x0: np.ndarray) -> float:
        """A free-time guess [s] from the distance to the target (about 1.3 m/s average speed)."""
        return float(np.clip(1.0 + np.linalg.norm(x0[0:3]) / 1.3, *self.T_bounds))

    def initial_guess(self, x0: np.ndarray) -> np.ndarray:
        """Straight line in state from x0 to the target, hover command, distance-based T."""
        xs0, _ = self._split(x0)
        xt = self.target_state(xs0)
        a = np.linspace(0.0, 1.0, 2 * self.N + 1)[:, None]
        traj = (1.0 - a) * xs0 + a * xt
        zs = np.empty((2 * self.N + 1, NS))
        zs[:, :NX] = traj * self._scale
        zs[:, NX:IT] = self.lim.to_u(hover_rpm(self.params))
        zs[:, IT] = self.T_guess(xs0)
        return zs.reshape(-1)

    def guess_from_trajectory(self, x: np.ndarray, u: np.ndarray, T: float) -> np.ndarray:
        """Decision vector interpolated from a solution on another grid (x (K, >=16), u (K, 4)).

        Used to re-solve a stored trajectory at a finer N in the same local optimum.
        """
        x = np.asarray(x, float)[:, :NX]
        u = np.asarray(u, float)
        a_old = np.linspace(0.0, 1.0, x.shape[0])
        a_new = np.linspace(0.0, 1.0, 2 * self.N + 1)
        zs = np.empty((2 * self.N + 1, NS))
        for i in range(NX):
            zs[:, i] = np.interp(a_new, a_old, x[:, i]) * self._scale[i]
        for i in range(NU):
            zs[:, NX + i] = np.interp(a_new, a_old, u[:, i])
        zs[:, IT] = float(T)
        return zs.reshape(-1)

    def solve_from_guess(self, x0: np.ndarray, z_guess: np.ndarray) -> OCPSolution:
        """Solve from x0 starting at a given decision vector (no multipliers, cold options)."""
        xs0, m_ext = self._split(x0)
        return self._solve(xs0, m_ext, z_guess, None, None, warm=False)

    def solve(self, x0: np.ndarray, warm_from: OCPSolution | None = None,
              fallback_cold: bool = True) -> OCPSolution:
        """Solve from initial state x0 (nx,); warm start from a neighbour's solution if given.

        A failed warm start is retried from the straight-line guess (``fallback_cold``).
        """
        xs0, m_ext = self._split(x0)
        if warm_from is not None:
            sol = self._solve(xs0, m_ext, warm_from.z, warm_from.lam_x, warm_from.lam_g, warm=True)
            if sol.success or not fallback_cold:
                return sol
            t_warm = sol.solve_time
            sol = self._solve(xs0, m_ext, self.initial_guess(x0), None, None, warm=False)
            sol.solve_time += t_warm
            return sol
        return self._solve(xs0, m_ext, self.initial_guess(x0), None, None, warm=False)

    def _solve(self, xs0, m_ext, z0, lam_x0, lam_g0, warm: bool) -> OCPSolution:
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        lbx[:NX] = ubx[:NX] = xs0 * self._scale
        z0 = np.array(z0, dtype=float)
        z0[:NX] = xs0 * self._scale
        args = {"x0": z0, "p": m_ext, "lbx": lbx, "ubx": ubx, "lbg": self._lbg, "ubg": self._ubg}
        if warm:
            args["lam_x0"] = lam_x0
            args["lam_g0"] = lam_g0
        solver = self.solver(warm)
        t0 = time.perf_counter()
        res = solver(**args)
        dt = time.perf_counter() - t0
        stats = solver.stats()
        z = np.asarray(res["x"]).reshape(-1)
        g = np.asarray(res["g"]).reshape(-1)
        viol = float(max(np.max(np.abs(g), initial=0.0),
                         np.max(np.maximum(lbx - z, 0.0)), np.max(np.maximum(z - ubx, 0.0))))
        status = str(stats.get("return_status", "unknown"))
        ok = status in SUCCESS_STATUSES and viol <= self.max_violation and bool(np.all(np.isfinite(z)))
        return self._unpack(xs0, m_ext, z, np.asarray(res["lam_x"]).reshape(-1),
                            np.asarray(res["lam_g"]).reshape(-1), ok, status,
                            int(stats.get("iter_count", -1)), dt, warm, viol)

    def _unpack(self, xs0, m_ext, z, lam_x, lam_g, ok, status, iters, dt, warm, viol) -> OCPSolution:
        N = self.N
        zs = z.reshape(2 * N + 1, NS)
        T = float(zs[0, IT])
        x = zs[:, :NX] / self._scale
        if self.scenario.adaptive:
            x = np.concatenate([x, np.broadcast_to(m_ext, (2 * N + 1, 3))], axis=1)
            x0 = np.concatenate([xs0, m_ext])
        else:
            x0 = xs0.copy()
        # IPOPT relaxes bounds by ~1e-8 (bound_relax_factor); commands are stored inside [0, 1]
        u = np.clip(zs[:, NX:IT], 0.0, 1.0)
        t = np.linspace(0.0, T, 2 * N + 1)
        energy = float(self._energy_fn(z))
        return OCPSolution(x0=x0, t=t, x=x, u=u, T=T, energy=energy, success=ok, status=status,
                           iterations=iters, solve_time=dt, warm=warm, max_violation=viol,
                           z=z, lam_x=lam_x, lam_g=lam_g)

    # ---------------------------------------------------------------- checks
    def terminal_residual(self, x_final: np.ndarray, u_final: np.ndarray) -> np.ndarray:
        """Residuals of the target conditions at T (physical units; 0 on the target set).

        x_final (nx,), u_final (4,). Hover: p, v, angles, Omega, dv/dt, dOmega/dt, dw/dt (in rpm/s
        scaled by 1e-4). Waypoint: x, y, z, vz, Omega, psi - psi_t, dOmega/dt, heading condition,
        and min(vx - min_vx, 0).
        """
        xs, m_ext = self._split(x_final)
        d = np.asarray(self.f(xs, np.asarray(u_final, float), m_ext)).reshape(-1)
        if self.scenario.target == "hover":
            return np.concatenate([xs[0:12], d[3:6], d[9:12], d[12:16] * ROTOR_SCALE])
        psi_t = self.scenario.target_psi
        return np.concatenate([xs[[0, 1, 2, 5, 9, 10, 11]], [xs[8] - psi_t], d[9:12],
                               [xs[3] * math.sin(psi_t) - xs[4] * math.cos(psi_t),
                                min(xs[3] - self.scenario.target_min_vx, 0.0)]])
