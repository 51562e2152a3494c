"""The DFBC for B vehicles at once: ``DfbcController`` + ``IndiTracker`` on (B, ...) arrays.

The batch simulator's robustness campaigns fly thousands of DFBC vehicles; one Python
``DfbcController`` per vehicle costs ~150 us a vehicle a tick. ``BatchDfbc`` steps them all with
numpy, operation for operation as the per-vehicle path does, so that the two agree to the bit
(``tests/unit/test_batch_dfbc.py`` checks it over saturated flights, resets and mixed alphas).
The per-vehicle path (``indi.IndiTracker.step``) stays the one the graph's node runs: a batch of
one through this module costs several times the scalar step, so this is a twin of those
equations, and every line below names the scalar line it mirrors. What "the same operation"
takes, measured here (numpy 2.4, OpenBLAS):

- the scalar path's 3-vector and 3x3 products (``a @ b``, ``R @ v``, ``R.T @ R_des``) are BLAS
  calls whose kernels fuse multiply-adds, so the batch uses stacked ``matmul`` (one BLAS call of
  the same shape per vehicle) instead of written-out sums, which differ in the last bit;
- ``math.hypot``, ``math.atan2`` and ``math.asin`` differ from numpy's in the last bit, so those
  go through the ``math`` functions per vehicle (``math.cos``/``sin`` too, for safety);
- ``np.float64 ** 2`` is libm's ``pow`` (not ``x * x``): ``np.float_power(x, 2.0)`` is the same;
- Python ``min``/``max`` keep the first argument unless the second is strictly smaller/larger,
  which ``_pymin``/``_pymax`` repeat (NaN included).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_model.dynamics import rotation_entries
from quad_model.filters import ButterworthLowPass, run_sections
from quad_model.params import VehicleParams, RotorLimits

from .indi import S_PITCH, S_ROLL, S_YAW, IndiGains, IndiTracker
from .min_snap import MinSnapTrajectory

SENSING_FIELDS = ("kx", "ky", "kw", "kz", "kh")   # the coefficients specific_force reads


@dataclass
class BatchOutput:
    """One batch step: u (B, 4) in [0, 1]; w_cmd (B, 4) [rpm]; thrust_cmd (B,) [m/s^2];
    alpha_des (B, 3); saturated (B,) bool; ref_pos (B, 3) the reference positions [m]."""

    u: np.ndarray
    w_cmd: np.ndarray
    thrust_cmd: np.ndarray
    alpha_des: np.ndarray
    saturated: np.ndarray
    ref_pos: np.ndarray


def _pymax(a, b):
    """Python's max(a, b) elementwise: b only where b > a."""
    return np.where(b > a, b, a)


def _pymin(a, b):
    """Python's min(a, b) elementwise: b only where b < a."""
    return np.where(b < a, b, a)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(B, n) . (B, n) -> (B,): per vehicle the BLAS dot that ``a[i] @ b[i]`` is."""
    return (a[:, None, :] @ b[:, :, None])[:, 0, 0]


def _dot_const(a: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(B, n) . (n,) -> (B,): per vehicle ``s @ a[i]`` (a dot per vehicle, not one gemv)."""
    return (a[:, None, :] @ s[:, None])[:, 0, 0]


