"""The policy's C backend: a model's exported C (``c_export``) built into a cached shared library.

The library is one translation unit: the exported header and source as ``gcnet-export --c``
writes them, then a few host entry points (below) that the policy calls (the node per tick) with
ctypes. It is built and loaded by ``quad_model.compiled`` (the plant's and the estimators' compiled
kernels use it too: cached per source hash under ``$XDG_CACHE_HOME/gcnet_flight/kernels``,
built atomically), so a model compiles once per machine (~0.3 s here); a later start writes
the C again (~0.06 s) to find its library by hash, and loads it.

Two variants of the network are in it: ``plain``, the exported function itself (multiply and
add rounded separately), and ``fused``, the same loops with fused multiply-adds, as ONNX
Runtime's CPU kernels compute on x86-64 with FMA and on ARM64 (on x86-64 compiled for
AVX2 + FMA and used only where the CPU has them). At load both are checked against
onnxruntime on probe states from the model's normalization statistics; the closer one flies
(bit for bit on this project's machines: the fused one), and a model whose C differs by more
than PROBE_TOL is refused.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from quad_model.compiled import CFunction, load

from .c_export import N_OUT, CExport, UnsupportedModel, export, forward_text, _logistic_text

PROBE_STATES = 256
PROBE_TOL = 1e-5     # max |u_C - u_onnxruntime| accepted at load (the export's bound)


class CBackendError(RuntimeError):
    """The C backend cannot serve this model here (no compiler, a failed build, a disagreement)."""


VARIANTS = ("plain", "fused")
HAS_FUSED = CFunction("int gcnet_host_has_fused(void)")


def _host_functions(v: str) -> tuple[CFunction, CFunction, CFunction]:
    """The host entry points of variant v: one, batch, repeat."""
    return (CFunction(f"int gcnet_host_one_{v}(const double *x, float *u)"),
            CFunction(f"void gcnet_host_batch_{v}(const float *x, float *u, long n)"),
            CFunction(f"void gcnet_host_repeat_{v}(const float *x, float *u, long reps)"))


def _host_text(ex: CExport) -> str:
    """The host entry points appended to the exported source (not part of the export)."""
    n, fn = ex.net.n_in, ex.macro.lower()
    fused_net = forward_text(ex.net, "host_net_fused", "__builtin_fmaf", "static GCNET_HOST_FUSED void",
                             logistic="host_logistic_fused")
    fused_logistic = _logistic_text("host_logistic_fused", "__builtin_fmaf", "static GCNET_HOST_FUSED") \
        if ex.net.uses_logistic else ""
    variants = []
    for v, net in zip(VARIANTS, (fn, "host_net_fused")):
        one, batch, repeat = _host_functions(v)
        variants.append(f"""
/* float64 state (the node's) -> u: 1 for an entry beyond float32's range or NaN (the caller
   names it the slow way; the comparisons keep the conversion defined), 2 for a non-finite u */
{one}
{{
  float xf[{n}];
  int i;
  for (i = 0; i < {n}; ++i) {{
    if (!(x[i] > -3e38 && x[i] < 3e38)) return 1;
    xf[i] = (float)x[i];
  }}
  {net}(xf, u);
  for (i = 0; i < {N_OUT}; ++i) if (!isfinite(u[i])) return 2;
  return 0;
}}

/* n float32 states (n, {n}) -> u (n, {N_OUT}) */
{batch}
{{
  long r;
  for (r = 0; r < n; ++r) {net}(x + r * {n}, u + r * {N_OUT});
}}

/* the network on one state reps times: its time in a pure C loop (bench_inference) */
{repeat}
{{
  long r;
  for (r = 0; r < reps; ++r) {net}(x, u);
}}
""")
    return f"""
/* ---- host entry points of gcnet_controller.c_backend: not part of the export ---- */
#if defined(__GNUC__) && defined(__x86_64__)
#define GCNET_HOST_FUSED __attribute__((target("avx2,fma")))
#define GCNET_HOST_HAS_FUSED() (__builtin_cpu_init(), __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))
#elif defined(__GNUC__) && defined(__aarch64__)
#define GCNET_HOST_FUSED
#define GCNET_HOST_HAS_FUSED() 1
#else
#define GCNET_HOST_FUSED
#define GCNET_HOST_HAS_FUSED() 0
#endif

{HAS_FUSED} {{ return GCNET_HOST_HAS_FUSED(); }}

