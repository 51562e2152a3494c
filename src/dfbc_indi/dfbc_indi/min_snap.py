"""Minimum-snap planner of SPEC section 5 (Mellinger & Kumar 2011), pure numpy/scipy.

Piecewise polynomials x, y, z (degree ``degree``, default 7) and psi (degree ``yaw_degree``,
default 3) through K+1 waypoints minimizing

    J = integral  mu_r (x''''^2 + y''''^2 + z''''^2) + mu_psi psi''^2  dt

for a fixed total time, as one equality-constrained QP solved through its KKT system:

- start at hover: velocity, acceleration (and, by default, jerk) zero; yaw and yaw rate zero;
- positions fixed at every waypoint, yaw fixed at every waypoint;
- at every waypoint after the start: vz = 0 and the horizontal velocity along the yaw,
  v = s [cos psi, sin psi] with s >= 0 free: the linear constraint vy cos psi - vx sin psi = 0,
  and the sign s >= 0 is checked after the solve (a PlanningError names the waypoint);
- continuity at the joins of position derivatives 1..4 (through snap) and of yaw 1..2;
- the end is free (natural boundary conditions).

Degree 7 is not a limitation: the Euler-Lagrange equation of the snap integral is x^(8) = 0,
so piecewise degree-7 polynomials hold the exact optimum over all smooth functions (likewise
cubics for psi''). Each segment is parametrized in normalized time s in [0, 1], which keeps
the KKT matrix well conditioned for any segment duration.

Time scaling (SPEC section 5): for a given shape p(t) on [0, T], ``sample(t, alpha)`` returns
p(alpha t) and its derivatives (times alpha^k), i.e. the same path flown in T / alpha. With a
time allocation that is a fixed fraction of T (both allocations here are), this is exactly the
plan re-solved for the total time T / alpha: every term of J scales by a power of T, so the
minimizer's shape does not change.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import yaml
from scipy.optimize import minimize

from quad_model.config_files import find_config


class PlanningError(ValueError):
    """A planning request is malformed or its solution violates a constraint (message says which)."""


ALLOCATIONS = ("distance", "optimized")


@dataclass(frozen=True)
class TrackSpec:
    """A closed track flown for ``laps`` laps in ``total_time`` [s] (before the alpha scaling).

    corners: (M, 3) NED corner positions [m] in flight order; the flight starts at hover on
    corners[0] with yaw ``start_yaw`` and passes corners[1] with yaw ``first_yaw``, each next
    corner with ``yaw_step`` more [rad] (unwrapped, so the yaw reference is continuous).
    """

    corners: np.ndarray
    laps: int = 10
    total_time: float = 40.0
    start_yaw: float = 0.0
    first_yaw: float = math.radians(45.0)
    yaw_step: float = math.radians(90.0)

    def __post_init__(self) -> None:
        c = np.asarray(self.corners, dtype=float)
        if c.ndim != 2 or c.shape[1] != 3 or c.shape[0] < 2:
            raise PlanningError(f"track corners must have shape (M >= 2, 3), got {c.shape}")
        if not np.all(np.isfinite(c)):
            raise PlanningError("track corners must be finite")
        if int(self.laps) != self.laps or self.laps < 1:
            raise PlanningError(f"laps must be a positive integer, got {self.laps}")
        if not (math.isfinite(self.total_time) and self.total_time > 0):
            raise PlanningError(f"total_time must be positive, got {self.total_time}")
        object.__setattr__(self, "corners", c)

    @property
    def n_segments(self) -> int:
        return int(self.laps) * self.corners.shape[0]

    def waypoints(self) -> tuple[np.ndarray, np.ndarray]:
        """(K+1, 3) waypoint positions [m] and (K+1,) waypoint yaws [rad], K = laps * M segments."""
        m = self.corners.shape[0]
        k = np.arange(self.n_segments + 1)
        pos = self.corners[k % m]
        yaw = np.where(k == 0, self.start_yaw, self.first_yaw + (k - 1) * self.yaw_step)
        return pos, yaw.astype(float)

    def lap_knots(self) -> np.ndarray:
        """Indices of the waypoints that close a lap (back at corners[0]): M, 2M, ..., laps*M."""
        m = self.corners.shape[0]
        return m * np.arange(1, int(self.laps) + 1)


@dataclass(frozen=True)
class PlannerOptions:
    """Weights and structure of the QP. ``start_zero_derivatives``: derivatives 1..n of the
    position zero at the start (3 = velocity, acceleration and jerk: a start from rest with
    zero body rates); ``allocation``: 'distance' (segment time proportional to length) or
    'optimized' (all segment times optimized for the least snap under the fixed total time)."""

    mu_r: float = 1.0
    mu_psi: float = 1.0
    degree: int = 7
    yaw_degree: int = 3
    start_zero_derivatives: int = 3
    allocation: str = "distance"

    def __post_init__(self) -> None:
        if self.allocation not in ALLOCATIONS:
            raise PlanningError(f"allocation must be one of {ALLOCATIONS}, got {self.allocation!r}")
        if self.degree < 5:
            raise PlanningError(f"position degree must be >= 5 for continuity through snap, got {self.degree}")
        if self.yaw_degree < 3:
            raise PlanningError(f"yaw degree must be >= 3 for continuity of psi'', got {self.yaw_degree}")
        if not (self.mu_r > 0 and self.mu_psi > 0):
            raise PlanningError(f"mu_r and mu_psi must be positive, got {self.mu_r}, {self.mu_psi}")
        if not 2 <= self.start_zero_derivatives <= 4:
            raise PlanningError("start_zero_derivatives must be 2 (v, a), 3 (+ jerk) or 4 (+ snap)")


POS_ORDER = 4       # cost derivative and continuity order of x, y, z (snap)
YAW_ORDER = 2       # ... of psi (psi'')


@dataclass
class TrajectorySample:
    """Reference at times t (N,) [s]: pos, vel, acc, jerk, snap (N, 3) NED [m, m/s, ...];
    yaw, yaw_rate, yaw_acc (N,) [rad, rad/s, rad/s^2]."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    yaw_acc: np.ndarray


