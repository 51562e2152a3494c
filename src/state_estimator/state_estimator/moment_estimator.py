"""Moment-mismatch estimator of SPEC section 4: the external moment the model does not explain.

    M_measured = I dOmega/dt + Omega x I Omega        (Omega: gyro, low-passed; dOmega/dt by
                                                       finite difference of the filtered signal)
    M_ext      = M_measured - M_model(w, dw/dt, vB, r) (the same filter on rotor speeds [rpm] and
                                                       body velocity; dw/dt by finite difference)

Online: a causal Butterworth low-pass (default 2nd order, 8 Hz) run sample by sample with its
state carried (``ButterworthLowPass``), all 10 channels (gyro 3, rpm 4, vB 3) at once; ``r`` of
the model is the filtered gyro z. Offline (a whole flight): the same equations with a zero-phase
(forward-backward) 2nd-order 16 Hz filter and a central-difference derivative
(``offline_moment_estimate``). The estimate lags by the filter's delay (~30 ms at 8 Hz): it is
meant for low-frequency mismatch.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from quad_model import VehicleParams, model_moments
from quad_model.filters import ButterworthLowPass, butter_lowpass_sos

from .config import MOMENT_SECTION, ConfigError, dataclass_from_mapping, node_parameters, require_positive
from .ekf import InputRejected
from .moment_kernel import moment_step

OFFLINE_CUTOFF_HZ = 16.0   # SPEC section 4, offline analysis
OFFLINE_ORDER = 2


@dataclass(frozen=True)
class MomentEstimatorConfig:
    """Online filter settings (config/estimators.yaml, section moment_estimator)."""

    cutoff_hz: float        # Hz
    filter_order: int
    rate_hz: float          # Hz, sample rate the filter is designed for
    rate_tolerance: float   # relative stamp-step deviation counted as irregular
    reset_gap: float        # s, a longer stamp gap restarts the filter

    def __post_init__(self) -> None:
        require_positive(self, "cutoff_hz", "rate_hz", "rate_tolerance", "reset_gap")
        if self.filter_order < 1:
            raise ConfigError(f"MomentEstimatorConfig.filter_order must be >= 1, got {self.filter_order}")
        if not self.cutoff_hz < 0.5 * self.rate_hz:
            raise ConfigError(f"cutoff {self.cutoff_hz} Hz must be below the Nyquist frequency "
                              f"{0.5 * self.rate_hz} Hz of rate_hz")

    @classmethod
    def load(cls, path: str | os.PathLike | None = None, **overrides: Any) -> "MomentEstimatorConfig":
        """Defaults of config/estimators.yaml (or ``path``), with keyword overrides."""
        data = node_parameters(MOMENT_SECTION, path)
        unknown = sorted(set(overrides) - set(data))
        if unknown:
            raise ConfigError(f"unknown moment estimator parameter(s) {unknown}; known: {sorted(data)}")
        data.update(overrides)
        return dataclass_from_mapping(cls, data, str(path or "estimators.yaml"))


class MomentSample(NamedTuple):
    """One estimate: all (3,) [N m], body FRD."""

    m_ext: np.ndarray
    m_measured: np.ndarray
    m_model: np.ndarray


class MomentEstimator:
    """Online M_ext estimate from gyro, rotor speeds and body velocity at the IMU rate."""

    def __init__(self, params: VehicleParams, config: MomentEstimatorConfig, compiled: bool | None = None):
        """``compiled``: each sample in C (None: where a C compiler is at hand, unless
        FLIGHT_COMPILED=0) or in numpy and floats (False); the same results (moment_kernel)."""
        self.params = params
        self.config = config
        self._inertia = params.inertia
        self._lp = ButterworthLowPass(10, config.cutoff_hz, config.rate_hz, config.filter_order)
        self._step, self.step_impl = moment_step(self._lp, params, compiled)
        self._dt_nominal = 1.0 / config.rate_hz
        self.irregular_steps = 0   # stamp steps off 1/rate by more than rate_tolerance
        self.resets = 0            # restarts after a stamp gap longer than reset_gap
        self.rejected = 0          # non-finite or out-of-order samples
        self._reset_state()

    def _reset_state(self) -> None:
        self._lp.reset()
        self._last_t: float | None = None

    @property
    def last_stamp(self) -> float | None:
        """Stamp [s] of the newest accepted sample."""
        return self._last_t

    def update(self, stamp: float, gyro: np.ndarray, rpm: np.ndarray, v_body: np.ndarray) -> MomentSample:
        """Take one synchronized sample: gyro (3,) [rad/s], rotor speeds (4,) [rpm], body velocity (3,) [m/s].

        Returns the estimate at ``stamp``. The first sample after a (re)start has a zero
        derivative (the filter starts in steady state). Raises InputRejected for non-finite or
        non-increasing input, leaving the estimator as it was.
        """
        x = np.concatenate([np.asarray(gyro, float).reshape(-1), np.asarray(rpm, float).reshape(-1),
                            np.asarray(v_body, float).reshape(-1)])
        problem = None
        if x.shape != (10,):
            problem = f"need gyro (3), rpm (4) and body velocity (3), got {x.shape[0]} values in all"
        elif not (math.isfinite(stamp) and math.isfinite(float(x @ x))):
            problem = f"non-finite input at stamp {stamp}: gyro {x[0:3]}, rpm {x[3:7]}, v_body {x[7:10]}"
        elif self._last_t is not None and stamp <= self._last_t:
            problem = f"stamp {stamp:.6f} s is not after the previous sample {self._last_t:.6f} s"
        if problem:
            self.rejected += 1
            raise InputRejected(f"moment estimator sample rejected: {problem}")
        if self._last_t is not None:
            dt = stamp - self._last_t
            if dt > self.config.reset_gap:
                self.resets += 1
                self._reset_state()
            elif abs(dt - self._dt_nominal) > self.config.rate_tolerance * self._dt_nominal:
                self.irregular_steps += 1
        first = self._last_t is None
        m_ext, m_meas, m_model = self._step(x, first, 0.0 if first else stamp - self._last_t)
        self._last_t = stamp
        return MomentSample(m_ext, m_meas, m_model)


def _moments(y: np.ndarray, dy: np.ndarray, inertia: np.ndarray, params: VehicleParams):
    """(N, 10) filtered (gyro, rpm, vB) and their derivatives -> (M_ext, M_measured, M_model), each (N, 3)."""
    om, dom = y[:, 0:3], dy[:, 0:3]
    m_meas = inertia * dom + np.cross(om, inertia * om)
    m_model = model_moments(y[:, 3:7], dy[:, 3:7], y[:, 7:10], om[:, 2], params)
    return m_meas - m_model, m_meas, m_model


def offline_moment_estimate(t: np.ndarray, gyro: np.ndarray, rpm: np.ndarray, v_body: np.ndarray,
                            params: VehicleParams, cutoff_hz: float = OFFLINE_CUTOFF_HZ,
                            order: int = OFFLINE_ORDER) -> MomentSample:
    """Zero-phase M_ext of a whole flight: t (N,) [s] uniformly sampled, gyro (N, 3) [rad/s],
    rpm (N, 4), v_body (N, 3) [m/s] -> MomentSample of (N, 3) arrays [N m]."""
    t = np.asarray(t, dtype=float)
    x = np.concatenate([np.asarray(gyro, float), np.asarray(rpm, float), np.asarray(v_body, float)], axis=1)
    if t.ndim != 1 or x.shape != (t.size, 10):
        raise ValueError(f"need t (N,), gyro (N, 3), rpm (N, 4), v_body (N, 3); got t {t.shape}, "
                         f"channels {x.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise ValueError("offline moment estimate: input holds non-finite values")
    dt = np.diff(t)
    if dt.size < 1 or np.any(dt <= 0):
        raise ValueError("offline moment estimate: t must be strictly increasing with >= 2 samples")
    dt_med = float(np.median(dt))
    if np.max(np.abs(dt - dt_med)) > 0.01 * dt_med:
        raise ValueError(f"offline moment estimate needs uniform sampling; steps range "
                         f"{dt.min():.6g}..{dt.max():.6g} s (resample first)")
    from scipy import signal   # offline only: scipy stays out of the nodes' start-up

    sos = butter_lowpass_sos(order, cutoff_hz, 1.0 / dt_med)
    y = signal.sosfiltfilt(sos, x, axis=0)
    dy = np.gradient(y, t, axis=0)
    return MomentSample(*_moments(y, dy, params.inertia, params))
