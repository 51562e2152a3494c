"""Bebop dynamics of SPEC section 1, written once for numpy and for symbolic (CasADi) use.

The equations are stated on state *components* with a small table of elementary functions
(``ops``), so the same code gives the vectorized numpy plant and the OCP's symbolic model:
a bug or a parameter has one place to live. Units: rotor speeds in rpm, forces are
mass-normalized specific forces [m/s^2], moments [N m].
"""
from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

from .params import VehicleParams, RotorLimits
from .state import NX, NX_ADAPTIVE

NUMPY_OPS = SimpleNamespace(sin=np.sin, cos=np.cos, tan=np.tan)
# one vehicle is ~7x faster on Python floats than on numpy arrays of one element
MATH_OPS = SimpleNamespace(sin=math.sin, cos=math.cos, tan=math.tan)


def rotation_entries(phi, theta, psi, ops=NUMPY_OPS) -> list[list[Any]]:
    """Entries R[i][j] of the ZYX body-to-world rotation, on scalars or arrays."""
    cf, sf = ops.cos(phi), ops.sin(phi)
    ct, st = ops.cos(theta), ops.sin(theta)
    cp, sp = ops.cos(psi), ops.sin(psi)
    return [
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ]


def body_forces(vb: Sequence, w: Sequence, p: VehicleParams) -> list[Any]:
    """Specific force F in the body frame [m/s^2] from body velocity [m/s] and rotor speeds [rpm]."""
    wsum = w[0] + w[1] + w[2] + w[3]
    w2sum = w[0] ** 2 + w[1] ** 2 + w[2] ** 2 + w[3] ** 2
    return [-p.kx * vb[0] * wsum,
            -p.ky * vb[1] * wsum,
            -p.kw * w2sum - p.kz * vb[2] * wsum - p.kh * (vb[0] ** 2 + vb[1] ** 2)]


def body_moments(w: Sequence, w_dot: Sequence, vb: Sequence, r, p: VehicleParams) -> list[Any]:
    """Modeled moments M [N m] from rotor speeds [rpm], their rates [rpm/s], body velocity, yaw rate."""
    w1, w2, w3, w4 = (wi ** 2 for wi in w)
    return [p.kp * (w1 - w2 - w3 + w4) + p.kpv * vb[1],
            p.kq * (w1 + w2 - w3 - w4) + p.kqv * vb[0],
            p.kr1 * (-w[0] + w[1] - w[2] + w[3])
            + p.kr2 * (-w_dot[0] + w_dot[1] - w_dot[2] + w_dot[3]) - p.krr * r]


def rigid_body_moments(om: Sequence, dom: Sequence, p: VehicleParams) -> list[Any]:
    """Moments [N m] that body rates om (3,) [rad/s] changing at dom (3,) [rad/s^2] take:
    I dom + om x I om (the inverse of rhs_components' angular acceleration, diagonal inertia)."""
    P, Q, R = om
    dP, dQ, dR = dom
    return [p.Ix * dP + (p.Iz - p.Iy) * Q * R,
            p.Iy * dQ + (p.Ix - p.Iz) * P * R,
            p.Iz * dR + (p.Iy - p.Ix) * P * Q]


def rhs_components(x: Sequence, u: Sequence, p: VehicleParams, lim: RotorLimits,
                   m_ext: Sequence = (0.0, 0.0, 0.0), force_scale: Any = 1.0,
                   ops=NUMPY_OPS) -> list[Any]:
    """Time derivative of the 16 nominal state components.

    ``x``: 16 components (scalars, arrays or symbols); ``u``: 4 normalized commands;
    ``m_ext``: external moment [N m] added to the modeled one; ``force_scale``: factor on the
    specific force (an added mass m_add scales it by m / (m + m_add)).
    """
    vx, vy, vz, phi, theta, psi, P, Q, Rr = x[3:12]
    w = x[12:16]
    R = rotation_entries(phi, theta, psi, ops)
    vb = [R[0][i] * vx + R[1][i] * vy + R[2][i] * vz for i in range(3)]
    F = [force_scale * f for f in body_forces(vb, w, p)]
    dv = [R[i][0] * F[0] + R[i][1] * F[1] + R[i][2] * F[2] for i in range(3)]
    dv[2] = dv[2] + p.gravity
    sf, cf, tt = ops.sin(phi), ops.cos(phi), ops.tan(theta)
    deuler = [P + sf * tt * Q + cf * tt * Rr,
              cf * Q - sf * Rr,
              (sf * Q + cf * Rr) / ops.cos(theta)]
    span = lim.w_max - lim.w_min
    w_dot = [(span * u[i] + lim.w_min - w[i]) / p.tau for i in range(4)]
    M = body_moments(w, w_dot, vb, Rr, p)
    domega = [(M[0] + m_ext[0] - (p.Iz - p.Iy) * Q * Rr) / p.Ix,
              (M[1] + m_ext[1] - (p.Ix - p.Iz) * P * Rr) / p.Iy,
              (M[2] + m_ext[2] - (p.Iy - p.Ix) * P * Q) / p.Iz]
    return [vx, vy, vz, *dv, *deuler, *domega, *w_dot]


