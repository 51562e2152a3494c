"""The EKF's pose update, written once, run compiled or on Python floats with the same bits.

``update_components`` is the one statement of the update: the residual of position and of
attitude (the body-frame rotation vector of q^-1 q_meas, the shorter way round), the gain
K = P H^T S^-1 with S = H P H^T + R solved by Cholesky (S is symmetric positive definite), the
state corrected (the attitude error folded into q, renormalized) and P - K H P, symmetrized.
H picks the error state's position and attitude (indices 0-2 and 6-8). It runs on floats, and
once on ``quad_model.compiled``' tracing symbols, which turn it into C.

Why: numpy's version (small arrays, ``np.linalg.solve``) cost ~60 us a pose, 5 % of a composed
tick at 120 poses a second; compiled: ~4 us. Its sums run in the written order where numpy's
went to LAPACK and BLAS, so the estimates differ from numpy's in the last bits.
"""
from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Callable, Sequence

import numpy as np

from quad_model.frames import quat_mul_one
from quad_model.compiled import CFunction, Tape, addresses, c_assign, c_header, c_ops, load, select

from .propagation import NX_ERROR, NX_NOMINAL, SINC_HALF_C, sinc_half

MEASURED = (0, 1, 2, 6, 7, 8)   # error-state entries a pose measures: dp, dtheta
#: below this rotation angle [rad] the log's factor 2 atan2(|v|, w) / |v| is its limit 2
LOG_SMALL = 1e-12


def _log_factor(vn: float, w: float) -> float:
    """2 atan2(vn, w) / vn, and 2 below LOG_SMALL (also written in C in ``c_source``: keep the two alike)."""
    return 2.0 if vn < LOG_SMALL else 2.0 * math.atan2(vn, w) / vn


def _sign_of(w: float) -> float:
    """-1 for w < 0, else 1 (q and -q are one rotation: the log takes the short way round)."""
    return -1.0 if w < 0.0 else 1.0


FLOAT_OPS = SimpleNamespace(sqrt=math.sqrt, cos=math.cos, sinc_half=sinc_half, log_factor=_log_factor,
                            sign_of=_sign_of)

EKF_POSE_UPDATE = CFunction("""void ekf_pose_update(const double* x, const double* P, const double* pos, const double* quat, const double* rd,
                     double* xn, double* Pn)""")


def update_components(x: Sequence, P: Sequence, pos: Sequence, quat: Sequence, r_diag: Sequence,
                      ops=FLOAT_OPS) -> tuple[list, list]:
    """State x (16), covariance P (225, row-major), measured position pos (3) [m] and unit
    quaternion quat (4), measurement variances r_diag (6) [m^2, rad^2] -> (x' (16), P' (225))."""
    n, m = NX_ERROR, len(MEASURED)
    q = x[6:10]
    # attitude residual: log(q^-1 quat), about the body axes
    d = quat_mul_one([-q[0], -q[1], -q[2], q[3]], quat)
    sg = ops.sign_of(d[3])
    lx, ly, lz, lw = sg * d[0], sg * d[1], sg * d[2], sg * d[3]
    fac = ops.log_factor(ops.sqrt(lx * lx + ly * ly + lz * lz), lw)
    r = [pos[0] - x[0], pos[1] - x[1], pos[2] - x[2], fac * lx, fac * ly, fac * lz]
    pht = [[P[i * n + c] for c in MEASURED] for i in range(n)]     # P H^T (15 x 6)
    S = [[pht[MEASURED[a]][b] + r_diag[a] if a == b else pht[MEASURED[a]][b] for b in range(m)] for a in range(m)]
    # S = L L^T
    L = [[0.0] * m for _ in range(m)]
    for j in range(m):
        acc = S[j][j]
        for k in range(j):
            acc = acc - L[j][k] * L[j][k]
        L[j][j] = ops.sqrt(acc)
        for i in range(j + 1, m):
            acc = S[i][j]
            for k in range(j):
                acc = acc - L[i][k] * L[j][k]
            L[i][j] = acc / L[j][j]
    # K = P H^T S^-1: row i solves S k = (P H^T)[i] (S symmetric)
    K = []
    for i in range(n):
        y = [0.0] * m
        for a in range(m):
            acc = pht[i][a]
            for k in range(a):
                acc = acc - L[a][k] * y[k]
            y[a] = acc / L[a][a]
        z = [0.0] * m
        for a in reversed(range(m)):
            acc = y[a]
            for k in range(a + 1, m):
                acc = acc - L[k][a] * z[k]
            z[a] = acc / L[a][a]
        K.append(z)
    dx = []
    for i in range(n):
        acc = K[i][0] * r[0]
        for a in range(1, m):
            acc = acc + K[i][a] * r[a]
        dx.append(acc)
    # P - K H P (= P - K (P H^T)^T), then symmetrized: with S > 0 it stays positive definite
    Pn = []
    for i in range(n):
        for j in range(n):
            acc = K[i][0] * pht[j][0]
            for a in range(1, m):
                acc = acc + K[i][a] * pht[j][a]
            Pn.append(P[i * n + j] - acc)
    Ps = [0.5 * (Pn[i * n + j] + Pn[j * n + i]) for i in range(n) for j in range(n)]
    # the correction: position, velocity, biases added; the attitude error folded into q
    ang = ops.sqrt(dx[6] * dx[6] + dx[7] * dx[7] + dx[8] * dx[8])
    sc = ops.sinc_half(ang)
    qn = quat_mul_one(q, [sc * dx[6], sc * dx[7], sc * dx[8], ops.cos(0.5 * ang)])
    nn = ops.sqrt(qn[0] * qn[0] + qn[1] * qn[1] + qn[2] * qn[2] + qn[3] * qn[3])
    xn = ([x[i] + dx[i] for i in range(6)] + [qn[0] / nn, qn[1] / nn, qn[2] / nn, qn[3] / nn]
          + [x[10 + i] + dx[9 + i] for i in range(6)])
    # the reset of the attitude error into q turns its covariance by -dtheta/2: first order in a
    # correction of ~1e-3 rad, below rounding of what matters here, so it is left out
    return xn, Ps


