"""The compiled RK4 step is the Python step, bit for bit, and the plant falls back to Python
when it cannot be built."""
import dataclasses

import numpy as np

from quad_model import load_params
from quad_model.kernels import rk4_stepper
from quad_model.single import rk4_step_one


def test_the_compiled_step_is_the_python_step_bit_for_bit(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))    # built here, from scratch
    p = load_params()
    rng = np.random.default_rng(1)
    # nominal and a reality gap (the plant's parameters differ from the model's)
    for params in (p, dataclasses.replace(p, kw=1.2 * p.kw, Ix=0.9 * p.Ix, tau=0.08)):
        for lim in (params.limits("hover"), params.limits("waypoint")):
            step, what = rk4_stepper(params, lim)
            assert what == "compiled C"
            for _ in range(300):
                x = rng.normal(scale=[3, 3, 3, 2, 2, 2, 0.6, 0.6, 3, 4, 4, 2, 0, 0, 0, 0]).tolist()
                x[12:16] = rng.uniform(lim.w_min, lim.w_max, 4).tolist()
                u = rng.uniform(0.0, 1.0, 4).tolist()
                m = rng.normal(scale=2e-3, size=3).tolist()
                fs, dt = float(rng.uniform(0.7, 1.0)), float(rng.choice([1e-3, 5e-4]))
                assert step(x, u, m, fs, dt) == rk4_step_one(x, u, params, lim, m, fs, dt)
    assert list(tmp_path.glob("gcnet_flight/kernels/flight_rk4_*.so"))


def test_without_a_compiler_or_when_told_the_plant_steps_in_python(tmp_path, monkeypatch):
    p = load_params()
    lim = p.limits("hover")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    step, what = rk4_stepper(p, lim)
    assert what.startswith("Python (") and "no-such-cc" in what
    x, u = [0.0] * 12 + [7000.0] * 4, [0.5] * 4
    assert step(x, u, [0.0] * 3, 1.0, 1e-3) == rk4_step_one(x, u, p, lim, [0.0] * 3, 1.0, 1e-3)
    monkeypatch.delenv("CC")
    monkeypatch.setenv("FLIGHT_COMPILED", "0")
    assert rk4_stepper(p, lim)[1] == "Python (FLIGHT_COMPILED=0)"
