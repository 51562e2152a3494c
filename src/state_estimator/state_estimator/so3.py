"""Rotation helpers of the EKF: unit quaternions (x, y, z, w), Hamilton product, body to world.

The same (x, y, z, w) order as quad_model.frames (which holds the product and the exponential),
scipy and ROS messages. Written on small numpy arrays without scipy.Rotation, whose per-call
overhead (~20 us) would dominate a 500 Hz filter that re-propagates its history at every pose.
"""
from __future__ import annotations

import math

import numpy as np

from quad_model.frames import quat_exp, quat_mul

__all__ = ["skew", "quat_mul", "quat_conj", "quat_exp", "quat_log", "quat_to_rot", "rot_to_euler"]


def skew(v: np.ndarray) -> np.ndarray:
    """(3,) vector -> (3, 3) matrix [v]x with [v]x a = v x a."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def quat_conj(q: np.ndarray) -> np.ndarray:
    """(4,) -> (4,) inverse of a unit quaternion."""
    return np.array([-q[0], -q[1], -q[2], q[3]])


def quat_log(q: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion -> (3,) rotation vector [rad] of the shorter rotation (|angle| <= pi)."""
    if q[3] < 0.0:
        q = -q  # q and -q are the same rotation; take the short way round
    vn = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2)
    if vn < 1e-12:
        return 2.0 * q[:3]
    return (2.0 * math.atan2(vn, q[3]) / vn) * q[:3]


def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion (x, y, z, w) -> (3, 3) rotation matrix, body to world."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def rot_to_euler(R: np.ndarray) -> np.ndarray:
    """(3, 3) body-to-world rotation -> (3,) ZYX Euler (phi, theta, psi) [rad], R = Rz Ry Rx."""
    return np.array([math.atan2(R[2, 1], R[2, 2]),
                     -math.asin(max(-1.0, min(1.0, R[2, 0]))),
                     math.atan2(R[1, 0], R[0, 0])])
