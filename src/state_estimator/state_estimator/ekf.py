"""Error-state EKF fusing IMU (prediction) and motion-capture poses (update), latency handled.

State. Nominal (16): position p (3) world NED [m], velocity v (3) world [m/s], attitude q (4)
unit quaternion (x, y, z, w) body FRD -> world NED, accelerometer bias b_a (3) [m/s^2], gyro
bias b_g (3) [rad/s]. Error state (15): dp, dv, dtheta, db_a, db_g, where the attitude error
dtheta is a rotation vector in the BODY frame (R_true = R Exp(dtheta)): an error-state
("multiplicative") filter keeps the quaternion unit and the covariance 15 x 15, without the
singularities of Euler angles.

Prediction from IMU sample k over (t_{k-1}, t_k] with the mean of samples k-1 and k
(specific force f FRD [m/s^2], gyro w [rad/s]): a = R (f - b_a) + g e_z, q <- q Exp((w - b_g) dt).

Latency. Poses carry their CAPTURE stamp s. The filter keeps a history of IMU inputs and of the
state after each of them; a pose is applied by rewinding to s (the stored state before s,
propagated the fraction of an IMU interval up to s), updating there, and re-propagating the
stored inputs to the newest sample.

Determinism. A pose with capture stamp s is applied at the first IMU sample whose stamp is
>= s + mocap_apply_delay, poses due at one sample in order of s. Thus the output at sample k
depends only on the IMU samples up to k and on the poses with s + delay <= t_k, never on the
order in which messages arrived; a pose that arrives after its sample was processed is
dropped and counted (``stats.poses_late``): raise the delay above the mocap latency.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import outputs as out
from .config import EKF_SECTION, ConfigError, dataclass_from_mapping, node_parameters, require_positive
from .pose_update import MEASURED, pose_updater
from .propagation import propagator

_RATE_VARIANCES = tuple(6 * i + i for i in range(3, 6))   # the rates' diagonal in the flat 6 x 6 twist covariance
_MEAS_IX = np.ix_(MEASURED, MEASURED)   # the error-state entries a pose measures: dp, dtheta


class InputRejected(ValueError):
    """A sample was not used (non-finite, out of order, malformed); the message says why."""


@dataclass(frozen=True)
class EkfConfig:
    """EKF tuning. Noise as continuous densities; all times in seconds (see config/estimators.yaml)."""

    gravity: float                   # m/s^2, from quad_model's parameters
    accel_noise_density: float       # m/s^2/sqrt(Hz)
    gyro_noise_density: float        # rad/s/sqrt(Hz)
    accel_bias_random_walk: float    # m/s^3/sqrt(Hz)
    gyro_bias_random_walk: float     # rad/s^2/sqrt(Hz)
    mocap_position_std: float        # m
    mocap_attitude_std: float        # rad
    mocap_apply_delay: float         # s
    history_duration: float          # s
    compensate_latency: bool
    init_velocity_std: float         # m/s
    init_accel_bias_std: float       # m/s^2
    init_gyro_bias_std: float        # rad/s
    max_imu_gap: float               # s

    def __post_init__(self) -> None:
        require_positive(self, "gravity", "accel_noise_density", "gyro_noise_density", "accel_bias_random_walk",
                         "gyro_bias_random_walk", "mocap_position_std", "mocap_attitude_std",
                         "history_duration", "init_velocity_std", "init_accel_bias_std",
                         "init_gyro_bias_std", "max_imu_gap")
        if self.mocap_apply_delay < 0.0:
            raise ConfigError(f"EkfConfig.mocap_apply_delay must be >= 0, got {self.mocap_apply_delay}")
        if self.history_duration <= self.mocap_apply_delay:
            raise ConfigError(f"EkfConfig.history_duration ({self.history_duration} s) must exceed "
                              f"mocap_apply_delay ({self.mocap_apply_delay} s): poses are applied from history")

    @classmethod
    def load(cls, gravity: float, path: str | os.PathLike | None = None, **overrides: Any) -> "EkfConfig":
        """Defaults of config/estimators.yaml (or ``path``), with keyword overrides."""
        data = node_parameters(EKF_SECTION, path)
        unknown = sorted(set(overrides) - set(data))
        if unknown:
            raise ConfigError(f"unknown EKF parameter(s) {unknown}; known: {sorted(data)}")
        data.update(overrides)
        return dataclass_from_mapping(cls, data, str(path or "estimators.yaml"), gravity=float(gravity))


@dataclass
class EkfStats:
    """Counters of what happened to the inputs."""

    imu_used: int = 0
    imu_rejected: int = 0
    poses_queued: int = 0
    poses_applied: int = 0
    poses_rejected: int = 0    # non-finite or malformed
    poses_late: int = 0        # arrived after the imu sample at which they were due
    poses_stale: int = 0       # capture stamp older than the kept history
    poses_duplicate: int = 0   # a second pose with a stamp already queued
    resets: int = 0            # imu stamp gaps longer than max_imu_gap


@dataclass(frozen=True)
class EkfEstimate:
    """The filter's output at one imu stamp. Vectors (3,), quaternion (4,) (x, y, z, w)."""

    stamp: float                 # s, the imu stamp
    position: np.ndarray         # m, world NED
    velocity_world: np.ndarray   # m/s
    velocity_body: np.ndarray    # m/s, FRD
    quaternion: np.ndarray       # body FRD -> world NED
    euler: np.ndarray            # rad, ZYX (phi, theta, psi)
    body_rates: np.ndarray       # rad/s, bias-corrected gyro
    accel_bias: np.ndarray       # m/s^2
    gyro_bias: np.ndarray        # rad/s
    covariance: np.ndarray = field(repr=False)  # (15, 15) of (dp, dv, dtheta_body, db_a, db_g)
    rotation: np.ndarray = field(repr=False)    # (3, 3) body to world, of ``quaternion``
    outputs: np.ndarray = field(repr=False)     # (N_OUT,) the vector of state_estimator.outputs behind them

    def pose_covariance(self) -> np.ndarray:
        """(6, 6) covariance of (position, attitude error about the body axes)."""
        return self.covariance[_MEAS_IX]

    def pose_covariance_world(self) -> np.ndarray:
        """(6, 6) covariance of (position, attitude error about the world axes), as Odometry carries it."""
        return self.outputs[out.POSE_COVARIANCE].reshape(6, 6)

    def twist_covariance(self, gyro_noise_var: float) -> np.ndarray:
        """(6, 6) covariance of (body velocity, body rates); ``gyro_noise_var`` per sample [rad^2/s^2]."""
        cov = self.outputs[out.TWIST_COVARIANCE].copy()
        for i in _RATE_VARIANCES:   # scalar adds: the node's per-tick path (fancy indexing costs ~3 us)
            cov[i] += gyro_noise_var
        return cov.reshape(6, 6)


