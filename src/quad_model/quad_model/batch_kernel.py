"""The batch simulator's inner loop compiled to C: RK4 of every vehicle, the crash rule and
the energy integral, for a stretch of steps under a held command.

The derivative is ``dynamics.rhs_components`` traced by ``kernels.rhs_c`` (nothing here
restates the equations), twice: as numpy computes it on float64 arrays (``a ** 2`` is
``a * a``: the batch path of ``BatchSimulator``) and as Python floats compute it (``pow``: the
one-vehicle path of ``state_derivative``, which a batch of one takes). The RK4 combination is
written as ``integrators.rk4_step`` writes it, the crash rule as ``crash.CrashMonitor.check``
decides it (same comparisons, same precedence), the energy as ``BatchSimulator`` sums it.

So the compiled batch is the numpy batch bit for bit where both call the same elementary
functions: ``sin`` and ``cos`` are libm's in both; numpy's float64 ``tan`` on AVX-512 machines
is its own (SVML), ~1 ulp off libm's for ~0.5 % of arguments, so there the two agree to
rounding (1e-12 in the tests), and bit for bit with numpy's ``tan`` set to libm's.

Vehicles are independent: a call may spread them over ``threads`` POSIX threads (default 1:
``default_threads``), which take 16 vehicles at a time; each vehicle is flown through all the
call's steps before the next (its state stays in cache). Built and cached by ``compiled.build``.
"""
from __future__ import annotations

import os

import numpy as np

from .crash import CRASH_ARENA, CRASH_GROUND, CRASH_NONE, CRASH_NONFINITE, CRASH_TILT, CrashRules
from .compiled import CFunction, Library, Tape, c_header, load
from .kernels import LIMIT_FIELDS, NX, PARAM_FIELDS, rhs_c, rk4_c
from .params import VehicleParams, RotorLimits

#: the crash reasons as the kernel codes them (index = code)
REASONS = (CRASH_NONE, CRASH_TILT, CRASH_ARENA, CRASH_GROUND, CRASH_NONFINITE)
NPRM = len(PARAM_FIELDS) + len(LIMIT_FIELDS)
#: fewer vehicles than this per thread are not worth a thread's start (~20 us)
MIN_PER_THREAD = 64
FLIGHT_BATCH_RUN = CFunction("""int flight_batch_run(long B, int n_steps, long k0, double dt, int py, int threads,
                     double *x, const double *u, const double *m, const double *fs,
                     const double *prm, long prm_stride, const double *rules,
                     unsigned char *active, double *tilt, double *energy, int *reason, int64_t *crash_step)""")


