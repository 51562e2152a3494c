"""The plant's RK4 step compiled to C from the one statement of the dynamics (``rhs_components``).

A 500 Hz plant spends ~70 us of every tick in two RK4 steps on Python floats. Here the same
``dynamics.rhs_components`` is traced into C (``compiled``: the tracer, the build, the loader and
the selector every compiled kernel shares), the RK4 combination is written around it as
``single.rk4_step_one`` writes it, and the library is loaded with ctypes (one step: ~3 us with
the call, against ~36 us). The result is the Python path's, bit for bit; the equations keep their
one home in ``dynamics.py``: nothing here restates them. Without a C compiler, or with
``FLIGHT_COMPILED=0``, ``rk4_stepper`` returns the Python path: same results, slower.
"""
from __future__ import annotations

import ctypes
from types import SimpleNamespace
from typing import Callable, Sequence

from .compiled import CFunction, Tape, addresses, c_assign, c_header, c_ops, load, select
from .dynamics import MATH_OPS, rhs_components
from .params import VehicleParams, RotorLimits
from .single import rk4_step_one

#: parameter fields rhs_components reads, in the order of the compiled function's prm array
PARAM_FIELDS = ("gravity", "kx", "ky", "kw", "kz", "kh", "Ix", "Iy", "Iz", "kp", "kpv", "kq", "kqv",
                "kr1", "kr2", "krr", "tau")
LIMIT_FIELDS = ("w_min", "w_max")
NX = 16
FLIGHT_RK4 = CFunction("void flight_rk4(const double* x, const double* u, const double* m, double fs, double dt, "
                       "const double* prm, double* out)")
_C_OPS = c_ops(*vars(MATH_OPS))


def rhs_c(name: str = "rhs", tape: Tape | None = None) -> str:
    """``static void name(x, u, m, fs, prm, dx)``: ``dynamics.rhs_components`` traced on ``tape``
    (a plain Tape: as Python floats compute it) into C. x: 16 doubles, u: 4, m: 3 [N m], fs: the
    force scale, prm: PARAM_FIELDS then LIMIT_FIELDS; writes the 16 derivatives to dx."""
    tape = tape or Tape()
    prm = tape.inputs("prm", len(PARAM_FIELDS) + len(LIMIT_FIELDS))
    p = SimpleNamespace(**dict(zip(PARAM_FIELDS, prm)))
    lim = SimpleNamespace(**dict(zip(LIMIT_FIELDS, prm[len(PARAM_FIELDS):])))
    out = rhs_components(tape.inputs("x", NX), tape.inputs("u", 4), p, lim, tape.inputs("m", 3), tape.input("fs"),
                         _C_OPS)
    return f"""static void {name}(const double* x, const double* u, const double* m, double fs, const double* prm, double* dx) {{
{tape.body()}
{c_assign("dx", out)}
}}"""


def rk4_c(declaration: str) -> str:
    """The C of one RK4 step of dt, ``declaration`` (its return type, name and parameters, which
    include x, u, m, fs, dt, prm, out) followed by the body that calls ``rhs`` four times and
    combines as ``integrators.rk4_step`` and ``single.rk4_step_one`` do."""
    return f"""{declaration} {{
  double k1[{NX}], k2[{NX}], k3[{NX}], k4[{NX}], s[{NX}];
  int i;
  rhs(x, u, m, fs, prm, k1);
  for (i = 0; i < {NX}; ++i) s[i] = x[i] + 0.5 * dt * k1[i];
  rhs(s, u, m, fs, prm, k2);
  for (i = 0; i < {NX}; ++i) s[i] = x[i] + 0.5 * dt * k2[i];
  rhs(s, u, m, fs, prm, k3);
  for (i = 0; i < {NX}; ++i) s[i] = x[i] + dt * k3[i];
  rhs(s, u, m, fs, prm, k4);
  for (i = 0; i < {NX}; ++i) out[i] = x[i] + (dt / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}}"""


def c_source() -> str:
    """The C source of ``flight_rk4`` (and of the traced derivative ``rhs`` it calls)."""
    return f"""{c_header("quad_model.kernels from quad_model.dynamics.rhs_components")}
{rhs_c()}

/* one RK4 step of dt, written as quad_model.single.rk4_step_one */
{rk4_c(str(FLIGHT_RK4))}
"""


class CompiledRk4:
    """``step(x, u, m_ext, force_scale, dt)`` of ``rk4_step_one`` for fixed p and lim, in C.
    x: 16 floats, u: 4 normalized commands, m_ext: 3 [N m]; returns the 16 floats dt later."""

    def __init__(self, lib, p: VehicleParams, lim: RotorLimits):
        self._fn = lib.flight_rk4
        D = ctypes.c_double
        self._x, self._u, self._m, self._out = (D * NX)(), (D * 4)(), (D * 3)(), (D * NX)()
        self._prm = (D * (len(PARAM_FIELDS) + len(LIMIT_FIELDS)))(
            *[float(getattr(p, f)) for f in PARAM_FIELDS], *[float(getattr(lim, f)) for f in LIMIT_FIELDS])
        self._addr = addresses(self._x, self._u, self._m, self._prm, self._out)

    def __call__(self, x: Sequence[float], u: Sequence[float], m_ext: Sequence[float], force_scale: float,
                 dt: float) -> list[float]:
        self._x[:], self._u[:], self._m[:] = x, u, m_ext
        ax, au, am, aprm, aout = self._addr
        self._fn(ax, au, am, force_scale, dt, aprm, aout)
        return self._out[:]


def rk4_stepper(p: VehicleParams, lim: RotorLimits) -> tuple[Callable[..., list[float]], str]:
    """-> (step(x, u, m_ext, force_scale, dt), what it is): the compiled step where a C compiler
    is at hand (and FLIGHT_COMPILED is not 0), else ``rk4_step_one`` with p and lim bound."""
    def python(x, u, m_ext, force_scale, dt):
        return rk4_step_one(x, u, p, lim, m_ext, force_scale, dt)

    return select(lambda: CompiledRk4(load(c_source(), "flight_rk4", FLIGHT_RK4), p, lim), lambda: python, "Python",
                  off="FLIGHT_COMPILED=0")
