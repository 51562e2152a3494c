"""Stateful causal Butterworth low-pass for per-sample use (coefficients from scipy.signal).

INDI compares signals that must carry the same delay, so every signal entering an increment
(gyro, specific force, rotor speeds) goes through one instance of this filter with one cutoff.
scipy's ``sosfilt`` with ``zi`` does the same per call but costs ~20 us of overhead per sample;
this steps the same second-order sections (transposed direct form II) on a (channels,) vector.
"""
from __future__ import annotations

import numpy as np
from scipy import signal


class ButterworthLowPass:
    """Low-pass of ``order`` and ``cutoff_hz`` for samples every ``dt`` [s] on ``channels`` signals.

    The state starts at steady state on the first sample (no start-up transient from zero).
    """

    def __init__(self, channels: int, cutoff_hz: float, dt: float, order: int = 2):
        if not dt > 0:
            raise ValueError(f"filter sample period must be positive, got {dt}")
        nyquist = 0.5 / dt
        if not 0 < cutoff_hz < nyquist:
            raise ValueError(f"filter cutoff {cutoff_hz} Hz must lie in (0, {nyquist:g}) Hz for dt = {dt} s")
        if order < 1:
            raise ValueError(f"filter order must be >= 1, got {order}")
        self.sos = signal.butter(order, cutoff_hz, btype="low", fs=1.0 / dt, output="sos")
        self.channels = channels
        self._zi_unit = signal.sosfilt_zi(self.sos)            # (sections, 2) for a unit step
        self._z: np.ndarray | None = None                       # (sections, 2, channels)

    def reset(self) -> None:
        """Forget the state; the next sample re-initializes it at steady state."""
        self._z = None

    def step(self, x: np.ndarray) -> np.ndarray:
        """(channels,) sample -> (channels,) filtered sample."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.channels,):
            raise ValueError(f"filter expects shape ({self.channels},), got {x.shape}")
        if self._z is None:
            self._z = self._zi_unit[:, :, None] * x[None, None, :]
        y = x
        for k, (b0, b1, b2, _a0, a1, a2) in enumerate(self.sos):
            z = self._z[k]
            out = b0 * y + z[0]
            z[0] = b1 * y - a1 * out + z[1]
            z[1] = b2 * y - a2 * out
            y = out
        return y.copy()
