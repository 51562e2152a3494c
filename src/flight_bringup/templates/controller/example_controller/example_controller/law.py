"""The control law: the state -> four rotor speeds, with no ROS in it (the node wraps it; tests,
batch flights and training can call it as it is). Replace ``HoverLaw.command`` with yours.

This one is a cascaded PD about hover: position error -> the acceleration wanted -> tilt and
thrust; attitude error -> body moments; both mixed onto the rotors through the model's own
coefficients, linearized at the hover speed (SPEC's rotor order: moments
Mx ~ kp (w1^2 - w2^2 - w3^2 + w4^2), My ~ kq (w1^2 + w2^2 - w3^2 - w4^2), Mz ~ kr1 (-w1 + w2 - w3 + w4),
specific thrust -kw (w1^2 + w2^2 + w3^2 + w4^2)). Frames: NED world, FRD body (the graph's).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_model.params import RotorLimits, VehicleParams
from quad_model.trim import hover_rpm

# the sign of each rotor's share in the roll, pitch and yaw moments (rotors 1..4)
ROLL = np.array([1.0, -1.0, -1.0, 1.0])
PITCH = np.array([1.0, 1.0, -1.0, -1.0])
YAW = np.array([-1.0, 1.0, -1.0, 1.0])


@dataclass(frozen=True)
class Gains:
    """pos [1/s^2] and vel [1/s]: the position loop (horizontal, vertical); att [1/s^2] and
    rate [1/s]: the attitude loop; max_tilt [rad]."""

    pos_xy: float = 2.0
    vel_xy: float = 2.5
    pos_z: float = 4.0
    vel_z: float = 4.0
    att: float = 60.0
    rate: float = 12.0
    max_tilt: float = 0.35


class HoverLaw:
    """Holds ``target`` (3,) [m, NED] at yaw ``yaw`` [rad] with the vehicle ``p``, commanding
    within ``limits``."""

    def __init__(self, p: VehicleParams, limits: RotorLimits, target, yaw: float = 0.0, gains: Gains = Gains()):
        self.p, self.limits, self.gains = p, limits, gains
        self.target = np.asarray(target, dtype=float)
        self.yaw = float(yaw)
        self.w_hover = hover_rpm(p)

    def command(self, x: np.ndarray) -> np.ndarray:
        """x (12,): position [m], velocity [m/s] (world), roll, pitch, yaw [rad], body rates
        [rad/s] -> rotor speeds (4,) [rpm]."""
        g, p, w0 = self.gains, self.p, self.w_hover
        pos, vel, att, rates = x[0:3], x[3:6], x[6:9], x[9:12]
        acc = np.empty(3)   # the world acceleration wanted [m/s^2]
        acc[0:2] = g.pos_xy * (self.target[0:2] - pos[0:2]) - g.vel_xy * vel[0:2]
        acc[2] = g.pos_z * (self.target[2] - pos[2]) - g.vel_z * vel[2]
        # tilt: pitch down (negative) to go forward, roll right (positive) to go right, in the yaw frame
        c, s = math.cos(att[2]), math.sin(att[2])
        fwd, right = c * acc[0] + s * acc[1], -s * acc[0] + c * acc[1]
        want = np.array([np.clip(right / p.gravity, -g.max_tilt, g.max_tilt),
                         np.clip(-fwd / p.gravity, -g.max_tilt, g.max_tilt),
                         math.remainder(self.yaw - att[2], 2.0 * math.pi)])
        ang_acc = g.att * np.array([want[0] - att[0], want[1] - att[1], want[2]]) - g.rate * rates
        moment = p.inertia * ang_acc                                  # N m
        # mixing, linear about hover: d(w^2) = 2 w0 dw
        lift = -acc[2] / (8.0 * p.kw * w0) / max(math.cos(att[0]) * math.cos(att[1]), 0.5)
        w = (w0 + lift + ROLL * moment[0] / (8.0 * p.kp * w0) + PITCH * moment[1] / (8.0 * p.kq * w0)
             + YAW * moment[2] / (4.0 * p.kr1))
        return np.clip(w, self.limits.w_min, self.limits.w_max)