def _falling(k: np.ndarray, d: int) -> np.ndarray:
    """k (k-1) ... (k-d+1): the factor of the d-th derivative of s^k (0 where k < d)."""
    out = np.ones_like(k, dtype=float)
    for i in range(d):
        out = out * (k - i)
    return np.where(k >= d, out, 0.0)


def _derivative_row(n: int, d: int, s: float, h: float) -> np.ndarray:
    """(n+1,) coefficients c -> d-th time derivative of sum c_k s^k at normalized s, segment length h."""
    k = np.arange(n + 1)
    powers = np.where(k >= d, float(s) ** np.maximum(k - d, 0), 0.0)
    return _falling(k, d) * powers / h ** d


def _cost_block(n: int, r: int, h: float) -> np.ndarray:
    """(n+1, n+1) Hessian of integral_0^h (d^r p/dt^r)^2 dt for p = sum c_k ((t - t0)/h)^k."""
    k = np.arange(n + 1)
    f = _falling(k, r)
    kk, ll = np.meshgrid(k, k, indexing="ij")
    expo = kk + ll - 2 * r + 1
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where((kk >= r) & (ll >= r), np.outer(f, f) / np.where(expo > 0, expo, 1), 0.0)
    return q * h ** (1 - 2 * r)


class MinSnapTrajectory:
    """Solved piecewise polynomial. ``breaks`` (K+1,) [s]; ``coeffs_pos`` (3, K, n+1) and
    ``coeffs_yaw`` (K, ny+1) in each segment's normalized time; ``waypoints`` (K+1, 3) and
    ``yaws`` (K+1,) the constraints it was solved for; ``cost`` the objective J."""

    def __init__(self, breaks, coeffs_pos, coeffs_yaw, waypoints, yaws, cost, options, lap_knots=None):
        self.breaks = np.asarray(breaks, dtype=float)
        self.coeffs_pos = np.asarray(coeffs_pos, dtype=float)
        self.coeffs_yaw = np.asarray(coeffs_yaw, dtype=float)
        self.waypoints = np.asarray(waypoints, dtype=float)
        self.yaws = np.asarray(yaws, dtype=float)
        self.cost = float(cost)
        self.options = options
        self.lap_knots = None if lap_knots is None else np.asarray(lap_knots, dtype=int)

    @property
    def duration(self) -> float:
        """Total time T [s] of the unscaled plan."""
        return float(self.breaks[-1] - self.breaks[0])

    @property
    def n_segments(self) -> int:
        return self.breaks.size - 1

    def lap_times(self, alpha: float = 1.0) -> np.ndarray:
        """Planned times [s] at which the scaled reference closes each lap (needs lap_knots)."""
        if self.lap_knots is None:
            raise PlanningError("this trajectory was not planned from a TrackSpec; it has no laps")
        return self.breaks[self.lap_knots] / float(alpha)

    def sample(self, t, alpha: float = 1.0) -> TrajectorySample:
        """Reference p(alpha t) and its derivatives at times t (scalar or (N,)) [s].

        Before 0 and after T / alpha the reference holds the end points with zero derivatives.
        """
        if not (math.isfinite(alpha) and alpha > 0):
            raise PlanningError(f"alpha must be positive, got {alpha}")
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tau = alpha * t
        inside = (tau >= self.breaks[0]) & (tau <= self.breaks[-1])
        tau_c = np.clip(tau, self.breaks[0], self.breaks[-1])
        seg = np.clip(np.searchsorted(self.breaks, tau_c, side="right") - 1, 0, self.n_segments - 1)
        h = np.diff(self.breaks)[seg]
        s = (tau_c - self.breaks[seg]) / h
        pos_d = _eval_all(self.coeffs_pos[:, seg, :], s, h, 5)                 # each (3, N)
        yaw_d = [y[0] for y in _eval_all(self.coeffs_yaw[None, seg, :], s, h, 3)]
        scale = [alpha ** d * np.where(inside, 1.0, 0.0) if d else 1.0 for d in range(5)]
        pos_d = [pd * scale[d] for d, pd in enumerate(pos_d)]
        yaw_d = [yd * scale[d] for d, yd in enumerate(yaw_d)]
        return TrajectorySample(t, *(pd.T for pd in pos_d), *yaw_d)


