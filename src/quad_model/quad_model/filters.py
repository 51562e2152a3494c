"""Causal Butterworth low-pass filters, designed and stepped without scipy.

The moment estimator, the INDI controller and the batch simulator's model of the estimator's
lag all filter with these. Designing here instead of with ``scipy.signal.butter`` keeps scipy
(~0.9 s to import, with scipy.stats) out of every node process's start-up; the coefficients
equal scipy's to rounding (``tests/unit/test_filters.py``).
"""
from __future__ import annotations

import math

import numpy as np


def butter_lowpass_sos(order: int, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    """Digital Butterworth low-pass -> (n_sections, 6) second-order sections (b0, b1, b2, 1, a1, a2).

    The bilinear transform of the analog prototype with the cutoff pre-warped; the poles and
    zeros are paired into sections as ``scipy.signal.butter(order, cutoff_hz, fs=rate_hz,
    output="sos")`` pairs them ("nearest": the pole nearest the unit circle goes last, with the
    zeros nearest to it), and the overall gain sits in the first section.
    """
    if order < 1 or int(order) != order:
        raise ValueError(f"filter order must be an integer >= 1, got {order}")
    if not 0.0 < cutoff_hz < 0.5 * rate_hz:
        raise ValueError(f"filter cutoff {cutoff_hz} Hz must lie in (0, {0.5 * rate_hz:g}) Hz "
                         f"for a {rate_hz:g} Hz sample rate")
    n = int(order)
    warped = 4.0 * math.tan(math.pi * cutoff_hz / rate_hz)   # the analog cutoff, sample rate normalized to 2
    analog = -np.exp(1j * np.pi * np.arange(-n + 1, n, 2) / (2 * n)) * warped
    gain = warped ** n * float(np.real(1.0 / np.prod(4.0 - analog)))
    poles = [complex(p) for p in (4.0 + analog) / (4.0 - analog) if p.imag >= -1e-12 * abs(p)]
    zeros = [-1.0 + 0j] * n
    if n % 2:   # a pole and a zero at the origin make the odd one out a second-order section too
        poles.append(0j)
        zeros.append(0j)
    sections: list[list[float]] = []
    while poles:
        p1 = poles.pop(min(range(len(poles)), key=lambda i: abs(1.0 - abs(poles[i]))))
        if _real(p1):
            reals = [i for i, p in enumerate(poles) if _real(p)]
            p2 = poles.pop(min(reals, key=lambda i: abs(abs(poles[i]) - 1.0)))
        else:
            p2 = p1.conjugate()
        z1 = zeros.pop(min(range(len(zeros)), key=lambda i: abs(zeros[i] - p1)))
        z2 = zeros.pop(min(range(len(zeros)), key=lambda i: abs(zeros[i] - p1)))   # every zero is real
        sections.insert(0, [1.0, -(z1 + z2).real, (z1 * z2).real, 1.0, -(p1 + p2).real, (p1 * p2).real])
    sos = np.array(sections, dtype=float)
    sos[0, :3] *= gain
    return sos


def _real(z: complex) -> bool:
    return abs(z.imag) <= 1e-12 * max(abs(z), 1.0)


def sos_steady_state(sos: np.ndarray) -> np.ndarray:
    """(n_sections, 6) -> (n_sections, 2) transposed direct form II states at steady state for a
    unit input (what ``scipy.signal.sosfilt_zi`` gives): a constant passes without a transient."""
    zi = np.empty((len(sos), 2))
    level = 1.0   # the steady input of this section: the DC gain of the ones before it
    for i, (b0, b1, b2, _, a1, a2) in enumerate(sos):
        g = (b0 + b1 + b2) / (1.0 + a1 + a2)
        zi[i, 1] = level * (b2 - a2 * g)
        zi[i, 0] = level * (b1 - a1 * g) + zi[i, 1]
        level *= g
    return zi


class ButterworthLowPass:
    """Low-pass of ``order`` and ``cutoff_hz`` on ``channels`` signals sampled at ``rate_hz``,
    one (channels,) sample at a time: second-order sections in transposed direct form II, as
    ``scipy.signal.sosfilt`` steps them, with the states carried between calls. The first sample
    sets the states to the steady state for that input (no start-up transient from zero).
    """

    def __init__(self, channels: int, cutoff_hz: float, rate_hz: float, order: int = 2):
        if not rate_hz > 0:
            raise ValueError(f"filter sample rate must be positive, got {rate_hz}")
        self.sos = butter_lowpass_sos(order, cutoff_hz, rate_hz)
        self.channels = channels
        self._zi_unit = sos_steady_state(self.sos)             # (sections, 2) for a unit input
        # Python floats: iterating numpy rows would make numpy scalars at every sample
        self._coefs = [(float(b0), float(b1), float(b2), float(a1), float(a2))
                       for b0, b1, b2, _, a1, a2 in self.sos]
        # (sections, 2, channels), one array for the filter's life (a compiled stepper holds its address)
        self.state = np.zeros((len(self.sos), 2, channels))
        self._z: np.ndarray | None = None                       # self.state once started

    @property
    def coefficients(self) -> list[tuple[float, float, float, float, float]]:
        """(b0, b1, b2, a1, a2) of each section, in order."""
        return list(self._coefs)

    @property
    def started(self) -> bool:
        """True once a sample has been filtered since construction or reset."""
        return self._z is not None

    def reset(self) -> None:
        """Forget the state; the next sample restarts the filter at its steady state."""
        self._z = None

    def start(self, x: np.ndarray) -> np.ndarray:
        """Set the state to the steady state of the constant input x (channels,) -> ``state``."""
        self.state[:] = self._zi_unit[:, :, None] * x[None, None, :]
        self._z = self.state
        return self.state

    def step(self, x: np.ndarray) -> np.ndarray:
        """(channels,) sample -> (channels,) filtered sample (a new array)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.channels,):
            raise ValueError(f"filter expects shape ({self.channels},), got {x.shape}")
        z = self._z if self._z is not None else self.start(x)
        return run_sections(self._coefs, z, x)


def run_sections(coefs, z: np.ndarray, x: np.ndarray) -> np.ndarray:
    """One sample x through second-order sections (transposed direct form II): ``coefs`` rows
    (b0, b1, b2, a1, a2), states ``z`` (sections, 2, ...) updated in place, x of the states'
    trailing shape (one vehicle's channels, or a batch's (B, channels)). -> the filtered sample."""
    for i, (b0, b1, b2, a1, a2) in enumerate(coefs):
        y = b0 * x + z[i, 0]
        z[i, 0] = b1 * x - a1 * y + z[i, 1]
        z[i, 1] = b2 * x - a2 * y
        x = y
    return x
