"""Cascaded INDI trajectory tracker (SPEC section 5), pure numpy.

Per step, from the state estimate, the measured specific force and rotor speeds:

1. Outer loop, INDI on acceleration. a_des = a_ref + Kp (p_ref - p) + Kd (v_ref - v). The
   specific force that is not rotor thrust (drag, lift from horizontal speed, an added mass,
   ...) is measured incrementally: d = F_f - F_thrust(w_f) with the filtered accelerometer
   F_f and the modeled thrust of the filtered rotor speeds w_f (same filter), so the thrust
   vector to produce is t = a_des - g - R d. This is t_f + (a_des - a_f) of the usual INDI form.
2. Differential flatness: body z along -t, heading from the reference yaw; thrust |t|; body
   rate and angular acceleration feed-forward from the reference jerk and snap.
3. Attitude: rotation-matrix error (Lee et al.) -> desired rates -> desired angular acceleration.
4. Inner loop, INDI on angular acceleration: moment increment I (alpha_des - alpha_f), alpha_f
   the derivative of the filtered gyro, applied on top of the moment of the filtered rotor
   speeds through the model's control effectiveness: roll/pitch dM/d(w^2) = kp, kq; yaw
   kr1 per rpm plus the rotor-acceleration term kr2 w' with w' = (w_cmd - w) / tau.
5. Mixing in w^2 with the priority roll/pitch > collective thrust > yaw: a roll/pitch demand
   that does not fit the rotor range is scaled down, then the collective is shifted into what
   is left, then the yaw differential is scaled down until every rotor is within limits.

Units as in quad_model: rotor speeds rpm, specific forces m/s^2, NED world, FRD body.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from quad_model.dynamics import rotation_entries
from quad_model.filters import ButterworthLowPass
from quad_model.params import VehicleParams, RotorLimits

# rotor sign patterns of the moments (SPEC section 1): 1 FL, 2 FR, 3 BR, 4 BL
S_ROLL = np.array([1.0, -1.0, -1.0, 1.0])
S_PITCH = np.array([1.0, 1.0, -1.0, -1.0])
S_YAW = np.array([-1.0, 1.0, -1.0, 1.0])


class TrackerConfigError(ValueError):
    """An INDI gain or option is missing, malformed or out of range (the message names it)."""


def _vec3(v, name):
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.size == 1:
        a = np.repeat(a, 3)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a < 0):
        raise TrackerConfigError(f"gain {name!r} must be a non-negative number or 3 of them, got {v!r}")
    return a


@dataclass(frozen=True)
class IndiGains:
    """Gains and options of the tracker (defaults tuned on the batch simulator, see README).

    kp_pos [1/s^2], kd_vel [1/s]: position / velocity error -> acceleration (x, y, z NED).
    k_att [1/s]: attitude error -> body rate; k_rate [1/s]: rate error -> angular acceleration.
    filter_cutoff_hz, filter_order: the one low-pass on gyro, specific force and rotor speeds.
    control_period [s]: the nominal step the filter is designed for (derivatives use the true dt).
    max_tilt_deg: limit on the commanded tilt; rotor_lead: the rotor speed command is
    w + rotor_lead (w_target - w), which speeds the first-order rotor up by that factor
    (1 = plain INDI); yaw_effectiveness: 'instant' (kr2 / tau per rpm of command) or
    'combined' (kr1 + kr2 / tau).
    """

    kp_pos: tuple = (10.0, 10.0, 10.0)
    kd_vel: tuple = (6.0, 6.0, 6.0)
    k_att: tuple = (12.0, 12.0, 6.0)
    k_rate: tuple = (30.0, 30.0, 15.0)
    filter_cutoff_hz: float = 30.0
    filter_order: int = 2
    control_period: float = 0.002
    max_tilt_deg: float = 75.0
    rotor_lead: float = 3.0
    yaw_effectiveness: str = "combined"

    def __post_init__(self) -> None:
        for name in ("kp_pos", "kd_vel", "k_att", "k_rate"):
            object.__setattr__(self, name, tuple(_vec3(getattr(self, name), name)))
        if not (self.control_period > 0 and math.isfinite(self.control_period)):
            raise TrackerConfigError(f"control_period must be positive, got {self.control_period}")
        if not 0 < self.filter_cutoff_hz < 0.5 / self.control_period:
            raise TrackerConfigError(f"filter_cutoff_hz must lie below the Nyquist rate "
                                     f"{0.5 / self.control_period:g} Hz, got {self.filter_cutoff_hz}")
        if not 0 < self.max_tilt_deg < 89:
            raise TrackerConfigError(f"max_tilt_deg must lie in (0, 89), got {self.max_tilt_deg}")
        if not 1.0 <= self.rotor_lead <= 10.0:
            raise TrackerConfigError(f"rotor_lead must lie in [1, 10], got {self.rotor_lead}")
        if self.yaw_effectiveness not in ("instant", "combined"):
            raise TrackerConfigError(f"yaw_effectiveness must be 'instant' or 'combined', got {self.yaw_effectiveness!r}")

    @classmethod
    def from_mapping(cls, data: dict | None, source: str = "<tracker>") -> "IndiGains":
        """Validate a mapping (e.g. the 'tracker' section of dfbc.yaml); unknown keys are errors."""
        data = dict(data or {})
        known = {f.name for f in fields(cls)}
        extra = sorted(set(data) - known)
        if extra:
            raise TrackerConfigError(f"{source}: unknown tracker key(s) {extra}; known: {sorted(known)}")
        try:
            return cls(**data)
        except TypeError as exc:
            raise TrackerConfigError(f"{source}: {exc}") from None


@dataclass
class Measurement:
    """One step's inputs: pos (3,) NED [m]; vel (3,) world [m/s]; euler (3,) [rad];
    rates (3,) body [rad/s] (estimate, for the rate feedback); specific_force (3,) body FRD
    [m/s^2]; rotor_rpm (4,) [rpm]; gyro (3,) [rad/s] the raw gyro for the angular-acceleration
    increment (None: use ``rates``)."""

    pos: np.ndarray
    vel: np.ndarray
    euler: np.ndarray
    rates: np.ndarray
    specific_force: np.ndarray
    rotor_rpm: np.ndarray
    gyro: np.ndarray | None = None

    def is_finite(self) -> bool:
        return all(np.all(np.isfinite(np.asarray(getattr(self, f.name), float)))
                   for f in fields(self) if getattr(self, f.name) is not None)


@dataclass
class ReferencePoint:
    """Reference at one time: pos, vel, acc, jerk, snap (3,) NED; yaw [rad], yaw_rate, yaw_acc."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    jerk: np.ndarray = field(default_factory=lambda: np.zeros(3))
    snap: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0
    yaw_rate: float = 0.0
    yaw_acc: float = 0.0

    @classmethod
    def from_sample(cls, smp, i: int = 0) -> "ReferencePoint":
        """The i-th time of a min_snap.TrajectorySample."""
        return cls(smp.pos[i], smp.vel[i], smp.acc[i], smp.jerk[i], smp.snap[i],
                   float(smp.yaw[i]), float(smp.yaw_rate[i]), float(smp.yaw_acc[i]))