def _eval(coeffs: np.ndarray, s: np.ndarray, h: np.ndarray, d: int) -> np.ndarray:
    """(D, N, n+1) per-sample coefficients -> (D, N) d-th time derivative at normalized s."""
    return _eval_all(coeffs, s, h, d + 1)[d]


def _eval_all(coeffs: np.ndarray, s: np.ndarray, h: np.ndarray, n_der: int) -> list[np.ndarray]:
    """(D, N, n+1) coefficients -> derivatives 0..n_der-1, each (D, N), sharing the powers of s."""
    n = coeffs.shape[-1] - 1
    k = np.arange(n + 1)
    powers = s[:, None] ** k                                          # (N, n+1)
    out = []
    for d in range(n_der):
        basis = np.zeros_like(powers)
        basis[:, d:] = _falling(k[d:], d) * powers[:, :n + 1 - d]
        out.append(np.einsum("dnk,nk->dn", coeffs, basis) / h ** d)
    return out


def allocate_times(waypoints: np.ndarray, total_time: float, beta: float = 1.0) -> np.ndarray:
    """(K+1, 3) waypoints -> (K,) segment durations [s] proportional to length**beta, summing to T."""
    d = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    if np.any(d <= 1e-9):
        raise PlanningError(f"consecutive waypoints coincide at segment(s) {np.flatnonzero(d <= 1e-9).tolist()}")
    w = d ** beta
    return total_time * w / w.sum()