def _matvec(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(B, 3, 3) @ (B, 3) -> (B, 3), per vehicle the BLAS product ``m[i] @ v[i]``."""
    return (m @ v[:, :, None])[:, :, 0]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """indi._cross on (B, 3) rows."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _map(f, *cols: np.ndarray) -> np.ndarray:
    """math function f per vehicle (the scalar path's libm call), -> (B,) float array."""
    n = cols[0].shape[0]
    return np.fromiter(map(f, *(c.tolist() for c in cols)), float, n)


def _rotation(euler: np.ndarray) -> np.ndarray:
    """(B, 3) ZYX Euler -> (B, 3, 3), as indi.rotation per vehicle."""
    R = rotation_entries(euler[:, 0], euler[:, 1], euler[:, 2])
    return np.stack([np.stack(row, axis=-1) for row in R], axis=1)


def specific_force(x: np.ndarray, p, force_scale) -> np.ndarray:
    """(B, >=16) states -> (B, 3) body specific force, as ``quad_model.dynamics.specific_force``
    gives it for one (16,) state at a time (its ``** 2`` on numpy scalars is libm's pow, hence
    float_power here). p: an object with kx, ky, kw, kz, kh as floats or (B,) arrays."""
    xc = np.moveaxis(np.asarray(x, dtype=float), -1, 0)
    R = rotation_entries(*xc[6:9])
    vb = [R[0][i] * xc[3] + R[1][i] * xc[4] + R[2][i] * xc[5] for i in range(3)]
    w = xc[12:16]
    sq = np.float_power
    wsum = w[0] + w[1] + w[2] + w[3]
    w2sum = sq(w[0], 2.0) + sq(w[1], 2.0) + sq(w[2], 2.0) + sq(w[3], 2.0)
    f = [-p.kx * vb[0] * wsum,
         -p.ky * vb[1] * wsum,
         -p.kw * w2sum - p.kz * vb[2] * wsum - p.kh * (sq(vb[0], 2.0) + sq(vb[1], 2.0))]
    return np.stack([force_scale * fi for fi in f], axis=-1)


@dataclass
class SensingParams:
    """The plant coefficients the perfect accelerometer reads, each a float or a (B,) array."""

    kx: object
    ky: object
    kw: object
    kz: object
    kh: object

    @classmethod
    def of(cls, params, n: int) -> "SensingParams":
        """One VehicleParams (fields floats or (B,) arrays) or a list of n of them."""
        if isinstance(params, (list, tuple)):
            if len(params) != n:
                raise ValueError(f"{len(params)} params for {n} vehicles")
            return cls(*(np.array([float(getattr(q, f)) for q in params]) for f in SENSING_FIELDS))
        return cls(*(np.broadcast_to(np.asarray(getattr(params, f), dtype=float), (n,)) for f in SENSING_FIELDS))


class _Tables:
    """The reference on the control grid for each distinct alpha (what every DfbcController
    samples for itself), concatenated: vehicle b reads rows offset[b] .. offset[b] + length[b]."""

    def __init__(self, trajectory: MinSnapTrajectory, alphas: np.ndarray, dt: float, given: dict | None = None):
        given = given or {}
        parts, offset, length, start = {}, np.empty(len(alphas), dtype=np.int64), np.empty(len(alphas)), 0
        for a in dict.fromkeys(alphas.tolist()):
            tab = given.get(a)
            if tab is None:   # DfbcController.__init__'s table
                tab = trajectory.sample(np.arange(int(trajectory.duration / a / dt) + 2) * dt, a)
            parts[a] = (start, tab)
            start += len(tab.t)
        for b, a in enumerate(alphas.tolist()):
            offset[b], length[b] = parts[a][0], len(parts[a][1].t)
        tabs = [tab for _, tab in parts.values()]
        self.offset, self.length = offset, length
        for name in ("pos", "vel", "acc", "jerk", "snap", "yaw_rate", "yaw_acc"):
            setattr(self, name, np.concatenate([getattr(tab, name) for tab in tabs]))
        yaw = np.concatenate([tab.yaw for tab in tabs]).tolist()
        self.cos_yaw = np.array([math.cos(y) for y in yaw])     # math.cos(ref.yaw) of the step
        self.sin_yaw = np.array([math.sin(y) for y in yaw])


class BatchDfbc:
    """B DFBC vehicles on one minimum-snap ``trajectory``: vehicle b flies it time-scaled by
    alpha[b] from its t0[b] (NaN or None: its first step's time), with the INDI tracker of
    ``params[b]`` / ``limits[b]`` (one for all or a list) and one ``gains`` for all.

    ``step(t, ...)`` equals, vehicle by vehicle, ``DfbcController.step`` on the same inputs
    (same filters, same previous-step state, same reference samples), to the bit.
    """

    def __init__(self, trajectory: MinSnapTrajectory, params: VehicleParams | list[VehicleParams],
                 limits: RotorLimits | list[RotorLimits], gains: IndiGains | None = None,
                 alpha=1.0, t0=None, n: int | None = None, _tables: dict | None = None):
        sizes = {len(v) for v in (params, limits) if isinstance(v, (list, tuple))}
        sizes |= {np.size(v) for v in (alpha, t0) if v is not None and np.ndim(v) == 1}
        if n is not None:
            sizes.add(int(n))
        if len(sizes) > 1:
            raise ValueError(f"vehicle counts disagree: {sorted(sizes)}")
        self.n = B = sizes.pop() if sizes else 1
        self.trajectory = trajectory
        self.g = gains or IndiGains()
        self.alpha = np.broadcast_to(np.asarray(alpha, dtype=float), (B,)).copy()
        if not np.all(self.alpha > 0):
            raise ValueError(f"alpha must be positive, got {self.alpha[~(self.alpha > 0)][0]}")
        self.t0 = np.full(B, np.nan) if t0 is None else np.broadcast_to(
            np.asarray(t0, dtype=float), (B,)).copy()
        self._grid_dt = self.g.control_period
        self.duration = trajectory.duration / self.alpha
        self._tab = _Tables(trajectory, self.alpha, self._grid_dt, _tables)

        # the per-vehicle constants, read off one IndiTracker per distinct (params, limits) so that
        # each is the very float the scalar tracker computes
        plist = params if isinstance(params, (list, tuple)) else [params] * B
        llist = limits if isinstance(limits, (list, tuple)) else [limits] * B
        cache: dict = {}
        rows = []
        for pb, lb in zip(plist, llist):
            key = (id(pb), id(lb))
            if key not in cache:
                trk = IndiTracker(pb, lb, self.g)
                cache[key] = (float(pb.kw), float(pb.kp), float(pb.kq), float(pb.kr2), float(trk._g_yaw),
                              *(float(v) for v in trk.inertia), *(float(v) for v in trk.gravity),
                              float(pb.gravity), trk.v_min, trk.v_max, float(lb.w_min), float(lb.w_max),
                              float(lb.w_max - lb.w_min), 4 * pb.kw * trk.v_min, 4 * pb.kw * trk.v_max,
                              -0.3 * pb.gravity)
            rows.append(cache[key])
        c = np.array(rows, dtype=float).T
        (self._kw, self._kpm, self._kqm, self._kr2, self._g_yaw) = c[0:5]
        self._inertia = c[5:8].T.copy()
        self._gravity = c[8:11].T.copy()
        (self._grav, self.v_min, self.v_max, self.w_min, self.w_max, self._w_span,
         self._thrust_lo, self._thrust_hi, self._tz_max) = c[11:20]
        self._kp, self._kd = np.array(self.g.kp_pos), np.array(self.g.kd_vel)
        self._katt, self._krate = np.array(self.g.k_att), np.array(self.g.k_rate)
        self._neg_katt = -self._katt
        self._tan_tilt = math.tan(math.radians(self.g.max_tilt_deg))
        self._yaw_mix = 0.25 * S_YAW

        flt = ButterworthLowPass(10, self.g.filter_cutoff_hz, 1.0 / self.g.control_period, self.g.filter_order)
        self._coefs = flt.coefficients
        self._zi_unit = flt._zi_unit
        self._z = np.zeros((len(self._coefs), 2, B, 10))
        self._started = np.zeros(B, dtype=bool)
        self._prev_t = np.full(B, np.nan)
        self._prev_rates = np.zeros((B, 3))
        self._prev_w = np.zeros((B, 4))
        self._has_prev = np.zeros(B, dtype=bool)

    @classmethod
    def from_controllers(cls, controllers) -> "BatchDfbc":
        """The batch of these DfbcControllers (one trajectory and gains; their tables are reused;
        their own trackers are not stepped, their t0 is copied, not shared)."""
        if not controllers:
            raise ValueError("no controllers")
        first = controllers[0]
        for c in controllers:
            if c.trajectory is not first.trajectory or c.tracker.g != first.tracker.g:
                raise ValueError("a batch shares one trajectory and one set of gains")
        tables = {c.alpha: c._table for c in controllers}
        return cls(first.trajectory, [c.tracker.p for c in controllers], [c.tracker.lim for c in controllers],
                   first.tracker.g, [c.alpha for c in controllers],
                   [np.nan if c.t0 is None else c.t0 for c in controllers], _tables=tables)

    def reset(self, vehicles=None) -> None:
        """IndiTracker.reset for these vehicles (index, mask or None for all): forget filter
        states and the previous step, e.g. after a failsafe. t0 stays."""
        idx = slice(None) if vehicles is None else vehicles
        self._started[idx] = False
        self._has_prev[idx] = False

    # -- reference (DfbcController.reference) ------------------------------------------------
    def reference(self, t: float):
        """-> pos, vel, acc, jerk, snap (B, 3), cos_yaw, sin_yaw, yaw_rate, yaw_acc (B,) at time t."""
        rel = t - self.t0
        k = np.rint(rel / self._grid_dt)
        on = (k >= 0) & (k < self._tab.length) & (np.abs(rel - k * self._grid_dt) < 1e-9)
        tab = self._tab
        if on.all():
            row = self._tab.offset + k.astype(np.int64)
            return (tab.pos[row], tab.vel[row], tab.acc[row], tab.jerk[row], tab.snap[row],
                    tab.cos_yaw[row], tab.sin_yaw[row], tab.yaw_rate[row], tab.yaw_acc[row])
        row = self._tab.offset + np.where(on, k, 0).astype(np.int64)
        out = [tab.pos[row], tab.vel[row], tab.acc[row], tab.jerk[row], tab.snap[row],
               tab.cos_yaw[row], tab.sin_yaw[row], tab.yaw_rate[row], tab.yaw_acc[row]]
        for b in np.flatnonzero(~on):      # off the grid or past the table: sample the plan
            s = self.trajectory.sample(float(rel[b]), float(self.alpha[b]))
            for j, v in enumerate((s.pos[0], s.vel[0], s.acc[0], s.jerk[0], s.snap[0])):
                out[j][b] = v
            yaw = float(s.yaw[0])
            out[5][b], out[6][b] = math.cos(yaw), math.sin(yaw)
            out[7][b], out[8][b] = float(s.yaw_rate[0]), float(s.yaw_acc[0])
        return tuple(out)

    # -- one step -------------------------------------------------------------------------------
    def step_state(self, t: float, x: np.ndarray, plant, force_scale=1.0) -> BatchOutput:
        """Perfect sensing of the (B, 16) true states (controller.measurement_from_state: the
        accelerometer reads the specific force of ``plant``'s coefficients, a SensingParams or
        VehicleParams, times force_scale) -> ``step``."""
        x = np.asarray(x, dtype=float)
        if not isinstance(plant, SensingParams):
            plant = SensingParams.of(plant, self.n)
        f = specific_force(x, plant, force_scale)
        return self.step(t, x[:, 0:3], x[:, 3:6], x[:, 6:9], x[:, 9:12], f, x[:, 12:16])

    def step(self, t: float, pos, vel, euler, rates, specific_force, rotor_rpm, gyro=None) -> BatchOutput:
        """IndiTracker.step of every vehicle at time t [s] on its own reference; arrays (B, 3)
        and rotor_rpm (B, 4) as in indi.Measurement."""
        B = self.n
        if np.shape(pos) != (B, 3):
            raise ValueError(f"batch of {B} vehicles, got positions of shape {np.shape(pos)}")
        t = float(t)
        self.t0 = np.where(np.isnan(self.t0), t, self.t0)
        r_pos, r_vel, r_acc, r_jerk, r_snap, cos_yaw, sin_yaw, yaw_rate, yaw_acc = self.reference(t)

        R = _rotation(euler)
        gyro = rates if gyro is None else gyro
        filt = self._filter(np.concatenate([gyro, specific_force, rotor_rpm], axis=1))
        rates_f, force_f, w_f = filt[:, 0:3], filt[:, 3:6], np.maximum(filt[:, 6:10], 1.0)
        diff = self._has_prev & ~(t <= self._prev_t)
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = (t - self._prev_t)[:, None]
            ang_acc_f = np.where(diff[:, None], (rates_f - self._prev_rates) / dt, 0.0)
            w_dot_f = np.where(diff[:, None], (w_f - self._prev_w) / dt, 0.0)
        self._prev_t = np.full(B, t)
        self._prev_rates, self._prev_w = rates_f, w_f
        self._has_prev = np.ones(B, dtype=bool)

        # outer loop: INDI on acceleration
        a_des = r_acc + self._kp * (r_pos - pos) + self._kd * (r_vel - vel)
        v_f = w_f * w_f
        thrust_f = np.zeros((B, 3))
        thrust_f[:, 2] = -self._kw * v_f.sum(axis=1)
        t_vec = a_des - self._gravity - _matvec(R, force_f - thrust_f)
        t_vec = self._limit_tilt(t_vec)
        norm_t = np.sqrt(_dot(t_vec, t_vec))
        thrust = _pymin(_pymax(norm_t, self._thrust_lo), self._thrust_hi)

        # differential flatness
        z_b = -t_vec / norm_t[:, None]
        x_c = np.stack([cos_yaw, sin_yaw, np.zeros(B)], axis=1)
        y_b = _cross(z_b, x_c)
        y_b /= np.sqrt(_dot(y_b, y_b))[:, None]
        x_b = _cross(y_b, z_b)
        R_des = np.stack([x_b, y_b, z_b], axis=2)
        zj = _dot(z_b, r_jerk)
        p_ff = _dot(y_b, r_jerk) / thrust
        q_ff = -_dot(x_b, r_jerk) / thrust
        phi_d = _map(math.atan2, y_b[:, 2], z_b[:, 2])
        theta_d = -_map(math.asin, _pymax(-1.0, _pymin(1.0, x_b[:, 2])))
        cos_phi = _map(math.cos, phi_d)
        r_ff = (yaw_rate * _map(math.cos, theta_d) - _map(math.sin, phi_d) * q_ff) / cos_phi
        pdot_ff = r_ff * q_ff + (2 * p_ff * zj + _dot(y_b, r_snap)) / thrust
        qdot_ff = -r_ff * p_ff + (2 * q_ff * zj - _dot(x_b, r_snap)) / thrust
        omega_ff = np.stack([p_ff, q_ff, r_ff], axis=1)
        alpha_ff = np.stack([pdot_ff, qdot_ff, yaw_acc], axis=1)

        # attitude and rate loops
        RT = np.swapaxes(R, 1, 2)
        RT_Rdes = RT @ R_des
        m = np.swapaxes(R_des, 1, 2) @ R - RT_Rdes
        e_R = 0.5 * np.stack([m[:, 2, 1], m[:, 0, 2], m[:, 1, 0]], axis=1)
        omega_des = self._neg_katt * e_R + _matvec(RT_Rdes, omega_ff)
        alpha_des = self._krate * (omega_des - rates) + alpha_ff

        # inner loop: INDI on angular acceleration
        d_alpha = alpha_des - ang_acc_f
        inertia = self._inertia
        d_roll = _dot_const(v_f, S_ROLL) + inertia[:, 0] * d_alpha[:, 0] / self._kpm
        d_pitch = _dot_const(v_f, S_PITCH) + inertia[:, 1] * d_alpha[:, 1] / self._kqm
        yaw_dw = (inertia[:, 2] * d_alpha[:, 2] + self._kr2 * _dot_const(w_dot_f, S_YAW)) / self._g_yaw
        d_yaw = _dot_const(v_f, S_YAW) + 4.0 * yaw_dw / np.sum(0.5 / w_f, axis=1)
        v_cmd, saturated = self.mix(thrust / self._kw, d_roll, d_pitch, d_yaw)

        w_target = np.sqrt(v_cmd)
        rpm = np.asarray(rotor_rpm, dtype=float)
        w_cmd = rpm + self.g.rotor_lead * (w_target - rpm)
        w_cmd = np.clip(w_cmd, self.w_min[:, None], self.w_max[:, None])
        u = np.clip((w_cmd - self.w_min[:, None]) / self._w_span[:, None], 0.0, 1.0)
        return BatchOutput(u, w_cmd, thrust, alpha_des, saturated, r_pos)

    def _filter(self, x: np.ndarray) -> np.ndarray:
        """ButterworthLowPass.step per vehicle (a vehicle's first sample since a reset starts its
        states at that sample's steady state)."""
        z = self._z
        new = ~self._started
        if new.any():
            z[:, :, new, :] = self._zi_unit[:, :, None, None] * x[None, None, new, :]
            self._started[:] = True
        return run_sections(self._coefs, z, x)

    def _limit_tilt(self, t_vec: np.ndarray) -> np.ndarray:
        """IndiTracker._limit_tilt per vehicle."""
        t = t_vec.copy()
        t[:, 2] = _pymin(t[:, 2], self._tz_max)
        horiz = _map(math.hypot, t[:, 0], t[:, 1])
        limit = -t[:, 2] * self._tan_tilt
        over = horiz > limit
        if over.any():
            with np.errstate(divide="ignore", invalid="ignore"):
                s = limit / horiz
            t[over, 0:2] *= s[over, None]
        return t

    def mix(self, total, d_roll, d_pitch, d_yaw) -> tuple[np.ndarray, np.ndarray]:
        """IndiTracker.mix per vehicle: (B,) demands -> (B, 4) w^2 within limits, (B,) saturated."""
        v_min, v_max = self.v_min, self.v_max
        span = v_max - v_min
        rp = 0.25 * (S_ROLL * d_roll[:, None] + S_PITCH * d_pitch[:, None])
        spread = rp.max(axis=1) - rp.min(axis=1)
        saturated = spread > span
        if saturated.any():
            with np.errstate(divide="ignore", invalid="ignore"):
                s = span / spread
            rp[saturated] *= s[saturated, None]
        collective = 0.25 * total
        lo, hi = v_min - rp.min(axis=1), v_max - rp.max(axis=1)
        out = ~((lo <= collective) & (collective <= hi))
        collective = np.where(out, _pymin(_pymax(collective, lo), hi), collective)
        saturated |= out
        base = collective[:, None] + rp
        yaw = self._yaw_mix * d_yaw[:, None]
        k = np.ones(len(total))
        with np.errstate(divide="ignore", invalid="ignore"):
            for j in range(4):
                b, y = base[:, j], yaw[:, j]
                up = (y > 0) & (b + y > v_max)
                down = ~up & (y < 0) & (b + y < v_min)
                k = np.where(up, _pymin(k, (v_max - b) / y), np.where(down, _pymin(k, (v_min - b) / y), k))
        saturated |= k < 1.0
        v = np.clip(base + _pymax(k, 0.0)[:, None] * yaw, v_min[:, None], v_max[:, None])
        return v, saturated
