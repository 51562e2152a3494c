"""Unit conversions at the ROS boundary: the pure code uses rpm, ROS messages use rad/s."""
from __future__ import annotations

import math

RPM_TO_RAD_S = 2.0 * math.pi / 60.0


def rpm_to_rad_s(w_rpm):
    """Rotor speed [rpm] (scalar or array) -> [rad/s]."""
    return w_rpm * RPM_TO_RAD_S


def rad_s_to_rpm(w_rad_s):
    """Rotor speed [rad/s] (scalar or array) -> [rpm]."""
    return w_rad_s / RPM_TO_RAD_S