def plan_min_snap(waypoints: np.ndarray, yaws: np.ndarray, total_time: float,
                  options: PlannerOptions | None = None, durations: np.ndarray | None = None,
                  lap_knots: Sequence[int] | None = None) -> MinSnapTrajectory:
    """(K+1, 3) waypoints [m] and (K+1,) yaws [rad] -> minimum-snap trajectory of duration T [s].

    ``durations`` (K,) overrides the allocation of ``options`` (they must sum to T).
    """
    opts = options or PlannerOptions()
    wp = np.asarray(waypoints, dtype=float)
    yw = np.asarray(yaws, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 3 or wp.shape[0] < 2:
        raise PlanningError(f"waypoints must have shape (K+1 >= 2, 3), got {wp.shape}")
    if yw.shape != (wp.shape[0],):
        raise PlanningError(f"yaws must have shape ({wp.shape[0]},), got {yw.shape}")
    if not (np.all(np.isfinite(wp)) and np.all(np.isfinite(yw))):
        raise PlanningError("waypoints and yaws must be finite")
    if not (math.isfinite(total_time) and total_time > 0):
        raise PlanningError(f"total_time must be positive, got {total_time}")
    if durations is None:
        if opts.allocation == "distance":
            durations = allocate_times(wp, total_time, 1.0)
        else:
            durations = _optimized_durations(wp, yw, total_time, opts)
    durations = np.asarray(durations, dtype=float)
    if durations.shape != (wp.shape[0] - 1,) or np.any(durations <= 0):
        raise PlanningError(f"durations must be ({wp.shape[0] - 1},) positive, got {durations}")
    if abs(durations.sum() - total_time) > 1e-9 * total_time:
        raise PlanningError(f"durations sum to {durations.sum()} s, not the total time {total_time} s")
    coeffs_pos, coeffs_yaw, cost = _solve_qp(wp, yw, durations, opts)
    breaks = np.concatenate([[0.0], np.cumsum(durations)])
    breaks[-1] = total_time
    traj = MinSnapTrajectory(breaks, coeffs_pos, coeffs_yaw, wp, yw, cost, opts, lap_knots)
    _check_direction(traj)
    return traj


def plan_track(track: TrackSpec, options: PlannerOptions | None = None) -> MinSnapTrajectory:
    """Minimum-snap trajectory of a TrackSpec (its laps in its total time, alpha = 1)."""
    wp, yw = track.waypoints()
    return plan_min_snap(wp, yw, track.total_time, options, lap_knots=track.lap_knots())


# ---------------------------------------------------------------------------------------------
# QP assembly

class _Layout:
    """Index bookkeeping of the unknown vector [x coeffs, y coeffs, z coeffs, psi coeffs]."""

    def __init__(self, n_seg: int, n: int, ny: int):
        self.n_seg, self.n, self.ny = n_seg, n, ny
        self.size_pos = n_seg * (n + 1)
        self.size = 3 * self.size_pos + n_seg * (ny + 1)

    def pos(self, dim: int, seg: int) -> slice:
        start = dim * self.size_pos + seg * (self.n + 1)
        return slice(start, start + self.n + 1)

    def yaw(self, seg: int) -> slice:
        start = 3 * self.size_pos + seg * (self.ny + 1)
        return slice(start, start + self.ny + 1)


def constraint_system(waypoints: np.ndarray, yaws: np.ndarray, durations: np.ndarray,
                      options: PlannerOptions) -> tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray, _Layout]:
    """The QP over the coefficient vector c: J = c^T Q c (Q holds the mu-weighted integrals),
    subject to A c = b; returns (Q, A, b, layout of c)."""
    qp = _QPStructure(np.asarray(waypoints, float), np.asarray(yaws, float), len(durations), options)
    Q, A = qp.matrices(np.asarray(durations, float))
    return Q, A, qp.b, qp.layout