{fused_logistic}
{fused_net}{''.join(variants)}"""


class CNetwork:
    """One model's compiled C: ``one`` (the node's per-tick call), ``batch``, ``repeat``."""

    def __init__(self, ex: CExport, variant: str | None = None):
        self.export = ex
        src = ex.host_source() + _host_text(ex)
        functions = {v: _host_functions(v) for v in VARIANTS}
        try:
            lib = load(src, f"gcnet_{ex.name}", HAS_FUSED, *[f for fs in functions.values() for f in fs])
        except (OSError, RuntimeError) as exc:
            raise CBackendError(str(exc).splitlines()[0]) from None
        self.library: Path = lib.path
        self._dll = lib.dll
        self.has_fused = bool(lib.gcnet_host_has_fused())
        self._fns = {v: tuple(getattr(lib, f.name) for f in fs) for v, fs in functions.items()}
        self.n_in = ex.net.n_in
        # the per-tick call's buffers: fixed addresses, passed as plain ints (the cheapest ctypes call)
        self.xin = np.zeros(self.n_in, dtype=np.float64)
        self.u = np.zeros(N_OUT, dtype=np.float32)
        self._xin_p, self._u_p = self.xin.ctypes.data, self.u.ctypes.data
        self.agreement: dict[str, float] = {}
        self.variant = ""
        self.select(variant or ("fused" if self.has_fused else "plain"))

    @classmethod
    def for_policy(cls, policy) -> "CNetwork":
        """Export the policy's model, build it, and keep the variant closest to onnxruntime on
        PROBE_STATES states (mean +- 3 std of the model's normalization statistics);
        CBackendError where neither is within PROBE_TOL."""
        try:
            ex = export(policy.path)
        except UnsupportedModel as exc:
            raise CBackendError(str(exc)) from None
        net = cls(ex)
        x = probe_states(policy.metadata, net.n_in)
        ref = policy.session.run([policy._output], {policy._input: x})[0]
        for v in ("fused", "plain") if net.has_fused else ("plain",):
            net.select(v)
            net.agreement[v] = float(np.max(np.abs(net.batch(x) - ref)))
        best = min(net.agreement, key=lambda v: net.agreement[v])   # fused first on a tie
        if not net.agreement[best] <= PROBE_TOL:
            raise CBackendError(f"the compiled network differs from onnxruntime by "
                                f"{net.agreement[best]:.2e} > {PROBE_TOL:g} on {len(x)} probe states")
        net.select(best)
        return net

    def select(self, variant: str) -> None:
        """Fly the 'plain' (the exported function) or 'fused' variant."""
        if variant == "fused" and not self.has_fused:
            raise CBackendError("this CPU has no fused multiply-add the library was built for")
        if variant not in self._fns:
            raise CBackendError(f"unknown variant {variant!r}")
        self.variant = variant
        self._one, self._batch, self._repeat = self._fns[variant]

    def describe(self) -> str:
        """One line for the node's log: what flies and how close it is to onnxruntime."""
        d = self.agreement.get(self.variant)
        agree = ("" if d is None else
                 f", {'bit for bit' if d == 0.0 else f'max |du| {d:.1e}'} onnxruntime on {PROBE_STATES} probe states")
        madd = "fused multiply-adds" if self.variant == "fused" else "multiply and add rounded apart"
        return f"C ({self.library.name}, {madd}{agree})"

    def one(self, x: np.ndarray) -> np.ndarray | None:
        """(n_in,) float64 state -> (4,) float32 u: the buffer ``self.u``, overwritten by the next
        call. None when an entry is NaN or beyond float32's range; ValueError for a non-finite u."""
        self.xin[:] = x
        rc = self._one(self._xin_p, self._u_p)
        if rc == 0:
            return self.u
        if rc == 1:
            return None
        raise ValueError(f"{self.export.stem}: model produced a non-finite command")

    def batch(self, x: np.ndarray) -> np.ndarray:
        """(B, n_in) float32 states -> (B, 4) float32 u (no checks: the policy's __call__ makes them)."""
        a = np.ascontiguousarray(x, dtype=np.float32)
        if a.ndim != 2 or a.shape[1] != self.n_in:
            raise ValueError(f"batch input must have shape (B, {self.n_in}), got {a.shape}")
        u = np.empty((a.shape[0], N_OUT), dtype=np.float32)
        self._batch(a.ctypes.data, u.ctypes.data, a.shape[0])
        return u

    def repeat(self, x: np.ndarray, reps: int) -> np.ndarray:
        """The network on one float32 state ``reps`` times in a C loop -> its u (for timing)."""
        a = np.ascontiguousarray(x, dtype=np.float32).reshape(self.n_in)
        u = np.empty(N_OUT, dtype=np.float32)
        self._repeat(a.ctypes.data, u.ctypes.data, int(reps))
        return u


def probe_states(meta: dict, n_in: int, n: int = PROBE_STATES, seed: int = 0) -> np.ndarray:
    """(n, n_in) float32 states spread over +-3 std of the model's normalization statistics
    (metadata normalization_mean / normalization_std; uniform in [-1, 1] without them)."""
    import json

    rng = np.random.default_rng(seed)
    try:
        mean = np.array(json.loads(meta["normalization_mean"]), dtype=np.float64)
        std = np.array(json.loads(meta["normalization_std"]), dtype=np.float64)
        if mean.shape != (n_in,) or std.shape != (n_in,):
            raise ValueError
    except (KeyError, ValueError, TypeError):
        mean, std = np.zeros(n_in), np.full(n_in, 1.0 / 3.0)
    return (mean + std * rng.uniform(-3.0, 3.0, (n, n_in))).astype(np.float32)
