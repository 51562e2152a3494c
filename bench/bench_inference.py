"""G&CNet inference time through gcnet_controller.GcnetPolicy (onnxruntime, one thread).

Single state and a batch of 1024, for each shipped model (or a model given on the command
line). Prints figures only; never a pass/fail verdict. Run:
  .venv/bin/python bench/bench_inference.py [model.onnx ...]
"""
from __future__ import annotations

import sys
import time

import numpy as np

from gcnet_controller.models import SHIPPED, model_path
from gcnet_controller.policy import GcnetPolicy
from quad_model import hover_state, load_params


def _time(fn, reps: int) -> float:
    fn()  # warm-up
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, (time.perf_counter() - t0) / reps)
    return best


def main(argv: list[str]) -> None:
    paths = argv or [str(model_path(n)) for n in SHIPPED]
    p = load_params()
    rng = np.random.default_rng(0)
    print(f"{'model':28s} {'inputs':>6s} {'single [us]':>12s} {'batch 1024 [ms]':>16s} {'per state [us]':>15s} {'bare ORT [us]':>14s}")
    for path in paths:
        pol = GcnetPolicy.load(path)
        x1 = hover_state(p, position=(1.0, -0.5, 0.2))
        if pol.adaptive:
            x1 = np.concatenate([x1, [0.01, -0.02, 0.0]])
        xb = x1 + rng.normal(scale=0.1, size=(1024, pol.n_inputs))
        single = _time(lambda: pol(x1), 2000)
        batch = _time(lambda: pol(xb), 50)
        # the bare session call, to separate the policy's input checks from the inference
        feed1 = {pol._input: x1[None].astype(np.float32)}
        raw = _time(lambda: pol.session.run([pol._output], feed1), 2000)
        name = path.rsplit("/", 1)[-1]
        print(f"{name:28s} {pol.n_inputs:6d} {single * 1e6:12.1f} {batch * 1e3:16.3f} "
              f"{batch / 1024 * 1e6:15.2f} {raw * 1e6:14.1f}")


if __name__ == "__main__":
    main(sys.argv[1:])
