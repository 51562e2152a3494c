"""The lockstep graph's loop without ROS, for many vehicles at once: per vehicle the plant core
with its sensors and inline mocap, the EKF and the moment estimator, all the pure cores the
graph's nodes wrap, run tick by tick in the order a lockstep tick runs them (mocap poses
released, then imu and rotor speeds, the EKF's state, the moment estimate from gyro, rotor
speeds and the state's body velocity, the G&CNet's command, the plant's step). The network is
evaluated once per tick for all vehicles.

The robustness maps use it for the gaps that act through the estimator (mocap latency, sensor
noise), which the batch simulator's true-state loop cannot show. A tick costs ~0.3 ms per
vehicle, ~100x the batch simulator's per-vehicle cost, so only those axes fly here.

Pure (no rclpy).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcnet_controller.policy import GcnetPolicy
from quad_model import hover_command, load_params
from quad_model.crash import CrashRules
from quad_model.dynamics import MATH_OPS, rotation_entries
from quad_model.frames import quat_to_euler_one
from quad_model.params import RotorLimits
from quad_sim.mocap import MocapCore
from quad_sim.plant import PlantCore
from quad_sim.config_check import checked_disturbances, checked_mocap, checked_sensors
from state_estimator.ekf import EkfConfig, MocapImuEkf
from state_estimator.moment_estimator import MomentEstimator, MomentEstimatorConfig


@dataclass
class LoopResult:
    """t (K,) [s] tick times; truth (K, B, 16) true states; crashed (B,); crash_time (B,) [s]
    (nan: none); energy (B,) integral of ||u||^2 dt of the network's commands [s]."""

    t: np.ndarray
    truth: np.ndarray
    crashed: np.ndarray
    crash_time: np.ndarray
    energy: np.ndarray


class _Vehicle:
    """One vehicle's plant, mocap, EKF and moment estimator, configured as the graph's nodes are
    from a scenario's ``sensors``, ``mocap``, ``disturbances`` and ``estimator`` sections."""

    def __init__(self, x0: np.ndarray, raw: dict, limits: RotorLimits, seed: int, tick: float, crash: CrashRules):
        p = load_params()
        self.core = PlantCore(p, limits, x0, tick / 2, 2, checked_disturbances(raw.get("disturbances")),
                              checked_sensors(raw.get("sensors")), crash, seed=seed)
        mocap = {k: v for k, v in (raw.get("mocap") or {}).items() if k != "inline"}
        self.mocap = MocapCore(checked_mocap(mocap), np.random.default_rng([seed, 2]))
        est = raw.get("estimator") or {}   # the scenario's extra EKF / moment estimator parameters
        self.ekf = MocapImuEkf(EkfConfig.load(p.gravity, **(est.get("ekf") or {})))
        self.moment = MomentEstimator(p, MomentEstimatorConfig.load(**(est.get("moment") or {})))

    def inputs(self) -> tuple[np.ndarray, np.ndarray] | None:
        """This tick's (16,) estimated state with measured rotor speeds and (3,) moment estimate,
        or None while the EKF has no estimate (the controller answers with hover trim)."""
        r = self.core.readings()
        for pose in self.mocap.tick(r.t, r.truth[0:3], r.truth[6:9]):
            self.ekf.add_pose(pose.stamp, pose.position, pose.quaternion)
        est = self.ekf.add_imu(r.t, r.accel, r.gyro)
        if est is None:
            return None
        m = self.moment.update(r.t, r.gyro, r.rotors, est.velocity_body).m_ext
        euler = quat_to_euler_one(*est.quaternion.tolist())
        R = np.array(rotation_entries(*euler, MATH_OPS))   # body -> world, as the controllers turn state/odom
        x = np.concatenate([est.position, R @ est.velocity_body, euler, est.body_rates, r.rotors])
        return x, m


def fly_estimated(policy: GcnetPolicy, x0: np.ndarray, raws: list[dict], duration: float,
                  crash: CrashRules, seed: int = 0, tick: float = 0.002) -> LoopResult:
    """Fly vehicle b from x0[b] (16,) (positions relative to the hover target at the origin) in
    the plant, sensors and mocap of scenario mapping raws[b] for ``duration`` [s] under the hover
    G&CNet ``policy``; seed + b seeds vehicle b's noise. -> the true states at every tick."""
    B = len(x0)
    lim = policy.limits
    vehicles = [_Vehicle(np.asarray(x0[b], float), raws[b], lim, seed + b, tick, crash) for b in range(B)]
    trim = hover_command(load_params(), lim)
    n = int(round(duration / tick))
    truth = np.empty((n + 1, B, 16))
    crashed = np.zeros(B, dtype=bool)
    crash_time = np.full(B, np.nan)
    energy = np.zeros(B)
    for k in range(n):
        truth[k] = [v.core.x for v in vehicles]
        u = np.full((B, 4), trim)
        ready, rows = [], []
        for b, v in enumerate(vehicles):
            if crashed[b]:
                continue
            got = v.inputs()
            if got is not None:
                ready.append(b)
                rows.append(np.concatenate(got) if policy.adaptive else got[0])
        if ready:
            out = np.asarray(policy(np.array(rows)), dtype=float)
            u[ready] = out
            energy[ready] += np.sum(out * out, axis=1) * tick
        for b, v in enumerate(vehicles):
            if not crashed[b] and v.core.step(u[b]):
                crashed[b] = True
                crash_time[b] = (k + 1) * tick
    truth[n] = [v.core.x for v in vehicles]
    return LoopResult(np.arange(n + 1) * tick, truth, crashed, crash_time, energy)