@dataclass
class TrackerOutput:
    """u (4,) in [0, 1]; w_cmd (4,) [rpm]; thrust_cmd [m/s^2]; R_des (3, 3); alpha_des (3,);
    saturated: True where the priority logic had to give something up."""

    u: np.ndarray
    w_cmd: np.ndarray
    thrust_cmd: float
    R_des: np.ndarray
    alpha_des: np.ndarray
    saturated: bool


def rotation(euler: np.ndarray) -> np.ndarray:
    """(3,) ZYX Euler [rad] -> (3, 3) body-to-world rotation (quad_model's convention)."""
    return np.array(rotation_entries(*np.asarray(euler, float)))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross costs ~30 us per call on 3-vectors, this ~2 us
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _vee(m: np.ndarray) -> np.ndarray:
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


class IndiTracker:
    """Cascaded INDI of the module docstring; one instance per vehicle (it holds filter state)."""

    def __init__(self, params: VehicleParams, limits: RotorLimits, gains: IndiGains | None = None):
        self.p = params
        self.lim = limits
        self.g = gains or IndiGains()
        self.gravity = np.array([0.0, 0.0, params.gravity])
        self.inertia = params.inertia
        self.v_min, self.v_max = limits.w_min ** 2, limits.w_max ** 2
        self._kp, self._kd = np.array(self.g.kp_pos), np.array(self.g.kd_vel)
        self._katt, self._krate = np.array(self.g.k_att), np.array(self.g.k_rate)
        self._tan_tilt = math.tan(math.radians(self.g.max_tilt_deg))
        if self.g.yaw_effectiveness == "instant":
            self._g_yaw = params.kr2 / params.tau
        else:
            self._g_yaw = params.kr1 + params.kr2 / params.tau
        self.reset()

    def reset(self) -> None:
        """Forget filter states and the previous step (e.g. after a failsafe)."""
        # gyro (3), specific force (3), rotor speeds (4): one filter, one cutoff
        self._filter = ButterworthLowPass(10, self.g.filter_cutoff_hz, 1.0 / self.g.control_period, self.g.filter_order)
        self._prev: tuple[float, np.ndarray, np.ndarray] | None = None

    def step(self, t: float, m: Measurement, ref: ReferencePoint) -> TrackerOutput:
        """One control step at time t [s] -> rotor commands for the given reference."""
        p = self.p
        R = rotation(m.euler)
        gyro = m.rates if m.gyro is None else m.gyro
        filt = self._filter.step(np.concatenate([gyro, m.specific_force, m.rotor_rpm]))
        rates_f, force_f, w_f = filt[0:3], filt[3:6], np.maximum(filt[6:10], 1.0)
        if self._prev is None or t <= self._prev[0]:
            ang_acc_f, w_dot_f = np.zeros(3), np.zeros(4)
        else:
            dt = t - self._prev[0]
            ang_acc_f = (rates_f - self._prev[1]) / dt
            w_dot_f = (w_f - self._prev[2]) / dt
        self._prev = (t, rates_f, w_f)

        # outer loop: INDI on acceleration
        a_des = ref.acc + self._kp * (ref.pos - m.pos) + self._kd * (ref.vel - m.vel)
        v_f = w_f * w_f
        thrust_f = np.array([0.0, 0.0, -p.kw * v_f.sum()])
        t_vec = a_des - self.gravity - R @ (force_f - thrust_f)
        t_vec = self._limit_tilt(t_vec)
        thrust = float(np.linalg.norm(t_vec))
        thrust = min(max(thrust, 4 * p.kw * self.v_min), 4 * p.kw * self.v_max)

        # differential flatness: desired frame, rate and angular-acceleration feed-forward
        z_b = -t_vec / np.linalg.norm(t_vec)
        x_c = np.array([math.cos(ref.yaw), math.sin(ref.yaw), 0.0])
        y_b = _cross(z_b, x_c)
        y_b /= math.sqrt(float(y_b @ y_b))
        x_b = _cross(y_b, z_b)
        R_des = np.column_stack([x_b, y_b, z_b])
        zj = float(z_b @ ref.jerk)
        p_ff = float(y_b @ ref.jerk) / thrust
        q_ff = -float(x_b @ ref.jerk) / thrust
        phi_d = math.atan2(R_des[2, 1], R_des[2, 2])
        theta_d = -math.asin(max(-1.0, min(1.0, R_des[2, 0])))
        r_ff = (ref.yaw_rate * math.cos(theta_d) - math.sin(phi_d) * q_ff) / math.cos(phi_d)
        pdot_ff = r_ff * q_ff + (2 * p_ff * zj + float(y_b @ ref.snap)) / thrust
        qdot_ff = -r_ff * p_ff + (2 * q_ff * zj - float(x_b @ ref.snap)) / thrust
        omega_ff = np.array([p_ff, q_ff, r_ff])
        alpha_ff = np.array([pdot_ff, qdot_ff, ref.yaw_acc])   # yaw: psi'' (small-tilt approximation)

        # attitude and rate loops
        e_R = 0.5 * _vee(R_des.T @ R - R.T @ R_des)
        omega_des = -self._katt * e_R + R.T @ R_des @ omega_ff
        alpha_des = self._krate * (omega_des - m.rates) + alpha_ff

        # inner loop: INDI on angular acceleration, increments on the filtered rotor speeds
        d_alpha = alpha_des - ang_acc_f
        d_roll = float(S_ROLL @ v_f) + self.inertia[0] * d_alpha[0] / p.kp
        d_pitch = float(S_PITCH @ v_f) + self.inertia[1] * d_alpha[1] / p.kq
        # yaw moment right after the command: kr1 sum(s w) + kr2 sum(s (w_cmd - w)) / tau; the
        # measured alpha_f already holds kr2 sum(s w'_f), which a zero increment would remove
        yaw_dw = (self.inertia[2] * d_alpha[2] + p.kr2 * float(S_YAW @ w_dot_f)) / self._g_yaw
        # in w^2, the same yaw differential per rotor: sum(s dw) ~ c sum(1 / (2 w))
        d_yaw = float(S_YAW @ v_f) + 4.0 * yaw_dw / float(np.sum(0.5 / w_f))
        v_cmd, saturated = self.mix(thrust / p.kw, d_roll, d_pitch, d_yaw)

        w_target = np.sqrt(v_cmd)
        w_cmd = m.rotor_rpm + self.g.rotor_lead * (w_target - m.rotor_rpm)
        w_cmd = np.clip(w_cmd, self.lim.w_min, self.lim.w_max)
        u = np.clip(self.lim.to_u(w_cmd), 0.0, 1.0)
        return TrackerOutput(u, w_cmd, thrust, R_des, alpha_des, saturated)

    def _limit_tilt(self, t_vec: np.ndarray) -> np.ndarray:
        """Keep an upward thrust of at least 0.3 g and a tilt below max_tilt_deg."""
        t = t_vec.copy()
        t[2] = min(t[2], -0.3 * self.p.gravity)
        horiz = math.hypot(t[0], t[1])
        limit = -t[2] * self._tan_tilt
        if horiz > limit:
            t[0:2] *= limit / horiz
        return t

    def mix(self, total: float, d_roll: float, d_pitch: float, d_yaw: float) -> tuple[np.ndarray, bool]:
        """Sum of w^2 and the three w^2 differentials -> (4,) w^2 within limits, saturated flag.

        Priority: roll/pitch, then collective, then yaw (the four sign patterns are orthogonal,
        so each part is set without disturbing the ones before it)."""
        span = self.v_max - self.v_min
        saturated = False
        rp = 0.25 * (S_ROLL * d_roll + S_PITCH * d_pitch)
        spread = rp.max() - rp.min()
        if spread > span:
            rp *= span / spread
            saturated = True
        collective = 0.25 * total
        lo, hi = self.v_min - rp.min(), self.v_max - rp.max()
        if not lo <= collective <= hi:
            collective = min(max(collective, lo), hi)
            saturated = True
        base = collective + rp
        yaw = 0.25 * S_YAW * d_yaw
        k = 1.0
        for b, y in zip(base, yaw):
            if y > 0 and b + y > self.v_max:
                k = min(k, (self.v_max - b) / y)
            elif y < 0 and b + y < self.v_min:
                k = min(k, (self.v_min - b) / y)
        if k < 1.0:
            saturated = True
        v = np.clip(base + max(k, 0.0) * yaw, self.v_min, self.v_max)
        return v, saturated
