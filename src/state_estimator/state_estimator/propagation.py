"""The EKF's prediction over one imu interval, written once, run compiled or in numpy.

``propagate_components`` is the one statement of the step's math: the nominal state (16) and
the step-dependent entries of the error-state transition matrix F (15 x 15, ``F_VARIABLE``) from
the state, the mean specific force and gyro over the interval, its length and gravity. It runs
on Python floats, and once on ``quad_model.compiled``' tracing symbols, which turn it into C.

The covariance is P' = F P F^T + Q dt with every sum taken in one fixed order (over k = 0..14,
each product rounded, then added: no fused multiply-adds), in numpy as an ``add.accumulate``
along k and in C over the 45 entries of F that can be non-zero, in the same order (a skipped
term adds +-0, which changes no value); so the compiled step and the numpy step give the same
values, bit for bit but for the sign of an exact zero. (numpy's ``F @ P`` goes to BLAS, whose
order of summation depends on the CPU's kernel: fast, but neither of the two.)

``propagator(gz, q)`` -> (step, what it is): ``step(x, P, f, w, dt) -> (x', P')``, compiled
where a C compiler is at hand (~4 us a step with the call; FLIGHT_COMPILED=0 turns it off),
else in numpy (~60 us: the same results, slower). ``step.chain(x, P, f, w, dt)`` takes K steps
in a row (f, w (K, 3), dt (K,)), each from the one before: a pose's re-propagation of the
history, in one compiled call.
"""
from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Callable, Sequence

import numpy as np

from quad_model.frames import quat_mul_one, quat_rotation_one
from quad_model.compiled import CFunction, Tape, addresses, c_assign, c_header, c_ops, load, select

NX_NOMINAL = 16
NX_ERROR = 15
# the entries of the transition matrix that depend on the step (row-major flat indices, in the
# order propagate_components lists their values): dp/dv, dtheta/dbg, dv/dtheta, dv/dba, dtheta/dtheta
F_VARIABLE = np.array([r * NX_ERROR + c for r, c in
                       [(0, 3), (1, 4), (2, 5), (6, 12), (7, 13), (8, 14)]
                       + [(r, c) for r in (3, 4, 5) for c in (6, 7, 8)]
                       + [(r, c) for r in (3, 4, 5) for c in (9, 10, 11)]
                       + [(r, c) for r in (6, 7, 8) for c in (6, 7, 8)]])
#: below this rotation angle [rad] sin(a/2)/a is its series (the division would lose digits)
SMALL_ANGLE = 1e-4


def sinc_half(a: float) -> float:
    """sin(a/2) / a, and its series near 0 (also written in C, ``SINC_HALF_C``: keep the two alike)."""
    return 0.5 - a * a / 48.0 if a < SMALL_ANGLE else math.sin(0.5 * a) / a


#: ``sinc_half`` in C, for every kernel that traces it
SINC_HALF_C = (f"static double sinc_half(double a) {{ return a < {SMALL_ANGLE!r} ? 0.5 - a * a / 48.0 "
               f": sin(0.5 * a) / a; }}")

FLOAT_OPS = SimpleNamespace(sqrt=math.sqrt, cos=math.cos, sinc_half=sinc_half)

EKF_PROPAGATE = CFunction("""void ekf_propagate(const double* x, const double* P, const double* f, const double* w, double dt, double gz,
                   const double* Q, double* F, double* xn, double* Pn)""")
EKF_CHAIN = CFunction("""void ekf_chain(const double* x, const double* P, const double* f, const double* w, const double* dt, int K,
               double gz, const double* Q, double* F, double* out)""")


