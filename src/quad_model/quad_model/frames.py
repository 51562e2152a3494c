"""Frames: ZYX Euler rotation (body FRD -> world NED), Euler kinematics, quaternions (x, y, z, w).

The array functions broadcast over leading dimensions: ``euler`` has shape (..., 3) [rad]; the
``_one`` functions take one vehicle's floats. Closed forms, no scipy: every node imports this,
and scipy.spatial alone costs ~0.5 s of each process's start-up.
"""
from __future__ import annotations

import math

import numpy as np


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
    """(..., 3) ZYX Euler [rad] -> (..., 4) unit quaternion (x, y, z, w), body to world: the
    product of the yaw, pitch and roll quaternions (as scipy's ``from_euler("ZYX")`` makes it)."""
    phi, theta, psi = np.moveaxis(0.5 * np.asarray(euler, dtype=float), -1, 0)
    cr, sr, cp, sp, cy, sy = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.stack([sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy], axis=-1)


def quat_to_euler(quat: np.ndarray) -> np.ndarray:
    """(..., 4) quaternion (x, y, z, w), normalized here -> (..., 3) ZYX Euler (phi, theta, psi)
    [rad]; NaN where the quaternion is not one (non-finite or zero: a corrupted message, recorded
    as it came)."""
    q = np.asarray(quat, dtype=float)
    norm = np.linalg.norm(np.nan_to_num(q), axis=-1)
    ok = np.all(np.isfinite(q), axis=-1) & (norm > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        x, y, z, w = np.moveaxis(q / np.where(ok, norm, np.nan)[..., None], -1, 0)
        euler = np.stack([np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
                          np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0)),
                          np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))], axis=-1)
    return euler


def quat_mul_one(a, b) -> list:
    """Hamilton product a * b of two (x, y, z, w) quaternions given as 4 scalars each (floats, or
    the kernels' tracing symbols) -> 4 scalars."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(4,) x (4,) -> (4,) Hamilton product a * b, both (x, y, z, w)."""
    return np.array(quat_mul_one(a, b))


def quat_rotation_one(qx, qy, qz, qw) -> list[list]:
    """Unit quaternion (x, y, z, w) as scalars (floats or tracing symbols) -> the 3 x 3 rotation
    matrix (body to world) as rows of scalars."""
    return [[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
            [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
            [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]]


def quat_exp(rotvec: np.ndarray) -> np.ndarray:
    """(3,) rotation vector [rad] -> (4,) unit quaternion of that rotation."""
    angle = math.sqrt(rotvec[0] ** 2 + rotvec[1] ** 2 + rotvec[2] ** 2)
    if angle < 1e-8:
        # second-order series: exact to rounding at this size
        q = np.array([0.5 * rotvec[0], 0.5 * rotvec[1], 0.5 * rotvec[2], 1.0 - angle * angle / 8.0])
        return q / np.linalg.norm(q)
    s = math.sin(0.5 * angle) / angle
    return np.array([s * rotvec[0], s * rotvec[1], s * rotvec[2], math.cos(0.5 * angle)])


def euler_to_quat_one(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """One ZYX Euler triple [rad] -> quaternion (x, y, z, w), closed form on floats (no scipy):
    the per-message path of the nodes."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def quat_to_euler_one(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """One quaternion (x, y, z, w) -> ZYX Euler (phi, theta, psi) [rad], on floats."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return phi, theta, psi


# The fixed rotations between the graph's frames and ROS's (REP-103), as quaternions (x, y, z, w)
# of the child frame in its parent: v_parent = R(q) v_child.
#: map (ENU) -> map_ned: R = [[0, 1, 0], [1, 0, 0], [0, 0, -1]] (swap x and y, flip z), a half
#: turn about (1, 1, 0) / sqrt 2
Q_ENU_NED = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)
#: base_link_frd -> base_link (FLU): R = diag(1, -1, -1), a half turn about x
Q_FRD_FLU = (1.0, 0.0, 0.0, 0.0)


def ned_to_enu(p) -> np.ndarray:
    """(..., 3) NED coordinates -> ENU: (east, north, up) = (y, x, -z)."""
    p = np.asarray(p, dtype=float)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)
