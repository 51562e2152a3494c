"""One sample of the moment estimator, in Python (numpy and floats) or compiled, with the same bits.

A sample is: the Butterworth low-pass stepped on the 10 channels (gyro 3, rpm 4, vB 3), the
finite-difference derivative of the filtered signal, and the moments
M_measured = I dOmega/dt + Omega x I Omega (``dynamics.rigid_body_moments``) and M_model
(``dynamics.body_moments``, yaw rate from the filtered gyro z). ``python_step`` is the
reference; ``c_source`` traces the two moment functions into C with the parameters as
literals, and writes the filter's sections as ``ButterworthLowPass.step`` steps them (elementwise
products and sums in its order, no fused multiply-adds), so the compiled step returns the same
bits (tests/unit/test_moment_estimator.py). Per sample: ~20 us in Python, ~3 us compiled.
"""
from __future__ import annotations

from types import SimpleNamespace
from typing import Callable

import numpy as np

from quad_model import VehicleParams
from quad_model.dynamics import body_moments, rigid_body_moments
from quad_model.filters import ButterworthLowPass
from quad_model.compiled import CFunction, Tape, addresses, c_header, c_operand, load, select

CHANNELS = 10
#: the parameter fields the moment functions read, written into the C source as literals
_PARAM_FIELDS = ("Ix", "Iy", "Iz", "kp", "kpv", "kq", "kqv", "kr1", "kr2", "krr")

#: step(x (10,), first, dt [s]) -> (m_ext, m_measured, m_model), each (3,) [N m]
Step = Callable[[np.ndarray, bool, float], tuple[np.ndarray, np.ndarray, np.ndarray]]
MOMENT_STEP = CFunction("void moment_step(const double* x, double* z, double* last, int first, double dt, const double* c, double* out)")


def _moments(y, dy, p) -> tuple[list, list]:
    """Filtered channels y (10) and their derivatives dy (10) -> (M_measured, M_model) (3 each)."""
    m_meas = rigid_body_moments(y[0:3], dy[0:3], p)
    m_model = body_moments(y[3:7], dy[3:7], y[7:10], y[2], p)
    return m_meas, m_model


def python_step(lp: ButterworthLowPass, params: VehicleParams) -> Step:
    """The reference step on ``lp``: numpy for the filter, Python floats for the moments."""
    last: list[np.ndarray | None] = [None]

    def step(x: np.ndarray, first: bool, dt: float):
        y = lp.step(x)
        dy = np.zeros(CHANNELS) if first else (y - last[0]) / dt
        last[0] = y
        m_meas, m_model = (np.array(m) for m in _moments(y.tolist(), dy.tolist(), params))
        return m_meas - m_model, m_meas, m_model

    return step


def c_source(params: VehicleParams, sections: int) -> str:
    """The C source of ``moment_step`` for these parameters and this many filter sections."""
    tape = Tape()
    p = SimpleNamespace(**{f: float(getattr(params, f)) for f in _PARAM_FIELDS})
    m_meas, m_model = _moments(tape.inputs("y", CHANNELS), tape.inputs("dy", CHANNELS), p)
    outs = "\n".join(f"  out[{i}] = {c_operand(a)} - {c_operand(b)};\n  out[{3 + i}] = {c_operand(a)};\n"
                     f"  out[{6 + i}] = {c_operand(b)};" for i, (a, b) in enumerate(zip(m_meas, m_model)))
    n = CHANNELS
    return f"""{c_header("state_estimator.moment_kernel")}
/* x: the raw sample; z: the filter state (sections, 2, channels), stepped in place; last: the
   previous filtered sample, replaced; c: (b0, b1, b2, a1, a2) per section; out: m_ext, m_meas, m_model */
{MOMENT_STEP} {{
  double y[{n}], dy[{n}];
  int s, i;
  for (i = 0; i < {n}; ++i) y[i] = x[i];
  for (s = 0; s < {sections}; ++s) {{
    const double b0 = c[5 * s], b1 = c[5 * s + 1], b2 = c[5 * s + 2], a1 = c[5 * s + 3], a2 = c[5 * s + 4];
    double* z0 = z + (2 * s) * {n};
    double* z1 = z + (2 * s + 1) * {n};
    for (i = 0; i < {n}; ++i) {{
      const double xi = y[i];
      const double yi = b0 * xi + z0[i];
      z0[i] = b1 * xi - a1 * yi + z1[i];
      z1[i] = b2 * xi - a2 * yi;
      y[i] = yi;
    }}
  }}
  for (i = 0; i < {n}; ++i) {{
    dy[i] = first ? 0.0 : (y[i] - last[i]) / dt;
    last[i] = y[i];
  }}
{tape.body()}
{outs}
}}
"""


class CompiledStep:
    """``python_step`` in C on ``lp``'s own state array (the same bits)."""

    def __init__(self, lib, lp: ButterworthLowPass):
        self._fn, self._lp = lib.moment_step, lp
        self._x, self._last, self._out = np.empty(CHANNELS), np.zeros(CHANNELS), np.empty(9)
        self._c = np.array(lp.coefficients, dtype=float).ravel()
        self._addr = addresses(self._x, lp.state, self._last, self._c, self._out)

    def __call__(self, x: np.ndarray, first: bool, dt: float):
        self._x[:] = x
        if not self._lp.started:
            self._lp.start(self._x)
        ax, az, alast, ac, aout = self._addr
        self._fn(ax, az, alast, 1 if first else 0, dt, ac, aout)
        o = self._out.copy()
        return o[0:3], o[3:6], o[6:9]


def moment_step(lp: ButterworthLowPass, params: VehicleParams, compiled: bool | None = None) -> tuple[Step, str]:
    """-> (step, what it is): compiled where a C compiler is at hand (``compiled`` None: unless
    FLIGHT_COMPILED=0; False: Python), else ``python_step``; the same results."""
    return select(lambda: CompiledStep(load(c_source(params, len(lp.coefficients)), "moment_step", MOMENT_STEP), lp),
                  lambda: python_step(lp, params), "Python", compiled)
