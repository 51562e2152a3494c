"""The plant's RK4 step compiled to C from the one statement of the dynamics (``rhs_components``).

A 500 Hz plant spends ~70 us of every tick in two RK4 steps on Python floats. Here the same
``dynamics.rhs_components`` is run once on tracing symbols (``Sym``) that record each
arithmetic operation and elementary function in the order Python evaluates them; the record
becomes a C function, the RK4 combination is written around it as ``single.rk4_step_one``
writes it, and the C compiler builds a shared library, loaded with ctypes (one step: ~4 us
with the call, against ~36 us).

The result is the Python path's, bit for bit: the same operations in the same order, IEEE
doubles without contraction into fused multiply-adds (``-ffp-contract=off``), and the same libm
``sin``, ``cos``, ``tan`` and ``pow`` that Python's float arithmetic calls. The equations keep
their one home in ``dynamics.py``: nothing here restates them.

The tracer (``Tape``, ``Sym``, ``c_call``) and ``build`` serve other kernels too (the EKF's
prediction, ``state_estimator.propagation``). A library is cached per source
(``$XDG_CACHE_HOME/gcnet_flight/kernels``, else ~/.cache),
built atomically (parallel processes may race to build it). Without a C compiler, or with
``FLIGHT_COMPILED=0``, ``rk4_stepper`` returns the Python path: same results, slower.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from types import SimpleNamespace
from typing import Callable, Sequence

from .dynamics import rhs_components
from .params import BebopParams, RotorLimits
from .single import rk4_step_one

#: parameter fields rhs_components reads, in the order of the compiled function's prm array
PARAM_FIELDS = ("gravity", "kx", "ky", "kw", "kz", "kh", "Ix", "Iy", "Iz", "kp", "kpv", "kq", "kqv",
                "kr1", "kr2", "krr", "tau")
LIMIT_FIELDS = ("w_min", "w_max")
NX = 16
#: no -ffast-math, no contraction into fused multiply-adds, no builtins (gcc would turn pow(a, 2)
#: into a * a): the rounding of Python's float arithmetic, operation by operation
CFLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-builtin")


class Tape:
    """The C statements recorded while tracing, one temporary each.

    ``numpy_arrays``: trace what numpy computes on float64 arrays instead of what Python
    computes on floats: ``a ** 2`` is ``a * a`` there (numpy squares; Python's float ``**``
    calls libm ``pow``, which differs from ``a * a`` in ~1 ulp for ~0.1 % of arguments), and
    any other power is refused (numpy's ``pow`` is its own). ``share_calls``: an elementary
    function of the same operand is computed once (the same double either way: it saves the
    repeated ``sin(phi)`` of the rotation and of the Euler rates), and a ``sin`` and ``cos``
    of one operand come from one glibc ``sincos`` (which gives both bits of its ``sin`` and
    ``cos``: the batch kernel's test holds it to that; the source then needs _GNU_SOURCE)."""

    def __init__(self, numpy_arrays: bool = False, share_calls: bool = False) -> None:
        self.lines: list[str] = []
        self.numpy_arrays = numpy_arrays
        self._calls: dict[str, Sym] | None = {} if share_calls else None

    def emit(self, expr: str) -> "Sym":
        name = f"t{len(self.lines)}"
        self.lines.append(f"  const double {name} = {expr};")
        return Sym(self, name)

    def call(self, name: str, operand: str) -> "Sym":
        """``emit`` of the pure function call name(operand), shared when the tape shares calls."""
        expr = f"{name}({operand})"
        if self._calls is None:
            return self.emit(expr)
        if expr not in self._calls:
            if name in ("sin", "cos"):
                t = f"t{len(self.lines)}"
                self.lines.append(f"  double {t}s, {t}c; sincos({operand}, &{t}s, &{t}c);")
                self._calls[f"sin({operand})"], self._calls[f"cos({operand})"] = Sym(self, f"{t}s"), Sym(self, f"{t}c")
            else:
                self._calls[expr] = self.emit(expr)
        return self._calls[expr]


def c_operand(v) -> str:
    """A C operand: a symbol's name or a float literal that reads back to the same double."""
    if isinstance(v, Sym):
        return v.name
    if isinstance(v, (int, float)):
        return repr(float(v))
    raise TypeError(f"cannot trace a {type(v).__name__} into C")


class Sym:
    """A traced double: each operation appends one C statement, evaluated as Python would."""

    __slots__ = ("tape", "name")

    def __init__(self, tape: Tape, name: str):
        self.tape, self.name = tape, name

    def _bin(self, op: str, a, b) -> "Sym":
        return self.tape.emit(f"{c_operand(a)} {op} {c_operand(b)}")

    def __add__(self, o): return self._bin("+", self, o)
    def __radd__(self, o): return self._bin("+", o, self)
    def __sub__(self, o): return self._bin("-", self, o)
    def __rsub__(self, o): return self._bin("-", o, self)
    def __mul__(self, o): return self._bin("*", self, o)
    def __rmul__(self, o): return self._bin("*", o, self)
    def __truediv__(self, o): return self._bin("/", self, o)
    def __rtruediv__(self, o): return self._bin("/", o, self)
    def __neg__(self): return self.tape.emit(f"-{self.name}")
    def __pos__(self): return self

    def __pow__(self, o):
        if self.tape.numpy_arrays:
            if isinstance(o, (int, float)) and float(o) == 2.0:
                return self.tape.emit(f"{self.name} * {self.name}")    # numpy's float64 a ** 2 is a * a
            raise TypeError(f"cannot trace ** {c_operand(o)} as numpy computes it on arrays (only ** 2)")
        # Python's float ** calls libm pow (also for an integer exponent)
        return self.tape.emit(f"pow({self.name}, {c_operand(o)})")


def c_call(name: str) -> Callable[[Sym], Sym]:
    return lambda a: a.tape.call(name, c_operand(a))


_C_OPS = SimpleNamespace(sin=c_call("sin"), cos=c_call("cos"), tan=c_call("tan"))


def rhs_c(name: str = "rhs", tape: Tape | None = None) -> str:
    """``static void name(x, u, m, fs, prm, dx)``: ``dynamics.rhs_components`` traced on ``tape``
    (a plain Tape: as Python floats compute it) into C. x: 16 doubles, u: 4, m: 3 [N m], fs: the
    force scale, prm: PARAM_FIELDS then LIMIT_FIELDS; writes the 16 derivatives to dx."""
    tape = tape or Tape()
    sym = lambda expr: Sym(tape, expr)  # noqa: E731 (inputs: named, not recorded)
    x = [sym(f"x[{i}]") for i in range(NX)]
    u = [sym(f"u[{i}]") for i in range(4)]
    m = [sym(f"m[{i}]") for i in range(3)]
    p = SimpleNamespace(**{f: sym(f"prm[{i}]") for i, f in enumerate(PARAM_FIELDS)})
    lim = SimpleNamespace(**{f: sym(f"prm[{len(PARAM_FIELDS) + i}]") for i, f in enumerate(LIMIT_FIELDS)})
    out = rhs_components(x, u, p, lim, m, sym("fs"), _C_OPS)
    body = "\n".join(tape.lines)
    assigns = "\n".join(f"  dx[{i}] = {c_operand(o)};" for i, o in enumerate(out))
    return f"""static void {name}(const double* x, const double* u, const double* m, double fs, const double* prm, double* dx) {{
{body}
{assigns}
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
    return f"""/* generated by quad_model.kernels from quad_model.dynamics.rhs_components: do not edit */
#include <math.h>

{rhs_c()}

/* one RK4 step of dt, written as quad_model.single.rk4_step_one */
{rk4_c("void flight_rk4(const double* x, const double* u, const double* m, double fs, double dt, const double* prm, double* out)")}
"""


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "gcnet_flight" / "kernels"


def build(source: str, cache: Path | None = None, name: str = "flight_rk4",
          flags: Sequence[str] = ()) -> Path:
    """Compile ``source`` to a shared library ``name_<hash>.so`` (cached by its hash) -> its path.
    ``flags``: compiler flags after CFLAGS (e.g. -pthread), part of the hash.

    Raises OSError (no compiler, a failed compile: the compiler's words) or RuntimeError."""
    cache = cache or _cache_dir()
    cflags = (*CFLAGS, *flags)
    key = hashlib.sha256((source + " ".join(cflags)).encode()).hexdigest()[:16]
    lib = cache / f"{name}_{key}.so"
    if lib.exists():
        return lib
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise OSError("no C compiler (cc or gcc) on PATH")
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        src, out = Path(tmp) / f"{name}.c", Path(tmp) / f"{name}.so"
        src.write_text(source)
        r = subprocess.run([cc, *cflags, "-o", str(out), str(src), "-lm"], capture_output=True, text=True)
        if r.returncode != 0:
            raise OSError(f"{cc} failed to build the {name} kernel: {r.stderr.strip()[:500]}")
        os.replace(out, lib)   # atomic: a racing process finds a whole library or none
    return lib


class CompiledRk4:
    """``step(x, u, m_ext, force_scale, dt)`` of ``rk4_step_one`` for fixed p and lim, in C.
    x: 16 floats, u: 4 normalized commands, m_ext: 3 [N m]; returns the 16 floats dt later."""

    def __init__(self, lib: Path, p: BebopParams, lim: RotorLimits):
        self._dll = ctypes.CDLL(str(lib))
        fn = self._dll.flight_rk4
        dp = ctypes.POINTER(ctypes.c_double)
        fn.argtypes = [dp, dp, dp, ctypes.c_double, ctypes.c_double, dp, dp]
        fn.restype = None
        self._fn = fn
        D = ctypes.c_double
        self._x, self._u, self._m, self._out = (D * NX)(), (D * 4)(), (D * 3)(), (D * NX)()
        self._prm = (D * (len(PARAM_FIELDS) + len(LIMIT_FIELDS)))(
            *[float(getattr(p, f)) for f in PARAM_FIELDS], *[float(getattr(lim, f)) for f in LIMIT_FIELDS])

    def __call__(self, x: Sequence[float], u: Sequence[float], m_ext: Sequence[float], force_scale: float,
                 dt: float) -> list[float]:
        self._x[:], self._u[:], self._m[:] = x, u, m_ext
        self._fn(self._x, self._u, self._m, force_scale, dt, self._prm, self._out)
        return self._out[:]


def compiling_enabled() -> bool:
    """False when the environment says FLIGHT_COMPILED=0: every kernel then runs its Python twin."""
    return os.environ.get("FLIGHT_COMPILED", "1") != "0"


def rk4_stepper(p: BebopParams, lim: RotorLimits) -> tuple[Callable[..., list[float]], str]:
    """-> (step(x, u, m_ext, force_scale, dt), what it is): the compiled step where a C compiler
    is at hand (and FLIGHT_COMPILED is not 0), else ``rk4_step_one`` with p and lim bound."""
    def python(x, u, m_ext, force_scale, dt):
        return rk4_step_one(x, u, p, lim, m_ext, force_scale, dt)

    if not compiling_enabled():
        return python, "Python (FLIGHT_COMPILED=0)"
    try:
        return CompiledRk4(build(c_source()), p, lim), "compiled C"
    except (OSError, RuntimeError) as exc:
        return python, f"Python ({str(exc).splitlines()[0]})"
