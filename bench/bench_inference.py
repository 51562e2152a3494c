"""G&CNet inference time: the C backend and onnxruntime side by side, in one run.

For each shipped model (or the models given), per call on one state:
  - C, node's call: ``GcnetPolicy.one`` with ``backend='c'`` (what the node calls each tick:
    the float64 state copied in, checked and converted in C, the network, the output checked);
  - C, pure loop: the same compiled network called in a C loop (``CNetwork.repeat``), in the
    variant the node flies (fused multiply-adds on an FMA CPU) and the plain one (the exported
    file's arithmetic, multiply and add rounded apart);
  - onnxruntime: ``GcnetPolicy.one`` with ``backend='onnx'`` (IOBinding) and the bare
    ``session.run`` on a (1, n) array;
and per state in batches of 1024 (the batch tools' path): C (``CNetwork.batch``) and onnxruntime.
A layer skips its zero inputs, so the C times depend on the state: one state near hover here.
Prints figures only; never a pass/fail verdict. Run:
  .venv/bin/python bench/bench_inference.py [model.onnx ...]
"""
from __future__ import annotations

import platform
import sys
import time

import numpy as np

from gcnet_controller.models import SHIPPED, model_path
from gcnet_controller.policy import GcnetPolicy
from quad_model import hover_state, load_params


def _time(fn, reps: int, rounds: int = 5) -> float:
    """Best of ``rounds`` mean times of ``reps`` calls [s]."""
    fn()  # warm-up
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, (time.perf_counter() - t0) / reps)
    return best


def _loop(net, x32: np.ndarray, reps: int = 20000, rounds: int = 5) -> float:
    """Best mean time of one network call in a C loop of ``reps`` [s]."""
    net.repeat(x32, 100)
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        net.repeat(x32, reps)
        best = min(best, (time.perf_counter() - t0) / reps)
    return best


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()


def main(argv: list[str]) -> None:
    paths = argv or [str(model_path(n)) for n in SHIPPED]
    p = load_params()
    rng = np.random.default_rng(0)
    print(f"host: {_cpu()}, one thread; times in us (best of 5 rounds)")
    cols = ("model", "inputs", "C node call", "C loop", "C loop plain", "ORT node call", "bare ORT",
            "C batch/state", "ORT batch/state")
    print(f"{cols[0]:24s} {cols[1]:>6s} " + " ".join(f"{c:>15s}" for c in cols[2:]))
    for path in paths:
        pc = GcnetPolicy.load(path, backend="c")
        po = GcnetPolicy.load(path, backend="onnx")
        x1 = hover_state(p, position=(1.0, -0.5, 0.2))
        if po.adaptive:
            x1 = np.concatenate([x1, [0.01, -0.02, 0.0]])
        xb = (x1 + rng.normal(scale=0.1, size=(1024, po.n_inputs))).astype(np.float32)
        x32 = x1.astype(np.float32)
        net = pc._c
        flies = net.variant
        c_call = _time(lambda: pc.one(x1), 20000)
        c_loop = _loop(net, x32)
        net.select("plain")
        c_plain = _loop(net, x32)
        net.select(flies)
        o_call = _time(lambda: po.one(x1), 5000)
        feed1 = {po._input: x1[None].astype(np.float32)}
        o_bare = _time(lambda: po.session.run([po._output], feed1), 5000)
        c_batch = _time(lambda: net.batch(xb), 20) / len(xb)
        o_batch = _time(lambda: po.session.run([po._output], {po._input: xb}), 20) / len(xb)
        name = path.rsplit("/", 1)[-1]
        figs = (c_call, c_loop, c_plain, o_call, o_bare, c_batch, o_batch)
        print(f"{name:24s} {po.n_inputs:6d} " + " ".join(f"{v * 1e6:15.2f}" for v in figs))
        print(f"{'':24s} C flies the {flies} variant: {pc.backend_note}")


if __name__ == "__main__":
    main(sys.argv[1:])
