"""Frames: ZYX Euler rotation (body FRD -> world NED), Euler kinematics, quaternions.

All functions broadcast over leading dimensions: ``euler`` has shape (..., 3) [rad].
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def rotation_matrix(euler: np.ndarray) -> np.ndarray:
    """(..., 3) Euler [rad] -> (..., 3, 3) R = Rz(psi) Ry(theta) Rx(phi), body to world."""
    phi, theta, psi = np.moveaxis(np.asarray(euler, dtype=float), -1, 0)
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    rows = [
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def euler_rates(euler: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """(..., 3) Euler [rad] and body rates [rad/s] -> (..., 3) Euler angle rates [rad/s]."""
    phi, theta, _ = np.moveaxis(np.asarray(euler, dtype=float), -1, 0)
    p, q, r = np.moveaxis(np.asarray(omega, dtype=float), -1, 0)
    sf, cf, tt = np.sin(phi), np.cos(phi), np.tan(theta)
    return np.stack([p + sf * tt * q + cf * tt * r,
                     cf * q - sf * r,
                     (sf * q + cf * r) / np.cos(theta)], axis=-1)


def body_velocity(euler: np.ndarray, v_world: np.ndarray) -> np.ndarray:
    """(..., 3) Euler [rad], world velocity [m/s] -> (..., 3) body velocity R^T v [m/s]."""
    return np.einsum("...ji,...j->...i", rotation_matrix(euler), v_world)


def euler_to_quat(euler: np.ndarray) -> np.ndarray:
    """(..., 3) ZYX Euler [rad] -> (..., 4) unit quaternion (x, y, z, w), body to world."""
    e = np.asarray(euler, dtype=float)
    return Rotation.from_euler("ZYX", e[..., ::-1].reshape(-1, 3)).as_quat().reshape(e.shape[:-1] + (4,))


def quat_to_euler(quat: np.ndarray) -> np.ndarray:
    """(..., 4) quaternion (x, y, z, w) -> (..., 3) ZYX Euler (phi, theta, psi) [rad]; NaN where
    the quaternion is not one (non-finite or zero: a corrupted message, recorded as it came)."""
    q = np.asarray(quat, dtype=float).reshape(-1, 4)
    ok = np.all(np.isfinite(q), axis=1) & (np.linalg.norm(np.nan_to_num(q), axis=1) > 0)
    zyx = np.full((q.shape[0], 3), np.nan)
    if ok.any():
        zyx[ok] = Rotation.from_quat(q[ok]).as_euler("ZYX")
    return zyx[:, ::-1].reshape(np.shape(quat)[:-1] + (3,))


def euler_to_quat_one(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """One ZYX Euler triple [rad] -> quaternion (x, y, z, w), closed form on floats (no scipy):
    the per-message path of the nodes, ~50x faster than a Rotation object."""
    import math

    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def quat_to_euler_one(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """One quaternion (x, y, z, w) -> ZYX Euler (phi, theta, psi) [rad], on floats."""
    import math

    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return phi, theta, psi