def batch_source() -> str:
    """The C source of ``flight_batch_run`` (see ``BatchKernel.run`` for what it does)."""
    rhs_np = rhs_c("rhs_np", Tape(numpy_arrays=True, share_calls=True))
    rhs_py = rhs_c("rhs_py", Tape(share_calls=True))
    return f"""{c_header("quad_model.batch_kernel from quad_model.dynamics.rhs_components",
                         ("pthread.h", "stdint.h", "string.h"), gnu=True)}
/* as numpy computes it on float64 arrays (a ** 2 -> a * a) */
{rhs_np}

/* as Python floats compute it (a ** 2 -> pow), the one-vehicle path */
{rhs_py}

typedef void (*rhs_fn)(const double*, const double*, const double*, double, const double*, double*);

/* one RK4 step of dt, written as quad_model.integrators.rk4_step */
{rk4_c("static inline void rk4(rhs_fn rhs, const double* x, const double* u, const double* m, double fs, double dt, const double* prm, double* out)")}

typedef struct {{
  long *next;            /* the first vehicle no thread has taken yet */
  long B, k0;
  int n_steps, py;
  double dt;
  double *x; const double *u, *m, *fs, *prm; long prm_stride;
  const double *rules;   /* has_ground, ground_z, has_arena, cx, cy, half, max_tilt, tilt_hold (+1e-12) */
  unsigned char *active; double *tilt, *energy; int *reason; int64_t *crash_step;
}} job_t;

/* vehicles lo..hi-1 through n_steps steps: the loop of BatchSimulator.run between two policy calls */
static void fly(const job_t *j, long lo, long hi) {{
  const double *r = j->rules;
  const int has_ground = r[0] != 0.0, has_arena = r[2] != 0.0;
  rhs_fn rhs = j->py ? rhs_py : rhs_np;
  long b;
  for (b = lo; b < hi; ++b) {{
    if (!j->active[b]) continue;
    double xb[{NX}], xn[{NX}];
    const double *ub = j->u + 4 * b, *mb = j->m + 3 * b, *pb = j->prm + j->prm_stride * b;
    const double fs = j->fs[b];
    /* np.sum(u * u, axis=-1) over 4 entries: in order */
    const double e2 = ub[0] * ub[0] + ub[1] * ub[1] + ub[2] * ub[2] + ub[3] * ub[3];
    double tilt = j->tilt[b], energy = j->energy[b];
    int k;
    memcpy(xb, j->x + {NX} * b, sizeof xb);
    for (k = 0; k < j->n_steps; ++k) {{
      int i, finite = 1, reason = 0;
      rk4(rhs, xb, ub, mb, fs, j->dt, pb, xn);
      energy += e2 * j->dt;
      for (i = 0; i < {NX}; ++i) finite &= isfinite(xn[i]) != 0;
      /* CrashMonitor.check: tilt, then arena, then ground, then non-finite override */
      tilt = (finite && (fabs(xn[6]) > r[6] || fabs(xn[7]) > r[6])) ? tilt + j->dt : 0.0;
      if (tilt > r[7]) reason = 1;
      if (has_arena && finite && (fabs(xn[0] - r[3]) > r[5] || fabs(xn[1] - r[4]) > r[5])) reason = 2;
      if (has_ground && finite && xn[2] >= r[1]) reason = 3;
      if (!finite) reason = 4;
      if (reason) {{   /* crashed: frozen at its last state xb */
        j->active[b] = 0; j->reason[b] = reason; j->crash_step[b] = j->k0 + k;
        break;
      }}
      memcpy(xb, xn, sizeof xb);
    }}
    memcpy(j->x + {NX} * b, xb, sizeof xb);
    j->tilt[b] = tilt; j->energy[b] = energy;
  }}
}}

/* a thread takes CHUNK vehicles at a time until none are left: a thread the OS holds back
   (the other core busy) delays the call by one chunk, not by a whole slice of the batch */
#define CHUNK 16
static void *worker(void *arg) {{
  const job_t *j = (const job_t *)arg;
  for (;;) {{
    long lo = __atomic_fetch_add(j->next, CHUNK, __ATOMIC_RELAXED);
    if (lo >= j->B) break;
    fly(j, lo, lo + CHUNK < j->B ? lo + CHUNK : j->B);
  }}
  return 0;
}}

/* the whole batch on the caller's thread and threads - 1 more (fewer where one cannot start):
   -> the number of threads that ran */
{FLIGHT_BATCH_RUN} {{
  pthread_t tid[63];
  long next = 0;
  int t, started = 0;
  job_t j = {{&next, B, k0, n_steps, py, dt, x, u, m, fs, prm, prm_stride, rules, active, tilt, energy,
              reason, crash_step}};
  if (threads > 64) threads = 64;
  if (threads <= 1 || B <= CHUNK) {{ fly(&j, 0, B); return 1; }}
  for (t = 0; t < threads - 1; ++t) {{
    if (pthread_create(&tid[t], 0, worker, &j) != 0) break;
    ++started;
  }}
  worker(&j);
  for (t = 0; t < started; ++t) pthread_join(tid[t], 0);
  return started + 1;
}}
"""


def default_threads() -> int:
    """FLIGHT_THREADS if set, else 1: the sweeps and the dataset run one process per core
    (``--jobs``), and a second thread per process on a busy core only waits for its share."""
    env = os.environ.get("FLIGHT_THREADS")
    if not env:
        return 1
    try:
        n = int(env)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"FLIGHT_THREADS must be a positive integer, got {env!r}")
    return n