class _Entry:
    """One imu sample of the history: its stamp, the mean input over the interval ending here,
    the raw sample, and the state after propagating to its stamp (None before initialization)."""

    __slots__ = ("t", "f", "w", "f_mid", "w_mid", "x", "P")

    def __init__(self, t: float, f: np.ndarray, w: np.ndarray, f_mid, w_mid):
        self.t, self.f, self.w, self.f_mid, self.w_mid = t, f, w, f_mid, w_mid
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None


class _Ahead:
    """A pending pose applied ahead of its apply tick: the state just after it at its capture stamp
    s (x, P), and the states of the samples after ``base`` (the last sample at or before s)
    re-propagated from there so far (``states``, in order)."""

    __slots__ = ("s", "base", "x", "P", "states")

    def __init__(self, s: float, base: _Entry, x: np.ndarray, P: np.ndarray):
        self.s, self.base, self.x, self.P = s, base, x, P
        self.states: list[tuple[np.ndarray, np.ndarray]] = []


class MocapImuEkf:
    """Latency-compensating error-state EKF. Feed ``add_imu`` at the imu rate and ``add_pose`` as
    poses arrive (any order); ``add_imu`` returns the estimate at that imu stamp once initialized."""

    def __init__(self, config: EkfConfig, compiled: bool | None = None):
        """``compiled``: the prediction step, the pose update and the outputs in C (None: where a C
        compiler is at hand, unless FLIGHT_COMPILED=0) or in numpy and Python floats (False); the
        results are the same (state_estimator.propagation, .pose_update, .outputs)."""
        self.config = config
        self.stats = EkfStats()
        c = config
        self._q_diag = np.concatenate([np.zeros(3), np.full(3, c.accel_noise_density ** 2),
                                       np.full(3, c.gyro_noise_density ** 2),
                                       np.full(3, c.accel_bias_random_walk ** 2),
                                       np.full(3, c.gyro_bias_random_walk ** 2)])
        self._p0_diag = np.concatenate([np.full(3, c.mocap_position_std ** 2), np.full(3, c.init_velocity_std ** 2),
                                        np.full(3, c.mocap_attitude_std ** 2), np.full(3, c.init_accel_bias_std ** 2),
                                        np.full(3, c.init_gyro_bias_std ** 2)])
        # the prediction over one imu interval: ~1,700 a second (500 Hz and the history re-propagated
        # at every pose)
        self._propagate, self.propagation_impl = propagator(c.gravity, np.diag(self._q_diag), compiled)
        self._outputs, self.outputs_impl = out.outputs_kernel(compiled)
        # a pose's variances (position, attitude) [m^2, rad^2]
        r_diag = np.concatenate([np.full(3, c.mocap_position_std ** 2), np.full(3, c.mocap_attitude_std ** 2)])
        self._pose_update, self.update_impl = pose_updater(r_diag, compiled)
        self.reset()

    def reset(self) -> None:
        """Forget everything but the counters; the next applied pose initializes again."""
        self._hist: list[_Entry] = []
        self._pending: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._anchor: tuple[float, np.ndarray, np.ndarray] | None = None  # last update (s, x, P)
        self._ahead: _Ahead | None = None   # the earliest pending pose, applied ahead (prepare)
        self._initialized = False

    @property
    def initialized(self) -> bool:
        """True once a pose has been applied (and no reset since)."""
        return self._initialized

    @property
    def last_stamp(self) -> float | None:
        """Stamp of the newest accepted imu sample [s]."""
        return self._hist[-1].t if self._hist else None

    # ---------------------------------------------------------------- inputs
    def add_pose(self, stamp: float, position: np.ndarray, quaternion: np.ndarray) -> bool:
        """Queue a pose with CAPTURE ``stamp`` [s], position (3,) NED [m], quaternion (4,) (x, y, z, w).

        Returns False for a pose that can no longer be applied (late, duplicate); raises
        InputRejected for a malformed one. Either way the counters say so.
        """
        pos = np.asarray(position, dtype=float).reshape(-1)
        quat = np.asarray(quaternion, dtype=float).reshape(-1)
        problem = None
        if pos.shape != (3,) or quat.shape != (4,):
            problem = f"position must have 3 and quaternion 4 entries, got {pos.shape} and {quat.shape}"
        elif not (math.isfinite(stamp) and np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
            problem = f"non-finite pose (stamp {stamp}, position {pos}, quaternion {quat})"
        elif not 0.5 < float(np.linalg.norm(quat)) < 1.5:
            problem = f"quaternion {quat} is far from unit norm ({np.linalg.norm(quat):.3g})"
        if problem:
            self.stats.poses_rejected += 1
            raise InputRejected(f"pose rejected: {problem}")
        last = self.last_stamp
        if last is not None and last >= stamp + self.config.mocap_apply_delay:
            self.stats.poses_late += 1
            return False
        if stamp in self._pending:
            self.stats.poses_duplicate += 1
            return False
        self._pending[stamp] = (pos, quat / np.linalg.norm(quat))
        self.stats.poses_queued += 1
        return True

    def add_imu(self, stamp: float, specific_force: np.ndarray, gyro: np.ndarray) -> EkfEstimate | None:
        """Take the imu sample at ``stamp`` [s]: specific force (3,) FRD [m/s^2], gyro (3,) [rad/s].

        Returns the estimate at ``stamp``, or None before the first pose has been applied.
        Raises InputRejected (and counts it) for a non-finite or out-of-order sample, which
        leaves the filter as it was.
        """
        f = np.asarray(specific_force, dtype=float).reshape(-1)
        w = np.asarray(gyro, dtype=float).reshape(-1)
        problem = None
        last = self.last_stamp
        if f.shape != (3,) or w.shape != (3,):
            problem = f"specific force and gyro must have 3 entries, got {f.shape} and {w.shape}"
        elif not (math.isfinite(stamp) and math.isfinite(float(f @ f)) and math.isfinite(float(w @ w))):
            problem = f"non-finite sample (stamp {stamp}, specific force {f}, gyro {w})"
        elif last is not None and stamp <= last:
            problem = f"stamp {stamp:.6f} s is not after the previous imu stamp {last:.6f} s"
        if problem:
            self.stats.imu_rejected += 1
            raise InputRejected(f"imu sample rejected: {problem}")
        if last is not None and stamp - last > self.config.max_imu_gap:
            # a time jump (paused or restarted plant): propagating across it would be fiction
            self.stats.resets += 1
            pending = {s: v for s, v in self._pending.items() if s >= last}
            self.reset()
            self._pending = pending
            last = None
        self.stats.imu_used += 1
        if last is None:
            entry = _Entry(stamp, f, w, None, None)
        else:
            prev = self._hist[-1]
            entry = _Entry(stamp, f, w, 0.5 * (prev.f + f), 0.5 * (prev.w + w))
            if prev.x is not None:
                entry.x, entry.P = self._propagate(prev.x, prev.P, entry.f_mid, entry.w_mid, stamp - prev.t)
        self._hist.append(entry)
        self._apply_due_poses(stamp)
        self._trim(stamp)
        return self._estimate(entry) if entry.x is not None else None

    def estimate(self) -> EkfEstimate | None:
        """The estimate at the newest imu stamp (None before initialization)."""
        if not self._hist or self._hist[-1].x is None:
            return None
        return self._estimate(self._hist[-1])

    # ---------------------------------------------------------------- internals
    def _apply_due_poses(self, now: float) -> None:
        delay = self.config.mocap_apply_delay
        due = sorted(s for s in self._pending if now >= s + delay)
        for s in due:
            pos, quat = self._pending.pop(s)
            if not self.config.compensate_latency:
                s = now  # the naive filter: the pose is taken as a measurement of this tick
            self._apply_pose(s, pos, quat)

    def _apply_pose(self, s: float, pos: np.ndarray, quat: np.ndarray) -> None:
        hist = self._hist
        ahead, self._ahead = self._ahead, None
        if s < hist[0].t:
            self.stats.poses_stale += 1
            return
        j = self._base_index(ahead) if ahead is not None and ahead.s == s else -1
        if j < 0:   # nothing worked out ahead (prepare): all of it now
            j = self._index_at(s)
            ahead = _Ahead(s, hist[j], *self._updated_at(s, pos, quat, j))
        self._ahead_more(ahead, j)   # the samples not re-propagated yet: all, or those since prepare
        for e, (x, P) in zip(hist[j + 1:], ahead.states):
            e.x, e.P = x, P
        if j == len(hist) - 1:
            # s is the newest stamp itself: the state there is the updated one
            hist[j].x, hist[j].P = ahead.x, ahead.P
        self._initialized = True
        self.stats.poses_applied += 1
        self._anchor = (s, ahead.x, ahead.P)

    def _updated_at(self, s: float, pos: np.ndarray, quat: np.ndarray, j: int) -> tuple[np.ndarray, np.ndarray]:
        """The state and covariance at s just after the pose there; hist[j] is the last sample at or
        before s. Changes nothing (the first pose initializes: the state is the pose)."""
        hist = self._hist
        if not self._initialized:
            return np.concatenate([pos, np.zeros(3), quat, np.zeros(6)]), np.diag(self._p0_diag)
        a = self._anchor
        if a is not None and a[0] >= hist[j].t:
            # an earlier update inside this same interval: start from it, not from before it
            t0, x, P = a
        else:
            t0, x, P = hist[j].t, hist[j].x, hist[j].P
        if s > t0:
            nxt = hist[j + 1]
            x, P = self._propagate(x, P, nxt.f_mid, nxt.w_mid, s - t0)
        return self._pose_update(x, P, pos, quat)

    def _index_at(self, s: float) -> int:
        """The index of the last sample at or before s (the history holds one)."""
        hist = self._hist
        j = len(hist) - 1
        while hist[j].t > s:
            j -= 1
        return j

    def _base_index(self, ahead: "_Ahead") -> int:
        """Where the sample the pose of ``ahead`` starts from is in the history now (-1: gone)."""
        hist = self._hist
        j = len(hist) - 1
        while j >= 0 and hist[j] is not ahead.base:
            j -= 1
        return j

    def _ahead_more(self, ahead: "_Ahead", j: int, limit: int | None = None) -> bool:
        """Re-propagate the samples after hist[j] not yet covered by ``ahead`` (at most ``limit``
        of them), in one chain from the last one covered or from the update at s; False when none
        is left."""
        hist = self._hist
        k0 = j + 1 + len(ahead.states)
        rest = hist[k0:] if limit is None else hist[k0:k0 + limit]
        if not rest:
            return False
        (x, P), t0 = (ahead.states[-1], hist[k0 - 1].t) if ahead.states else ((ahead.x, ahead.P), ahead.s)
        ts = [t0] + [e.t for e in rest]
        dt = np.array([b - a for a, b in zip(ts, ts[1:])])
        ahead.states.extend(self._propagate.chain(x, P, np.array([e.f_mid for e in rest]),
                                                  np.array([e.w_mid for e in rest]), dt))
        return True

    def prepare(self) -> bool:
        """Do one step of the work the earliest pending pose will need when it falls due; -> True
        when a step was done (call again), False when there is nothing to do now.

        With latency compensation, a pose is applied at its capture stamp s and the stored inputs
        after s are propagated again up to the newest sample: at the pose's apply tick that is ~10
        propagations (20 ms of 500 Hz samples) on top of the tick's one. Called while the
        process would otherwise wait (``FlightNode.work_ahead``), this applies the pose ahead on a
        copy of the states after s, one sample per call, and its apply tick only installs the
        result. The operations are the same, in the same order, so every output is bit for bit
        what it is without ``prepare`` (tests/unit/test_ekf.py); an earlier pose arriving, a
        reset or a pose applied first make the work ahead void, and it is started again.
        """
        if not self.config.compensate_latency or not self._pending or not self._hist:
            return False
        s = min(self._pending)
        hist = self._hist
        ahead = self._ahead
        if ahead is not None and ahead.s == s:
            j = self._base_index(ahead)
            if j >= 0:
                return self._ahead_more(ahead, j, limit=1)
        if not hist[0].t <= s <= hist[-1].t:
            return False    # stale (counted when due), or its sample has not come yet
        j = self._index_at(s)
        pos, quat = self._pending[s]
        self._ahead = _Ahead(s, hist[j], *self._updated_at(s, pos, quat, j))
        return True

    def _trim(self, now: float) -> None:
        keep_from = now - self.config.history_duration
        hist = self._hist
        if len(hist) > 8 and hist[8].t < keep_from:
            n = 0
            while n < len(hist) - 2 and hist[n + 1].t < keep_from:
                n += 1
            del hist[:n]

    def _estimate(self, e: _Entry) -> EkfEstimate:
        x = e.x
        o = self._outputs(x, e.P, e.w)
        # views, not copies: a stored state and covariance are replaced, never changed in place
        return EkfEstimate(e.t, x[0:3], x[3:6], o[out.VELOCITY_BODY], x[6:10], o[out.EULER], o[out.BODY_RATES],
                           x[10:13], x[13:16], e.P, o[out.ROTATION].reshape(3, 3), o)