def propagate_components(x: Sequence, f: Sequence, w: Sequence, dt, gz, ops=FLOAT_OPS) -> tuple[list, list]:
    """State x (16), mean specific force f (3) FRD [m/s^2] and gyro w (3) [rad/s] over dt [s],
    gravity gz [m/s^2] -> (the state dt later (16), F's step-dependent entries in F_VARIABLE order).

    a = R (f - b_a) + g e_z, q <- q Exp((w - b_g) dt); the attitude error is about the body axes."""
    px, py, pz, vx, vy, vz, qx, qy, qz, qw, bax, bay, baz, bgx, bgy, bgz = x
    fx, fy, fz = f
    wx, wy, wz = w
    ax, ay, az = fx - bax, fy - bay, fz - baz
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = quat_rotation_one(qx, qy, qz, qw)   # body to world
    awx = r00 * ax + r01 * ay + r02 * az
    awy = r10 * ax + r11 * ay + r12 * az
    awz = r20 * ax + r21 * ay + r22 * az + gz
    h = 0.5 * dt * dt
    # q <- q Exp(om dt)
    ox, oy, oz = (wx - bgx) * dt, (wy - bgy) * dt, (wz - bgz) * dt
    ang = ops.sqrt(ox * ox + oy * oy + oz * oz)
    sc = ops.sinc_half(ang)
    dx_, dy_, dz_, dw_ = sc * ox, sc * oy, sc * oz, ops.cos(0.5 * ang)
    nx_, ny_, nz_, nw_ = quat_mul_one((qx, qy, qz, qw), (dx_, dy_, dz_, dw_))
    nn = 1.0 / ops.sqrt(nx_ * nx_ + ny_ * ny_ + nz_ * nz_ + nw_ * nw_)
    xn = [px + vx * dt + h * awx, py + vy * dt + h * awy, pz + vz * dt + h * awz,
          vx + awx * dt, vy + awy * dt, vz + awz * dt,
          nx_ * nn, ny_ * nn, nz_ * nn, nw_ * nn, bax, bay, baz, bgx, bgy, bgz]
    m = -dt
    fv = [dt, dt, dt, m, m, m,
          # d(dv)/d(dtheta) = -R [a]x dt
          m * (r01 * az - r02 * ay), m * (r02 * ax - r00 * az), m * (r00 * ay - r01 * ax),
          m * (r11 * az - r12 * ay), m * (r12 * ax - r10 * az), m * (r10 * ay - r11 * ax),
          m * (r21 * az - r22 * ay), m * (r22 * ax - r20 * az), m * (r20 * ay - r21 * ax),
          # d(dv)/d(db_a) = -R dt
          m * r00, m * r01, m * r02, m * r10, m * r11, m * r12, m * r20, m * r21, m * r22,
          # d(dtheta)/d(dtheta) = Exp(-om dt) = R(dq)^T
          1 - 2 * (dy_ * dy_ + dz_ * dz_), 2 * (dx_ * dy_ + dz_ * dw_), 2 * (dx_ * dz_ - dy_ * dw_),
          2 * (dx_ * dy_ - dz_ * dw_), 1 - 2 * (dx_ * dx_ + dz_ * dz_), 2 * (dy_ * dz_ + dx_ * dw_),
          2 * (dx_ * dz_ + dy_ * dw_), 2 * (dy_ * dz_ - dx_ * dw_), 1 - 2 * (dx_ * dx_ + dy_ * dy_)]
    return xn, fv


_accumulate = np.add.accumulate


def covariance_step(F: np.ndarray, P: np.ndarray, Q: np.ndarray, dt: float) -> np.ndarray:
    """F P F^T + Q dt, (15, 15) each, every sum over k in order 0..14 (the compiled loops' order)."""
    A = _accumulate(F[:, :, None] * P[None, :, :], axis=1)[:, -1, :]
    return _accumulate(A[:, :, None] * F.T[None, :, :], axis=1)[:, -1, :] + Q * dt


class NumpyPropagator:
    """``step(x, P, f, w, dt)`` on Python floats and numpy: x (16,), P (15, 15), f, w (3,)."""

    def __init__(self, gz: float, q: np.ndarray):
        self.gz, self.Q = float(gz), np.array(q, dtype=float)
        self.F = np.eye(NX_ERROR)   # workspace: only the step-dependent entries change

    def __call__(self, x: np.ndarray, P: np.ndarray, f: np.ndarray, w: np.ndarray, dt: float):
        xn, fv = propagate_components(x.tolist(), f.tolist(), w.tolist(), dt, self.gz)
        self.F.put(F_VARIABLE, fv)
        return np.array(xn), covariance_step(self.F, P, self.Q, dt)

    def chain(self, x: np.ndarray, P: np.ndarray, f: np.ndarray, w: np.ndarray, dt: np.ndarray) -> list:
        """K steps in a row from (x, P): f, w (K, 3), dt (K,) -> [(x_1, P_1), ..., (x_K, P_K)]."""
        out = []
        for k in range(len(dt)):
            x, P = self(x, P, f[k], w[k], float(dt[k]))
            out.append((x, P))
        return out