class BatchKernel:
    """The compiled loop, for one batch simulator's rotor limits, crash rules and dt.

    ``run`` flies every active vehicle ``n_steps`` steps of dt under its held command, in place:
    states, the tilt timers, energies, and for a vehicle that crashes its reason and step."""

    def __init__(self, lib: Library, limits: RotorLimits, rules: CrashRules, threads: int | None = None):
        self._fn = lib.flight_batch_run
        self.library = lib.path
        self.limits = limits
        self.threads = default_threads() if threads is None else int(threads)
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        ga = rules.ground_z is not None
        aa = rules.arena_half_size is not None
        # the same doubles CrashMonitor.check compares against (tilt_hold + 1e-12 computed here, as there)
        self._rules = np.array([float(ga), rules.ground_z if ga else 0.0, float(aa),
                                float(rules.arena_center[0]), float(rules.arena_center[1]),
                                rules.arena_half_size if aa else 0.0, rules.max_tilt, rules.tilt_hold + 1e-12])

    def param_table(self, params: VehicleParams, batch: int) -> tuple[np.ndarray, int]:
        """(rows, stride): the kernel's prm array, one row for all vehicles (stride 0) or one per
        vehicle where a stacked plant holds (B,) coefficients."""
        vals = [np.asarray(getattr(params, f), dtype=float) for f in PARAM_FIELDS]
        vals += [np.asarray(float(getattr(self.limits, f))) for f in LIMIT_FIELDS]
        if all(v.ndim == 0 for v in vals):
            return np.array([float(v) for v in vals]), 0
        bad = [f for f, v in zip(PARAM_FIELDS, vals) if v.ndim > 1 or (v.ndim == 1 and v.shape[0] != batch)]
        if bad:
            raise ValueError(f"plant coefficients {bad} must be scalars or one per vehicle ({batch},)")
        return np.ascontiguousarray(np.stack([np.broadcast_to(v, (batch,)) for v in vals], axis=1)), NPRM

    def run(self, x: np.ndarray, u: np.ndarray, m: np.ndarray, fs: np.ndarray, prm: tuple[np.ndarray, int],
            n_steps: int, k0: int, dt: float, py: bool, active: np.ndarray, tilt: np.ndarray,
            energy: np.ndarray, reason: np.ndarray, crash_step: np.ndarray) -> None:
        """x (B, 16), u (B, 4), m (B, 3), fs (B,) float64, C-contiguous; active (B,) bool; tilt,
        energy (B,) float64; reason (B,) int32 (index into REASONS); crash_step (B,) int64 (the
        global step index k0 + k of the crash). ``py``: the Python-float flavour (a batch of one)."""
        B = x.shape[0]
        for name, a, dtype in (("x", x, np.float64), ("u", u, np.float64), ("m", m, np.float64),
                               ("fs", fs, np.float64), ("active", active, np.bool_), ("tilt", tilt, np.float64),
                               ("energy", energy, np.float64), ("reason", reason, np.int32),
                               ("crash_step", crash_step, np.int64)):
            if a.dtype != dtype or not a.flags.c_contiguous or a.shape[0] != B:
                raise ValueError(f"batch kernel: {name} must be a C-contiguous {np.dtype(dtype)} array of {B} rows")
        table, stride = prm
        threads = max(1, min(self.threads, B // MIN_PER_THREAD))
        self._fn(B, int(n_steps), int(k0), float(dt), int(bool(py)), threads, x.ctypes.data,
                       u.ctypes.data, m.ctypes.data, fs.ctypes.data, table.ctypes.data, stride,
                       self._rules.ctypes.data, active.ctypes.data, tilt.ctypes.data, energy.ctypes.data,
                       reason.ctypes.data, crash_step.ctypes.data)


def batch_kernel(limits: RotorLimits, rules: CrashRules, threads: int | None = None) -> BatchKernel:
    """The compiled batch loop (built once per machine and cached). Raises OSError or
    RuntimeError where it cannot be built (no compiler: the caller falls back to numpy)."""
    return BatchKernel(load(batch_source(), "flight_batch", FLIGHT_BATCH_RUN, flags=("-pthread",)), limits, rules,
                       threads)
