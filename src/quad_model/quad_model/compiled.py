"""What every compiled kernel shares: the tracer, the build, the loader and the selector.

A kernel's equations are written once, in Python, on values and ``ops`` it is handed. Run on
Python floats (or numpy) they are the kernel's Python twin; run once on tracing symbols
(``Sym``, on a ``Tape``) they record each arithmetic operation and elementary function in the
order Python evaluates them, and the record becomes C. So the twins agree bit for bit: the same
operations in the same order, IEEE doubles without contraction into fused multiply-adds
(``-ffp-contract=off``) and the same libm ``sin``, ``cos``, ``tan``, ``pow`` that Python's floats
call. A kernel module then declares only its own: its equations, the C around them, its exported
functions (``CFunction``: the prototype, written once, gives the C declaration and the ctypes
argument types) and the small class that calls them.

- ``build``: the C compiler makes a shared library of the source, cached per source and flags
  (``$XDG_CACHE_HOME/gcnet_flight/kernels``, else ~/.cache), built atomically (parallel
  processes may race to build it).
- ``load``: build and open it, with each function's argtypes and restype set once. Pointers go
  as plain addresses (``addresses``: taken once, of buffers the kernel keeps): the cheapest call.
- ``select``: the compiled kernel where FLIGHT_COMPILED is not 0 and a C compiler builds it,
  else the Python twin, with the words a node logs ("compiled C", "numpy (not compiled)", ...).
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from types import SimpleNamespace
from typing import Callable, Sequence, TypeVar

#: no -ffast-math, no contraction into fused multiply-adds, no builtins (gcc would turn pow(a, 2)
#: into a * a): the rounding of Python's float arithmetic, operation by operation
CFLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-builtin")

T = TypeVar("T")


# --- the tracer -------------------------------------------------------------------------------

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

    def input(self, name: str) -> "Sym":
        """The C input ``name`` (a parameter or an array entry): named, not recorded."""
        return Sym(self, name)

    def inputs(self, array: str, n: int) -> list["Sym"]:
        """The entries ``array[0]`` .. ``array[n-1]`` of a C input array."""
        return [Sym(self, f"{array}[{i}]") for i in range(n)]

    def body(self) -> str:
        """The recorded statements, one a line."""
        return "\n".join(self.lines)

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


def c_call(name: str) -> Callable[..., Sym]:
    """The traced call of the C function ``name`` (libm's, or a helper of the kernel's source)."""
    def call(*args) -> Sym:
        tape = next(a.tape for a in args if isinstance(a, Sym))
        return tape.call(name, ", ".join(c_operand(a) for a in args))
    return call


def c_ops(*names: str) -> SimpleNamespace:
    """The ``ops`` of the equations, traced: each name a C function of the same name
    (``c_ops(*vars(FLOAT_OPS))``: the C twins of a kernel's float ops)."""
    return SimpleNamespace(**{n: c_call(n) for n in names})


def c_assign(array: str, values: Sequence, at: Sequence[int] | None = None) -> str:
    """The C lines ``array[i] = value;`` for the traced values, at 0, 1, ... or at ``at``."""
    at = range(len(values)) if at is None else at
    return "\n".join(f"  {array}[{int(i)}] = {c_operand(v)};" for i, v in zip(at, values))


def c_header(origin: str, includes: Sequence[str] = (), gnu: bool = False) -> str:
    """The first lines of every generated source: whence it came, and <math.h> (and ``includes``)."""
    return "".join([f"/* generated by {origin}: do not edit */\n", "#define _GNU_SOURCE\n" if gnu else "",
                    *(f"#include <{h}>\n" for h in ("math.h", *includes))])


# --- the build, the loader, the selector ----------------------------------------------------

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


#: the C types a kernel's functions take and return by value, as ctypes types
_SCALARS = {"double": ctypes.c_double, "int": ctypes.c_int, "long": ctypes.c_long, "void": None}
_PROTOTYPE = re.compile(r"\s*(?P<ret>[\w\s]+?)\s*\b(?P<name>\w+)\s*\((?P<params>.*)\)\s*", re.S)


class CFunction:
    """One function a kernel's library exports, declared once by its C prototype (as the source
    writes it: ``str`` gives it back verbatim) -> ``name``, ``argtypes`` and ``restype``. Pointer
    parameters are ``c_void_p`` (pass addresses); scalars: double, int, long."""

    def __init__(self, prototype: str):
        m = _PROTOTYPE.fullmatch(prototype)
        if m is None:
            raise ValueError(f"not a C prototype: {prototype!r}")
        self.prototype, self.name = prototype, m["name"]
        self.restype = _SCALARS[m["ret"]]
        params = m["params"].strip()
        self.argtypes = [] if params in ("", "void") else [self._ctype(p) for p in params.split(",")]

    @staticmethod
    def _ctype(param: str):
        ctype = param.strip().rsplit(None, 1)[0] if "*" not in param else "*"
        if ctype != "*" and ctype not in _SCALARS:
            raise ValueError(f"a kernel parameter must be a pointer, double, int or long, not {param.strip()!r}")
        return ctypes.c_void_p if ctype == "*" else _SCALARS[ctype]

    def __str__(self) -> str:
        return self.prototype


class Library:
    """A kernel's built library, open: ``path``, and each of its ``CFunction`` as an attribute
    (``lib.ekf_outputs(...)``) with its argtypes and restype set once."""

    def __init__(self, path: Path, functions: Sequence[CFunction]):
        self.path = path
        self.dll = ctypes.CDLL(str(path))
        for f in functions:
            fn = getattr(self.dll, f.name)
            fn.argtypes, fn.restype = f.argtypes, f.restype
            setattr(self, f.name, fn)


def load(source: str, name: str, *functions: CFunction, flags: Sequence[str] = ()) -> Library:
    """``build`` the source (cached as ``name_<hash>.so``) and open it with its ``functions``.
    Raises OSError or RuntimeError where it cannot be built."""
    return Library(build(source, name=name, flags=flags), functions)


def addresses(*arrays) -> list[int]:
    """The addresses of a kernel's buffers (numpy arrays or ctypes arrays), to pass as ints:
    taken once, since reading an array's address costs more (~1.7 us) than copying into it."""
    return [ctypes.addressof(a) if isinstance(a, ctypes.Array) else a.ctypes.data for a in arrays]


def compiling_enabled() -> bool:
    """False when the environment says FLIGHT_COMPILED=0: every kernel then runs its Python twin."""
    return os.environ.get("FLIGHT_COMPILED", "1") != "0"


def try_compiled(make: Callable[[], T], compiled: bool | None = None,
                 off: str = "not compiled") -> tuple[T | None, str]:
    """-> (make(), '') or (None, why not): ``off`` where compiling is off (``compiled`` False, or
    None and FLIGHT_COMPILED=0), the first line of the error where ``make`` cannot build it."""
    if not (compiling_enabled() if compiled is None else compiled):
        return None, off
    try:
        return make(), ""
    except (OSError, RuntimeError) as exc:
        return None, str(exc).splitlines()[0]


def select(make: Callable[[], T], twin: Callable[[], T], twin_name: str, compiled: bool | None = None,
           off: str = "not compiled") -> tuple[T, str]:
    """-> (the kernel, what it is): ``make()`` and "compiled C" where it can be (``try_compiled``),
    else ``twin()`` and "<twin_name> (why not)", e.g. "numpy (not compiled)"."""
    kernel, why = try_compiled(make, compiled, off)
    if kernel is not None:
        return kernel, "compiled C"
    return twin(), f"{twin_name} ({why})"


__all__ = ["CFLAGS", "CFunction", "Library", "Sym", "Tape", "addresses", "build", "c_assign", "c_call",
           "c_header", "c_operand", "c_ops", "compiling_enabled", "load", "select", "try_compiled"]