class _QPStructure:
    """The QP assembled once for unit durations, with each entry's dependence on its segment's
    duration h: a cost entry of order r scales as h^(1 - 2r), a constraint entry of derivative
    order d as h^-d. So Q(h), A(h) and their h-derivatives are cheap rescalings."""

    def __init__(self, waypoints, yaws, n_seg, options):
        n, ny = options.degree, options.yaw_degree
        lay = self.layout = _Layout(n_seg, n, ny)
        qr, qc, qv, qs, qe = [], [], [], [], []
        for dim in range(4):
            deg, order, mu = (n, POS_ORDER, options.mu_r) if dim < 3 else (ny, YAW_ORDER, options.mu_psi)
            block = mu * _cost_block(deg, order, 1.0)
            bi, bj = np.nonzero(block)
            for i in range(n_seg):
                sl = lay.pos(dim, i) if dim < 3 else lay.yaw(i)
                qr.append(sl.start + bi), qc.append(sl.start + bj), qv.append(block[bi, bj])
                qs.append(np.full(bi.size, i)), qe.append(np.full(bi.size, 1 - 2 * order))
        self.q_entries = tuple(np.concatenate(a) for a in (qr, qc, qv, qs, qe))

        # each term: (columns, coefficients at h = 1, segment, derivative order)
        rows: list[tuple[list[tuple[slice, np.ndarray, int, int]], float]] = []

        def add(terms, rhs):
            rows.append((terms, float(rhs)))

        def row(deg, d, s):
            return _derivative_row(deg, d, s, 1.0)

        for i in range(n_seg):
            for dim in range(3):
                add([(lay.pos(dim, i), row(n, 0, 0.0), i, 0)], waypoints[i, dim])
                add([(lay.pos(dim, i), row(n, 0, 1.0), i, 0)], waypoints[i + 1, dim])
            add([(lay.yaw(i), row(ny, 0, 0.0), i, 0)], yaws[i])
            add([(lay.yaw(i), row(ny, 0, 1.0), i, 0)], yaws[i + 1])
        for i in range(n_seg - 1):          # continuity at the joins
            for dim in range(3):
                for d in range(1, POS_ORDER + 1):
                    add([(lay.pos(dim, i), row(n, d, 1.0), i, d),
                         (lay.pos(dim, i + 1), -row(n, d, 0.0), i + 1, d)], 0.0)
            for d in range(1, YAW_ORDER + 1):
                add([(lay.yaw(i), row(ny, d, 1.0), i, d),
                     (lay.yaw(i + 1), -row(ny, d, 0.0), i + 1, d)], 0.0)
        for dim in range(3):                # start at rest
            for d in range(1, options.start_zero_derivatives + 1):
                add([(lay.pos(dim, 0), row(n, d, 0.0), 0, d)], 0.0)
        add([(lay.yaw(0), row(ny, 1, 0.0), 0, 1)], 0.0)
        for j in range(1, n_seg + 1):       # velocity along the yaw, vz = 0, at every later waypoint
            i = j - 1
            v_row = row(n, 1, 1.0)
            c, s = math.cos(yaws[j]), math.sin(yaws[j])
            add([(lay.pos(1, i), c * v_row, i, 1), (lay.pos(0, i), -s * v_row, i, 1)], 0.0)
            add([(lay.pos(2, i), v_row, i, 1)], 0.0)

        data, ri, ci, segs, orders = [], [], [], [], []
        self.b = np.zeros(len(rows))
        for r, (terms, rhs) in enumerate(rows):
            self.b[r] = rhs
            for sl, coef, seg, d in terms:
                idx = np.arange(sl.start, sl.stop)
                nz = coef != 0.0
                data.append(coef[nz]), ci.append(idx[nz]), ri.append(np.full(nz.sum(), r))
                segs.append(np.full(nz.sum(), seg)), orders.append(np.full(nz.sum(), d))
        self.a_entries = tuple(np.concatenate(a) for a in (ri, ci, data, segs, orders))
        self.n_rows = len(rows)

    def matrices(self, h: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """(K,) durations [s] -> (Q, A) for them."""
        qr, qc, qv, qs, qe = self.q_entries
        ar, ac, av, as_, ao = self.a_entries
        size = self.layout.size
        Q = sp.csr_matrix((qv * h[qs] ** qe, (qr, qc)), shape=(size, size))
        A = sp.csr_matrix((av * h[as_] ** (-ao).astype(float), (ar, ac)), shape=(self.n_rows, size))
        return Q, A

    def solve(self, h: np.ndarray, with_gradient: bool = False):
        """KKT solve for durations h -> (coefficients c, cost J[, dJ/dh (K,)])."""
        Q, A = self.matrices(h)
        size = self.layout.size
        kkt = sp.bmat([[2.0 * Q, A.T], [A, None]], format="csc")
        rhs = np.concatenate([np.zeros(size), self.b])
        try:
            sol = spla.splu(kkt).solve(rhs)
        except RuntimeError as exc:
            raise PlanningError(f"minimum-snap KKT system is singular ({exc}); check the waypoints") from None
        c, lam = sol[:size], sol[size:]
        if not np.all(np.isfinite(c)) or np.max(np.abs(A @ c - self.b)) > 1e-6 * max(1.0, np.max(np.abs(self.b))):
            raise PlanningError("minimum-snap KKT solve lost accuracy; the constraints may be inconsistent")
        cost = float(c @ (Q @ c))
        if not with_gradient:
            return c, cost
        # envelope theorem: dJ*/dh = dL/dh at the solution, L = c^T Q c + lam^T (A c - b)
        qr, qc, qv, qs, qe = self.q_entries
        ar, ac, av, as_, ao = self.a_entries
        grad = np.zeros(h.size)
        np.add.at(grad, qs, c[qr] * qv * h[qs] ** qe * qe / h[qs] * c[qc])
        np.add.at(grad, as_, lam[ar] * av * h[as_] ** (-ao).astype(float) * (-ao) / h[as_] * c[ac])
        return c, cost, grad


def _solve_qp(wp, yw, durations, opts, with_gradient: bool = False):
    """Solve the KKT system -> (coeffs_pos (3, K, n+1), coeffs_yaw (K, ny+1), cost)[, dJ/dh]."""
    qp = _QPStructure(wp, yw, len(durations), opts)
    out = qp.solve(durations, with_gradient)
    if with_gradient:
        return out[1], out[2]
    return _unpack(qp.layout, out[0]) + (out[1],)


def _unpack(lay: _Layout, c: np.ndarray):
    coeffs_pos = np.stack([np.stack([c[lay.pos(d, i)] for i in range(lay.n_seg)]) for d in range(3)])
    coeffs_yaw = np.stack([c[lay.yaw(i)] for i in range(lay.n_seg)])
    return coeffs_pos, coeffs_yaw


def _optimized_durations(wp, yw, total_time, opts) -> np.ndarray:
    """Segment durations (K,) summing to T that minimize the snap term of J (L-BFGS on
    softmax-parametrized fractions, exact gradient), started from the distance allocation.

    Only the position term is used: it is homogeneous in the total time (J_snap ~ T^-7), so the
    best fractions do not depend on T and the alpha scaling stays exact (the psi'' term scales
    as T^-3 and would make the optimum depend on T)."""
    pos_only = PlannerOptions(opts.mu_r, 1e-9, opts.degree, opts.yaw_degree,
                              opts.start_zero_derivatives, "distance")
    qp = _QPStructure(wp, yw, wp.shape[0] - 1, pos_only)
    h0 = allocate_times(wp, total_time, 1.0)
    z0 = np.log(h0 / total_time)
    j0 = qp.solve(h0)[1]

    def fun(z):
        f = np.exp(z - z.max())
        f = f / f.sum()
        h = total_time * f
        _, j, g = qp.solve(h, with_gradient=True)
        # dh_i/dz_k = h_i (delta_ik - f_k)
        gz = h * g - f * np.dot(h, g)
        return j / j0, gz / j0

    res = minimize(fun, z0, jac=True, method="L-BFGS-B", options={"maxiter": 300, "gtol": 1e-8})
    f = np.exp(res.x - res.x.max())
    return total_time * f / f.sum()


def _check_direction(traj: MinSnapTrajectory) -> None:
    """Speed along the heading s = v . [cos psi, sin psi] must be >= 0 at the waypoints."""
    t = traj.breaks[1:]
    smp = traj.sample(np.minimum(t, traj.duration))
    heading = np.stack([np.cos(traj.yaws[1:]), np.sin(traj.yaws[1:])], axis=1)
    speed = np.sum(smp.vel[:, :2] * heading, axis=1)
    bad = np.flatnonzero(speed < -1e-9)
    if bad.size:
        raise PlanningError(f"velocity points against the yaw at waypoint(s) {(bad + 1).tolist()} "
                            f"(speed along heading {speed[bad].round(3).tolist()} m/s)")


# ---------------------------------------------------------------------------------------------
# configuration

def load_config(path: str | Path | None = None) -> dict:
    """The DFBC YAML (default: this package's config/dfbc.yaml) as a dict."""
    file = Path(path) if path is not None else default_config_path()
    try:
        data = yaml.safe_load(file.read_text())
    except OSError as exc:
        raise PlanningError(f"cannot read DFBC config {file}: {exc.strerror}") from None
    if not isinstance(data, dict):
        raise PlanningError(f"{file}: top level must be a mapping")
    return data


def default_config_path() -> Path:
    """config/dfbc.yaml in the source tree, else in an installed share/dfbc_indi/config."""
    return find_config("dfbc_indi", "dfbc.yaml", __file__, PlanningError)


def track_from_config(cfg: dict, source: str = "<config>") -> TrackSpec:
    """TrackSpec from the config's 'track' section (angles in degrees there), else the experiments'
    track (quad_model.track: config/track.yaml)."""
    if "track" in cfg:
        t = _section(cfg, "track", source)
    else:
        from quad_model.track import track_file, track_section

        t, source = track_section(), str(track_file())
    known = {"corners", "laps", "total_time", "start_yaw_deg", "first_yaw_deg", "yaw_step_deg"}
    _no_extra(t, known, f"{source}: track")
    if "corners" not in t:
        raise PlanningError(f"{source}: track needs 'corners'")
    return TrackSpec(np.asarray(t["corners"], dtype=float), int(t.get("laps", 10)),
                     float(t.get("total_time", 40.0)), math.radians(float(t.get("start_yaw_deg", 0.0))),
                     math.radians(float(t.get("first_yaw_deg", 45.0))),
                     math.radians(float(t.get("yaw_step_deg", 90.0))))


def planner_from_config(cfg: dict, source: str = "<config>") -> PlannerOptions:
    """PlannerOptions from the 'planner' section (absent: defaults)."""
    p = cfg.get("planner", {}) or {}
    known = {"mu_r", "mu_psi", "degree", "yaw_degree", "start_zero_derivatives", "allocation"}
    _no_extra(p, known, f"{source}: planner")
    return PlannerOptions(**p)


def _section(cfg: dict, name: str, source: str) -> dict:
    sec = cfg.get(name)
    if not isinstance(sec, dict):
        raise PlanningError(f"{source}: missing mapping section {name!r}")
    return sec


def _no_extra(sec: dict, known: set, where: str) -> None:
    extra = sorted(set(sec) - known)
    if extra:
        raise PlanningError(f"{where}: unknown key(s) {extra}; known: {sorted(known)}")