def state_derivative(x: np.ndarray, u: np.ndarray, p: VehicleParams, lim: RotorLimits,
                     m_ext: np.ndarray | None = None, force_scale: Any = 1.0) -> np.ndarray:
    """(..., 16) or (..., 19) state, (..., 4) command -> state derivative of the same shape.

    A 19-state carries its own constant M_ext (derivative 0); for a 16-state, ``m_ext``
    (..., 3) [N m] is an optional external moment. ``force_scale`` broadcasts over (...).
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    n = x.shape[-1]
    if n not in (NX, NX_ADAPTIVE):
        raise ValueError(f"state must have {NX} or {NX_ADAPTIVE} entries, got {n}")
    if u.shape[-1] != 4:
        raise ValueError(f"command must have 4 entries, got {u.shape[-1]}")
    if n == NX_ADAPTIVE and m_ext is not None:
        raise ValueError("a 19-entry state carries M_ext itself; do not pass m_ext too")
    if x.size == n and u.size == 4 and np.size(force_scale) == 1 and (m_ext is None or np.size(m_ext) == 3):
        return _single_derivative(x, u, p, lim, m_ext, force_scale)
    xc = np.moveaxis(x, -1, 0)
    if n == NX_ADAPTIVE:
        mc = xc[16:19]
    elif m_ext is None:
        mc = (0.0, 0.0, 0.0)
    else:
        mc = np.moveaxis(np.asarray(m_ext, dtype=float), -1, 0)
    d = rhs_components(xc, np.moveaxis(u, -1, 0), p, lim, mc, force_scale)
    shape = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    out = np.zeros(shape + (n,))
    for i, di in enumerate(d):
        out[..., i] = di
    return out


def _single_derivative(x, u, p, lim, m_ext, force_scale) -> np.ndarray:
    """state_derivative for one vehicle (any leading shape of size 1), on Python floats."""
    xl = x.reshape(-1).tolist()
    mc = xl[16:19] if len(xl) == NX_ADAPTIVE else ([0.0] * 3 if m_ext is None else np.ravel(m_ext).tolist())
    d = rhs_components(xl, u.reshape(-1).tolist(), p, lim, mc, float(np.ravel(force_scale)[0]), MATH_OPS)
    if len(xl) == NX_ADAPTIVE:
        d += [0.0, 0.0, 0.0]
    return np.array(d).reshape(np.broadcast_shapes(x.shape[:-1], u.shape[:-1]) + (len(xl),))


def specific_force(x: np.ndarray, p: VehicleParams, force_scale: Any = 1.0) -> np.ndarray:
    """(..., >=16) state -> (..., 3) body specific force [m/s^2] (what an ideal accelerometer reads)."""
    xc = np.moveaxis(np.asarray(x, dtype=float), -1, 0)
    R = rotation_entries(*xc[6:9])
    vb = [R[0][i] * xc[3] + R[1][i] * xc[4] + R[2][i] * xc[5] for i in range(3)]
    return np.stack([force_scale * f for f in body_forces(vb, xc[12:16], p)], axis=-1)


def model_moments(w: np.ndarray, w_dot: np.ndarray, vb: np.ndarray, r, p: VehicleParams) -> np.ndarray:
    """(..., 4) rpm, (..., 4) rpm/s, (..., 3) body velocity, (...) yaw rate -> (..., 3) moments [N m]."""
    m = body_moments(np.moveaxis(np.asarray(w, float), -1, 0), np.moveaxis(np.asarray(w_dot, float), -1, 0),
                     np.moveaxis(np.asarray(vb, float), -1, 0), r, p)
    return np.stack(np.broadcast_arrays(*m), axis=-1)