def c_source() -> str:
    """The C source of ``ekf_propagate``: the traced ``propagate_components`` and the covariance loops."""
    tape = Tape()
    xn, fv = propagate_components(tape.inputs("x", NX_NOMINAL), tape.inputs("f", 3), tape.inputs("w", 3),
                                  tape.input("dt"), tape.input("gz"), c_ops(*vars(FLOAT_OPS)))
    n = NX_ERROR
    # the sums of F P F^T over the entries of F that can be non-zero only (45 of 225), in the
    # order of k: a skipped term is 0 * p = +-0, and adding it changes no sum (but the sign of an
    # exact zero), so the values are those of the full sums, at a fifth of the work
    nz = [[k for k in range(n) if k == r or r * n + k in set(F_VARIABLE.tolist())] for r in range(n)]
    fp = "\n".join(f"    A[{r * n} + j] = " + " + ".join(f"F[{r * n + k}] * P[{k * n} + j]" for k in nz[r]) + ";"
                   for r in range(n))
    afT = "\n".join(f"    Pn[i * {n} + {c}] = " + " + ".join(f"A[i * {n} + {k}] * F[{c * n + k}]" for k in nz[c])
                    + f" + Q[i * {n} + {c}] * dt;" for c in range(n))
    return f"""{c_header("state_estimator.propagation from propagate_components")}
{SINC_HALF_C}

/* F: the transition matrix, kept between calls (only its step-dependent entries are written) */
{EKF_PROPAGATE} {{
  double A[{n * n}];
  int i, j;
{tape.body()}
{c_assign("xn", xn)}
{c_assign("F", fv, F_VARIABLE)}
  /* A = F P */
  for (j = 0; j < {n}; ++j) {{
{fp}
  }}
  /* P' = A F^T + Q dt */
  for (i = 0; i < {n}; ++i) {{
{afT}
  }}
}}

/* K steps in a row from (x, P); out: K rows of (x' ({NX_NOMINAL}), P' ({n * n})), each step from the row before */
{EKF_CHAIN} {{
  int k;
  for (k = 0; k < K; ++k) {{
    double* xn = out + k * {NX_NOMINAL + n * n};
    ekf_propagate(x, P, f + 3 * k, w + 3 * k, dt[k], gz, Q, F, xn, xn + {NX_NOMINAL});
    x = xn;
    P = xn + {NX_NOMINAL};
  }}
}}
"""


class CompiledPropagator:
    """``NumpyPropagator``'s step in C (the same values). Inputs are copied into buffers whose
    addresses are taken once: reading an array's address costs more (~1.7 us) than the copy."""

    def __init__(self, lib, gz: float, q: np.ndarray):
        self._fn, self._chain, self.gz = lib.ekf_propagate, lib.ekf_chain, float(gz)
        n = NX_ERROR
        self._x, self._f, self._w, self._xn = np.empty(NX_NOMINAL), np.empty(3), np.empty(3), np.empty(NX_NOMINAL)
        self._P, self._Pn = np.empty((n, n)), np.empty((n, n))
        self._Q, self._F = np.array(q, dtype=float, order="C"), np.eye(n)
        self._addr = addresses(self._x, self._P, self._f, self._w, self._Q, self._F, self._xn, self._Pn)
        self._grow(16)

    def _grow(self, k: int) -> None:
        """Room for chains of k steps (their inputs, at addresses taken once)."""
        self._cap = k
        self._cf, self._cw, self._cdt = np.empty((k, 3)), np.empty((k, 3)), np.empty(k)
        self._caddr = addresses(self._cf, self._cw, self._cdt)

    def __call__(self, x: np.ndarray, P: np.ndarray, f: np.ndarray, w: np.ndarray, dt: float):
        self._x[:], self._P[:], self._f[:], self._w[:] = x, P, f, w
        ax, aP, af, aw, aQ, aF, axn, aPn = self._addr
        self._fn(ax, aP, af, aw, dt, self.gz, aQ, aF, axn, aPn)
        return self._xn.copy(), self._Pn.copy()

    def chain(self, x: np.ndarray, P: np.ndarray, f: np.ndarray, w: np.ndarray, dt: np.ndarray) -> list:
        """``NumpyPropagator.chain`` in one call (the same values)."""
        k = len(dt)
        if k > self._cap:
            self._grow(max(k, 2 * self._cap))
        self._x[:], self._P[:] = x, P
        self._cf[:k], self._cw[:k], self._cdt[:k] = f, w, dt
        out = np.empty((k, NX_NOMINAL + NX_ERROR * NX_ERROR))
        ax, aP, _, _, aQ, aF, _, _ = self._addr
        af, aw, adt = self._caddr
        self._chain(ax, aP, af, aw, adt, k, self.gz, aQ, aF, out.ctypes.data)
        return [(row[:NX_NOMINAL], row[NX_NOMINAL:].reshape(NX_ERROR, NX_ERROR)) for row in out]


def propagator(gz: float, q: np.ndarray, compiled: bool | None = None) -> tuple[Callable, str]:
    """-> (step(x, P, f, w, dt) -> (x', P'), what it is) for gravity gz [m/s^2] and process noise
    q (15, 15) per second: compiled C where a compiler is at hand (``compiled`` None: unless
    FLIGHT_COMPILED=0; False: numpy), else numpy, with the same results."""
    return select(lambda: CompiledPropagator(load(c_source(), "ekf_propagate", EKF_PROPAGATE, EKF_CHAIN), gz, q),
                  lambda: NumpyPropagator(gz, q), "numpy", compiled)
