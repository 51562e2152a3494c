"""A short reproducible Bebop flight with synthetic sensors, to test and benchmark the estimators.

The flight is flown in quad_model's BatchSimulator (B = 1) by a small state-feedback pilot on
the TRUE state (it is an excitation source for the estimators, not a flight controller), and
the sensors are synthesized from the recorded ground truth: IMU (specific force and gyro with
white noise and constant bias), rotor speeds with noise, and mocap poses with latency, noise
and dropouts, exactly as the graph's plant and mock OptiTrack are meant to produce them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from scipy.spatial.transform import Rotation

from quad_model import BatchSimulator, VehicleParams, Disturbance, hover_rpm, hover_state
from quad_model.dynamics import specific_force
from quad_model.frames import body_velocity, euler_to_quat, rotation_matrix
from quad_model.params import RotorLimits

Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray, float]]


def figure_eight(center=(0.0, 0.0, -1.5), size: float = 0.8, period: float = 4.0,
                 yaw_amplitude: float = 0.4) -> Reference:
    """Reference t [s] -> (position (3,) [m], velocity (3,), acceleration (3,), yaw [rad]):
    a horizontal figure eight with a slow vertical and yaw oscillation (~1.3 m/s peak)."""
    c = np.asarray(center, dtype=float)
    om = 2.0 * np.pi / period

    def ref(t: float):
        s1, c1, s2, c2 = np.sin(om * t), np.cos(om * t), np.sin(2 * om * t), np.cos(2 * om * t)
        s3, c3 = np.sin(0.5 * om * t), np.cos(0.5 * om * t)
        p = c + np.array([size * s1, 0.5 * size * s2, 0.2 * s3])
        v = np.array([size * om * c1, size * om * c2, 0.1 * om * c3])
        a = np.array([-size * om ** 2 * s1, -2 * size * om ** 2 * s2, -0.05 * om ** 2 * s3])
        return p, v, a, yaw_amplitude * np.sin(0.25 * om * t)

    return ref


def hover_at(position=(0.0, 0.0, -1.5)) -> Reference:
    """Reference that holds ``position`` [m] with zero yaw."""
    p = np.asarray(position, dtype=float)
    z = np.zeros(3)
    return lambda t: (p, z, z, 0.0)


def pilot(params: VehicleParams, lim: RotorLimits, reference: Reference,
          moment_feedforward: Callable[[float], np.ndarray] | None = None):
    """Policy (t, x (1, 16)) -> u (1, 4): position PD -> attitude PD -> moments -> rotor mixing.

    ``moment_feedforward(t)`` (3,) [N m] is subtracted from the commanded moments, so the pilot
    can hold hover under a known external moment (the estimators never see it).
    """
    I = params.inertia
    wh = hover_rpm(params)
    g = params.gravity
    # rows: thrust, roll, pitch, yaw patterns of w_i^2 (yaw through kr1 linearized at hover)
    mix = np.array([[1, 1, 1, 1], [1, -1, -1, 1], [1, 1, -1, -1], [-1, 1, -1, 1]], dtype=float)
    mix_inv = np.linalg.inv(mix)

    def policy(t: float, x: np.ndarray) -> np.ndarray:
        s = x[0]
        p_ref, v_ref, a_ref, yaw_ref = reference(t)
        a_des = a_ref - 3.0 * (s[0:3] - p_ref) - 3.0 * (s[3:6] - v_ref)
        cy, sy = np.cos(s[8]), np.sin(s[8])
        ax, ay = cy * a_des[0] + sy * a_des[1], -sy * a_des[0] + cy * a_des[1]
        up = g - a_des[2]
        theta_d = np.arctan2(-ax, up)
        phi_d = np.arctan2(ay * np.cos(theta_d), up)
        e = s[6:9] - np.array([phi_d, theta_d, yaw_ref])
        e[2] = (e[2] + np.pi) % (2 * np.pi) - np.pi
        om = s[9:12]
        m = I * (-np.array([120.0, 120.0, 30.0]) * e - np.array([18.0, 18.0, 10.0]) * om) + np.cross(om, I * om)
        if moment_feedforward is not None:
            m = m - moment_feedforward(t)
        vb = body_velocity(s[6:9], s[3:6])
        thrust = up / max(0.5, np.cos(s[6]) * np.cos(s[7]))
        rows = np.array([thrust / params.kw,
                         (m[0] - params.kpv * vb[1]) / params.kp,
                         (m[1] - params.kqv * vb[0]) / params.kq,
                         (m[2] + params.krr * om[2]) * 2.0 * wh / params.kr1])
        w_des = np.sqrt(np.clip(mix_inv @ rows, lim.w_min ** 2, lim.w_max ** 2))
        # proportional rotor-speed loop: halves the 60 ms rotor lag the attitude loop sees
        w_cmd = w_des + 1.0 * (w_des - s[12:16])
        return lim.to_u(w_cmd)[None, :]

    return policy


@dataclass(frozen=True)
class Flight:
    """Ground truth at the simulator step: t (K,) [s], x (K, 16) (quad_model.state layout)."""

    t: np.ndarray
    x: np.ndarray
    m_ext: np.ndarray   # (K, 3) [N m] external moment acting at each sample


def fly_reference(params: VehicleParams, reference: Reference, duration: float, limits: str = "hover",
        m_ext: Callable[[float], np.ndarray] | None = None, feedforward: bool = True,
        dt: float = 1e-3) -> Flight:
    """Fly the pilot along ``reference`` for ``duration`` [s]; ``m_ext(t)`` (3,) [N m] is applied
    to the plant (and fed forward by the pilot when ``feedforward``). Raises if the flight crashes."""
    lim = params.limits(limits)
    p0, _, _, yaw0 = reference(0.0)
    x0 = hover_state(params, position=p0, yaw=yaw0)[None]
    moment_fn = None if m_ext is None else (lambda t, x: np.asarray(m_ext(t), float)[None])
    pol = pilot(params, lim, reference, m_ext if (m_ext is not None and feedforward) else None)
    res = BatchSimulator(params, lim, dt=dt).run(x0, pol, duration, control_period=2e-3,
                                                 disturbance=Disturbance(moment_fn=moment_fn), record_every=1)
    if res.crashed[0]:
        raise RuntimeError(f"synthetic flight crashed at t={res.crash_time[0]:.3f} s: {res.crash_reason[0]}")
    t = res.t
    mx = np.zeros((t.size, 3)) if m_ext is None else np.array([m_ext(tt) for tt in t])
    return Flight(t=t, x=res.x[:, 0], m_ext=mx)


@dataclass(frozen=True)
class ImuSamples:
    """t (N,) [s]; specific_force (N, 3) FRD [m/s^2]; gyro (N, 3) [rad/s]; rpm (N, 4) measured."""

    t: np.ndarray
    specific_force: np.ndarray
    gyro: np.ndarray
    rpm: np.ndarray
    index: np.ndarray  # (N,) index into the flight's samples


def synthesize_imu(flight: Flight, params: VehicleParams, rng: np.random.Generator, rate: float = 500.0,
                   accel_noise_std: float = 0.05, gyro_noise_std: float = 0.003, rpm_noise_std: float = 10.0,
                   accel_bias=(0.15, -0.1, 0.2), gyro_bias=(0.01, -0.02, 0.015)) -> ImuSamples:
    """IMU and rotor speed samples every 1/rate [s] on the flight's grid, with noise and constant bias.

    Noise defaults are the graph's default sensors (flight_bringup defaults.yaml); the biases are
    larger than its defaults, to make the filters find them."""
    step = int(round(1.0 / (rate * (flight.t[1] - flight.t[0]))))
    idx = np.arange(0, flight.t.size, step)
    x = flight.x[idx]
    n = idx.size
    f = specific_force(x, params) + np.asarray(accel_bias) + accel_noise_std * rng.standard_normal((n, 3))
    w = x[:, 9:12] + np.asarray(gyro_bias) + gyro_noise_std * rng.standard_normal((n, 3))
    rpm = x[:, 12:16] + rpm_noise_std * rng.standard_normal((n, 4))
    return ImuSamples(t=flight.t[idx], specific_force=f, gyro=w, rpm=rpm, index=idx)


@dataclass(frozen=True)
class MocapPoses:
    """stamp (M,) capture time [s]; arrival (M,) [s]; position (M, 3) NED; quaternion (M, 4) (x, y, z, w)."""

    stamp: np.ndarray
    arrival: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray


def synthesize_mocap(flight: Flight, rng: np.random.Generator, rate: float = 120.0, latency: float = 0.01,
                     position_std: float = 1e-3, attitude_std: float = np.deg2rad(0.2),
                     dropouts: tuple[tuple[float, float], ...] = ()) -> MocapPoses:
    """Poses captured at ~rate (on the flight's time grid), noisy, arriving ``latency`` later;
    none captured inside the (start, end) [s] intervals of ``dropouts``."""
    dt = flight.t[1] - flight.t[0]
    idx = np.unique(np.round(np.arange(0.0, flight.t[-1], 1.0 / rate) / dt).astype(int))
    t = flight.t[idx]
    keep = np.ones(idx.size, dtype=bool)
    for a, b in dropouts:
        keep &= ~((t >= a) & (t < b))
    idx, t = idx[keep], t[keep]
    x = flight.x[idx]
    m = idx.size
    pos = x[:, 0:3] + position_std * rng.standard_normal((m, 3))
    noise = Rotation.from_rotvec(attitude_std * rng.standard_normal((m, 3)))
    true = Rotation.from_quat(euler_to_quat(x[:, 6:9]))
    quat = (true * noise).as_quat()
    return MocapPoses(stamp=t, arrival=t + latency, position=pos, quaternion=quat)


def feed_ekf(ekf, imu: ImuSamples, mocap: MocapPoses, arrival: np.ndarray | None = None,
             after_sample: Callable[[int], None] | None = None) -> list:
    """Feed a ``MocapImuEkf`` the imu samples and the poses interleaved by arrival time [s] (the
    poses' own by default; a pose arriving at a sample's stamp comes first) -> its estimate, or
    None, at each imu sample. ``after_sample(k)`` runs after sample k went in."""
    arrival = mocap.arrival if arrival is None else arrival
    order = np.argsort(arrival, kind="stable")
    j, out = 0, []
    for k, tk in enumerate(imu.t):
        while j < order.size and arrival[order[j]] <= tk:
            i = order[j]
            ekf.add_pose(mocap.stamp[i], mocap.position[i], mocap.quaternion[i])
            j += 1
        out.append(ekf.add_imu(tk, imu.specific_force[k], imu.gyro[k]))
        if after_sample is not None:
            after_sample(k)
    return out


def attitude_error(euler_est: np.ndarray, euler_true: np.ndarray) -> np.ndarray:
    """(N, 3), (N, 3) ZYX Euler [rad] -> (N,) angle [rad] of the rotation between them."""
    Re, Rt = rotation_matrix(euler_est), rotation_matrix(euler_true)
    c = (np.einsum("nij,nij->n", Re, Rt) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))
