"""Index layout of the state vector (SPEC section 1), shared by every part of the project.

Nominal state (16): p(3) world NED [m], v(3) world [m/s], Euler phi, theta, psi [rad] (ZYX),
body rates p, q, r [rad/s] (FRD), rotor speeds w1..w4 [rpm] (front-left, front-right,
back-right, back-left). Adaptive state (19): the above plus a constant M_ext(3) [N m].
"""
from __future__ import annotations

POS = slice(0, 3)
VEL = slice(3, 6)
ATT = slice(6, 9)
RATES = slice(9, 12)
ROTORS = slice(12, 16)
M_EXT = slice(16, 19)

NX = 16
NX_ADAPTIVE = 19
NU = 4

STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r",
               "w1", "w2", "w3", "w4")
STATE_UNITS = ("m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s",
               "rad/s", "rpm", "rpm", "rpm", "rpm")
M_EXT_NAMES = ("Mx_ext", "My_ext", "Mz_ext")
M_EXT_UNITS = ("N m", "N m", "N m")