class FloatUpdate:
    """``update(x, P, pos, quat) -> (x', P')`` on Python floats (the fallback without a C compiler)."""

    def __init__(self, r_diag: Sequence[float]):
        self.r_diag = [float(v) for v in r_diag]

    def __call__(self, x: np.ndarray, P: np.ndarray, pos: np.ndarray, quat: np.ndarray):
        xn, Pn = update_components(x.tolist(), P.ravel().tolist(), pos.tolist(), quat.tolist(), self.r_diag)
        return np.array(xn), np.array(Pn).reshape(NX_ERROR, NX_ERROR)


def c_source() -> str:
    """The C source of ``ekf_pose_update``: the traced ``update_components``."""
    tape = Tape()
    xn, Pn = update_components(tape.inputs("x", NX_NOMINAL), tape.inputs("P", NX_ERROR * NX_ERROR),
                               tape.inputs("pos", 3), tape.inputs("quat", 4), tape.inputs("rd", len(MEASURED)),
                               c_ops(*vars(FLOAT_OPS)))
    return f"""{c_header("state_estimator.pose_update from update_components")}
{SINC_HALF_C}
static double log_factor(double vn, double w) {{ return vn < {LOG_SMALL!r} ? 2.0 : 2.0 * atan2(vn, w) / vn; }}
static double sign_of(double w) {{ return w < 0.0 ? -1.0 : 1.0; }}

{EKF_POSE_UPDATE} {{
{tape.body()}
{c_assign("xn", xn)}
{c_assign("Pn", Pn)}
}}
"""


class CompiledUpdate:
    """``FloatUpdate`` in C (the same bits), on buffers whose addresses are taken once."""

    def __init__(self, lib, r_diag: Sequence[float]):
        self._fn = lib.ekf_pose_update
        self._x, self._P = np.empty(NX_NOMINAL), np.empty((NX_ERROR, NX_ERROR))
        self._pos, self._q = np.empty(3), np.empty(4)
        self._rd = np.array(r_diag, dtype=float)
        self._xn, self._Pn = np.empty(NX_NOMINAL), np.empty((NX_ERROR, NX_ERROR))
        self._addr = addresses(self._x, self._P, self._pos, self._q, self._rd, self._xn, self._Pn)

    def __call__(self, x: np.ndarray, P: np.ndarray, pos: np.ndarray, quat: np.ndarray):
        self._x[:], self._P[:], self._pos[:], self._q[:] = x, P, pos, quat
        self._fn(*self._addr)
        return self._xn.copy(), self._Pn.copy()


def pose_updater(r_diag: Sequence[float], compiled: bool | None = None) -> tuple[Callable, str]:
    """-> (update(x, P, pos, quat) -> (x', P'), what it is) for measurement variances r_diag (6):
    compiled C where a compiler is at hand (``compiled`` None: unless FLIGHT_COMPILED=0; False:
    floats), else floats, with the same results."""
    return select(lambda: CompiledUpdate(load(c_source(), "ekf_pose_update", EKF_POSE_UPDATE), r_diag),
                  lambda: FloatUpdate(r_diag), "floats", compiled)
