"""The EKF's outputs at one sample, written once, run compiled or on Python floats.

``output_components`` is the one statement of what the filter reports from its state x (16),
its covariance P (15 x 15) and the raw gyro sample w (3): the rotation R (body to world), the
body velocity R^T v, ZYX Euler angles, the bias-corrected body rates, the pose covariance about
the world axes (position, attitude; REP-103: the body-axes attitude error turned by R) and the
twist covariance (body velocity R^T P_vv R, body rates: the gyro-bias block; the gyro's own
noise is added by whoever knows the sample interval). It runs on floats, and once on
``quad_model.compiled``' tracing symbols, which turn it into C; so both give the same bits.

R, the Euler angles and the rates are the values numpy gave before this kernel (the same
operations in the same order); the body velocity sums R^T v in the written order, which numpy's
``R.T @ v`` matches to the bit on some CPUs and to the last bits on others (its SIMD paths vary by
machine; tests/unit/test_ekf_outputs.py). The covariance products now sum in
the written order where numpy's ``T @ P @ T.T`` went to BLAS: they differ from before in the
last bits, and they are only recorded.

Why: building these from numpy pieces (a rotation matrix, six small products, an Euler
conversion) cost ~60 us of the EKF node's ~150 us a tick; one compiled call costs ~3 us.
"""
from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Callable, Sequence

import numpy as np

from quad_model.frames import quat_rotation_one
from quad_model.compiled import CFunction, Tape, addresses, c_assign, c_header, c_ops, load, select

from .propagation import NX_ERROR, NX_NOMINAL

# layout of the output vector (row-major 3 x 3 and 6 x 6 blocks)
ROTATION = slice(0, 9)
VELOCITY_BODY = slice(9, 12)
EULER = slice(12, 15)
BODY_RATES = slice(15, 18)
POSE_COVARIANCE = slice(18, 54)
TWIST_COVARIANCE = slice(54, 90)
N_OUT = 90


def _clamp1(v: float) -> float:
    """max(-1, min(1, v)), the clamp of asin's argument (also written in C in ``c_source``)."""
    return max(-1.0, min(1.0, v))


FLOAT_OPS = SimpleNamespace(atan2=math.atan2, asin=math.asin, clamp1=_clamp1)

EKF_OUTPUTS = CFunction("void ekf_outputs(const double* x, const double* P, const double* w, double* out)")


def output_components(x: Sequence, P: Sequence, w: Sequence, ops=FLOAT_OPS) -> list:
    """State x (16), covariance P (225, row-major, of dp, dv, dtheta_body, db_a, db_g), gyro
    w (3) [rad/s] -> the N_OUT outputs in the layout above."""
    R = quat_rotation_one(x[6], x[7], x[8], x[9])   # body to world
    v = x[3:6]
    vb = [R[0][j] * v[0] + R[1][j] * v[1] + R[2][j] * v[2] for j in range(3)]
    euler = [ops.atan2(R[2][1], R[2][2]), -ops.asin(ops.clamp1(R[2][0])), ops.atan2(R[1][0], R[0][0])]
    rates = [w[0] - x[13], w[1] - x[14], w[2] - x[15]]

    def p(i: int, j: int):
        return P[i * NX_ERROR + j]

    def r_blk(a: int, b: int) -> list:
        """R P[a:a+3, b:b+3]"""
        return [[R[i][0] * p(a, b + j) + R[i][1] * p(a + 1, b + j) + R[i][2] * p(a + 2, b + j) for j in range(3)]
                for i in range(3)]

    # pose: [[P_pp, P_pt R^T], [R P_tp, R P_tt R^T]]
    rtp, rtt = r_blk(6, 0), r_blk(6, 6)
    pose = [[0.0] * 6 for _ in range(6)]
    for i in range(3):
        for j in range(3):
            pose[i][j] = p(i, j)
            pose[i][3 + j] = p(i, 6) * R[j][0] + p(i, 7) * R[j][1] + p(i, 8) * R[j][2]
            pose[3 + i][j] = rtp[i][j]
            pose[3 + i][3 + j] = rtt[i][0] * R[j][0] + rtt[i][1] * R[j][1] + rtt[i][2] * R[j][2]
    # twist: [[R^T P_vv R, 0], [0, P_bg]]
    rtv = [[R[0][i] * p(3, 3 + k) + R[1][i] * p(4, 3 + k) + R[2][i] * p(5, 3 + k) for k in range(3)] for i in range(3)]
    twist = [[0.0] * 6 for _ in range(6)]
    for i in range(3):
        for j in range(3):
            twist[i][j] = rtv[i][0] * R[0][j] + rtv[i][1] * R[1][j] + rtv[i][2] * R[2][j]
            twist[3 + i][3 + j] = p(12 + i, 12 + j)
    return ([e for row in R for e in row] + vb + euler + rates
            + [e for row in pose for e in row] + [e for row in twist for e in row])


class FloatOutputs:
    """``outputs(x, P, w) -> (N_OUT,)`` on Python floats (the fallback without a C compiler)."""

    def __call__(self, x: np.ndarray, P: np.ndarray, w: np.ndarray) -> np.ndarray:
        return np.array(output_components(x.tolist(), P.ravel().tolist(), w.tolist()))


def c_source() -> str:
    """The C source of ``ekf_outputs``: the traced ``output_components``."""
    tape = Tape()
    out = output_components(tape.inputs("x", NX_NOMINAL), tape.inputs("P", NX_ERROR * NX_ERROR), tape.inputs("w", 3),
                            c_ops(*vars(FLOAT_OPS)))
    return f"""{c_header("state_estimator.outputs from output_components")}
/* max(-1, min(1, v)) as Python evaluates it (a NaN gives 1) */
static double clamp1(double v) {{ double m = v < 1.0 ? v : 1.0; return m > -1.0 ? m : -1.0; }}

{EKF_OUTPUTS} {{
{tape.body()}
{c_assign("out", out)}
}}
"""


class CompiledOutputs:
    """``FloatOutputs`` in C (the same bits), on buffers whose addresses are taken once."""

    def __init__(self, lib):
        self._fn = lib.ekf_outputs
        self._x, self._P, self._w = np.empty(NX_NOMINAL), np.empty((NX_ERROR, NX_ERROR)), np.empty(3)
        self._out = np.empty(N_OUT)
        self._addr = addresses(self._x, self._P, self._w, self._out)

    def __call__(self, x: np.ndarray, P: np.ndarray, w: np.ndarray) -> np.ndarray:
        self._x[:], self._P[:], self._w[:] = x, P, w
        self._fn(*self._addr)
        return self._out.copy()


#: outputs(x (16,), P (15, 15), w (3,)) -> (N_OUT,)
Outputs = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def outputs_kernel(compiled: bool | None = None) -> tuple[Outputs, str]:
    """-> (outputs(x, P, w) -> (N_OUT,), what it is): compiled C where a compiler is at hand
    (``compiled`` None: unless FLIGHT_COMPILED=0; False: floats), else floats; the same results."""
    return select(lambda: CompiledOutputs(load(c_source(), "ekf_outputs", EKF_OUTPUTS)), FloatOutputs, "floats",
                  compiled)
