"""The batch simulator: batch equals single runs, crashes end a vehicle's run, bad policies fail;
the compiled loop flies what the numpy loop flies (bit for bit with the same tan)."""
import dataclasses
import math

import numpy as np
import pytest

from quad_model import BatchSimulator, CrashRules, Disturbance, hover_command, hover_state
from quad_model.dynamics import NUMPY_OPS

BACKENDS = ("numpy", "compiled")


def _perturbed_states(params, n, seed=0):
    rng = np.random.default_rng(seed)
    x = np.tile(hover_state(params, position=(0, 0, -2)), (n, 1))
    x[:, 0:3] += rng.uniform(-0.5, 0.5, (n, 3))
    x[:, 6:9] += rng.uniform(-0.2, 0.2, (n, 3))
    x[:, 12:16] += rng.uniform(-300, 300, (n, 4))
    return x


def _pd_policy(params, lim):
    """A crude attitude-hold policy, only to give the batch a nontrivial, state-dependent command."""
    u0 = hover_command(params, lim)

    def policy(t, x):
        roll = -0.05 * x[:, 6] - 0.01 * x[:, 9]
        pitch = -0.05 * x[:, 7] - 0.01 * x[:, 10]
        mix = np.stack([roll + pitch, -roll + pitch, -roll - pitch, roll - pitch], axis=-1)
        return u0 + mix + 0.01 * np.sin(3 * t)

    return policy


def test_batch_equals_single(params):
    lim = params.limits("hover")
    sim = BatchSimulator(params, lim, dt=1e-3)
    x0 = _perturbed_states(params, 6)
    m = np.random.default_rng(2).uniform(-0.02, 0.02, (6, 3))
    scale = np.linspace(0.9, 1.0, 6)
    batch = sim.run(x0, _pd_policy(params, lim), 0.5, control_period=2e-3,
                    disturbance=Disturbance(moment=m, force_scale=scale))
    for i in range(6):
        single = sim.run(x0[i:i + 1], _pd_policy(params, lim), 0.5, control_period=2e-3,
                         disturbance=Disturbance(moment=m[i:i + 1], force_scale=scale[i:i + 1]))
        # one vehicle runs on Python floats, a batch on numpy: equal up to rounding
        np.testing.assert_allclose(batch.x[:, i], single.x[:, 0], rtol=1e-10, atol=1e-10)
        assert batch.energy[i] == pytest.approx(single.energy[0], rel=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_hover_trim_holds(params, backend):
    lim = params.limits("waypoint")
    sim = BatchSimulator(params, lim, backend=backend)
    u = hover_command(params, lim)
    res = sim.run(hover_state(params, position=(1, 1, -1.5))[None], lambda t, x: np.full((1, 4), u), 2.0)
    assert not res.crashed[0]
    np.testing.assert_allclose(res.final_state[0, :3], [1, 1, -1.5], atol=1e-6)
    assert res.energy[0] == pytest.approx(2.0 * 4 * u * u, rel=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
def test_free_fall_hits_ground(params, backend):
    lim = params.limits("hover")
    sim = BatchSimulator(params, lim, backend=backend)
    x0 = hover_state(params, position=(0, 0, -1.0))
    x0[12:16] = lim.w_min
    res = sim.run(x0[None], lambda t, x: np.zeros((1, 4)), 3.0)
    assert res.crashed[0] and res.crash_reason[0] == "ground"
    # at w_min the net downward acceleration is g - 4 kw w_min^2 ~ 5.45 m/s^2: 0.61 s to fall 1 m
    # without drag; vertical drag (kz) can only slow the fall, and only a little at these speeds
    t_no_drag = np.sqrt(2 / (9.81 - 4 * params.kw * lim.w_min ** 2))
    assert t_no_drag < res.crash_time[0] < 1.1 * t_no_drag
    assert res.t[-1] < 1.0  # the run stopped once every vehicle had crashed


@pytest.mark.parametrize("backend", BACKENDS)
def test_crash_reasons_and_survivors(params, backend):
    lim = params.limits("hover")
    u = hover_command(params, lim)
    x0 = np.tile(hover_state(params, position=(0, 0, -2)), (3, 1))
    x0[1, 0:2] = [4.9, 0]
    x0[1, 3] = 1.0          # drifts out of the arena
    x0[2, 9] = 8.0          # rolls over
    sim = BatchSimulator(params, lim, crash_rules=CrashRules(tilt_hold=0.05), backend=backend)
    res = sim.run(x0, lambda t, x: np.full((3, 4), u), 1.0)
    assert list(res.crash_reason) == ["", "arena", "tilt"]
    assert not res.crashed[0]
    # a crashed vehicle stops costing energy
    assert res.energy[2] < res.energy[0]


@pytest.mark.parametrize("backend", BACKENDS)
def test_policy_errors_are_clear(params, backend):
    lim = params.limits("hover")
    sim = BatchSimulator(params, lim, backend=backend)
    x0 = hover_state(params, position=(0, 0, -2))[None]
    with pytest.raises(ValueError, match="non-finite"):
        sim.run(x0, lambda t, x: np.full((1, 4), np.nan), 0.1)
    with pytest.raises(ValueError, match="shape"):
        sim.run(x0, lambda t, x: np.zeros(4), 0.1)
    with pytest.raises(ValueError, match=r"\(B, 16\)"):
        sim.run(np.zeros((2, 12)), lambda t, x: np.zeros((2, 4)), 0.1)


@pytest.mark.parametrize("backend", BACKENDS)
def test_moment_function_disturbance(params, backend):
    lim = params.limits("hover")
    u = hover_command(params, lim)
    sim = BatchSimulator(params, lim, backend=backend)
    x0 = hover_state(params, position=(0, 0, -2))[None]
    dist = Disturbance(moment_fn=lambda t, x: np.array([[0.0, -0.01 * (t > 0.05), 0.0]]))
    res = sim.run(x0, lambda t, x: np.full((1, 4), u), 0.2, disturbance=dist)
    assert res.final_state[0, 10] < 0  # negative pitch moment -> negative pitch rate
    assert res.final_state[0, 10] == pytest.approx(-0.01 / params.Iy * 0.15, rel=0.05)


def test_single_vehicle_crash_check_equals_the_batch_rule():
    """CrashMonitor.check_one (the plant's float path) gives the batch rule's verdict, tilt timer included."""
    from quad_model.crash import CrashMonitor

    rng = np.random.default_rng(3)
    rules = CrashRules()
    batch, single = CrashMonitor(rules, 1), CrashMonitor(rules, 1)
    seen = set()
    for k in range(3000):
        x = rng.normal(0.0, 1.0, 16)
        if k % 200 < 80:                        # a sustained tilt, in the arena, above the floor
            x[0:3] = 0.0, 0.0, -1.5
            x[6:8] = 1.6, -1.6
        else:
            x[0:2] *= 3.5                       # inside and outside the arena
            x[2] = rng.uniform(-2.0, 0.3)       # above and below the floor
            x[6:8] = rng.uniform(-2.0, 2.0, 2) if k % 40 < 30 else 0.0
        if k % 97 == 0:
            x[rng.integers(16)] = np.nan
        a = batch.check(x[None], 0.002)[0]
        b = single.check_one(x.tolist(), 0.002)
        assert a == b, (k, x)
        seen.add(a)
    assert seen == {"", "ground", "arena", "tilt", "nonfinite"}


def _mixed_batch(params, lim, n):
    """n vehicles that hover, drift out, roll over, fall and blow up (non-finite), each with its
    own plant coefficients, moment and force scale: every branch of the loop."""
    rng = np.random.default_rng(5)
    x0 = _perturbed_states(params, n, seed=4)
    x0[0:3, 9] = 12.0                       # tilt
    x0[3, 0:2], x0[3, 3] = (4.9, 0.0), 2.0  # arena
    x0[4, 2], x0[4, 12:16] = -0.05, lim.w_min   # ground
    x0[5, 12] = 1e200                        # non-finite on the first step
    plant = dataclasses.replace(params, kw=params.kw * rng.uniform(0.8, 1.2, n),
                                Ix=params.Ix * rng.uniform(0.8, 1.2, n), tau=params.tau * rng.uniform(0.5, 2.0, n))
    dist = Disturbance(moment=rng.uniform(-0.02, 0.02, (n, 3)), force_scale=np.linspace(0.85, 1.0, n))
    return x0, plant, dist


def _both(params, plant, lim, x0, dist, duration=0.6, **kw):
    out = []
    for backend in BACKENDS:
        sim = BatchSimulator(plant, lim, crash_rules=CrashRules(tilt_hold=0.05), backend=backend)
        assert sim.backend == backend
        out.append(sim.run(x0, _pd_policy(params, lim), duration, disturbance=dist, **kw))
    return out


def _assert_same(a, b, exact: bool):
    assert np.array_equal(a.t, b.t)
    assert list(a.crash_reason) == list(b.crash_reason)
    assert np.array_equal(a.crash_time, b.crash_time, equal_nan=True)
    if exact:
        assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u) and np.array_equal(a.energy, b.energy)
    else:
        np.testing.assert_allclose(b.x, a.x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b.u, a.u, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b.energy, a.energy, rtol=1e-12, atol=0.0)


def test_compiled_batch_is_the_numpy_batch_bit_for_bit_with_the_same_tan(params, monkeypatch):
    """The same operations in the same order: with numpy's tan set to libm's (the only function
    numpy computes its own way on AVX-512 machines), every state, command, energy, crash time and
    reason is the same double, through crashes of every kind and stretches of 3 steps between
    policy calls against records every 5."""
    lim = params.limits("hover")
    x0, plant, dist = _mixed_batch(params, lim, 40)
    libm_tan = np.vectorize(lambda v: math.tan(v) if math.isfinite(v) else math.nan, otypes=[float])
    monkeypatch.setattr(NUMPY_OPS, "tan", libm_tan)
    a, b = _both(params, plant, lim, x0, dist, control_period=3e-3, record_every=5)
    assert set(a.crash_reason) == {"", "tilt", "arena", "ground", "nonfinite"}
    _assert_same(a, b, exact=True)


def test_compiled_batch_equals_the_numpy_batch_to_rounding(params):
    """With numpy's own tan (SVML on AVX-512, ~1 ulp from libm's on ~0.5 % of arguments)."""
    lim = params.limits("hover")
    x0, plant, dist = _mixed_batch(params, lim, 40)
    a, b = _both(params, plant, lim, x0, dist, control_period=2e-3, record_every=10)
    _assert_same(a, b, exact=False)


def test_compiled_batch_of_one_is_the_python_float_path_bit_for_bit(params):
    """A batch of one steps on Python floats in the numpy loop (libm pow for ** 2); the kernel's
    Python-float flavour is that, bit for bit, with a state-dependent moment (one step per call)."""
    lim = params.limits("waypoint")
    x0 = _perturbed_states(params, 1, seed=9)
    dist = Disturbance(moment_fn=lambda t, x: 0.01 * np.sin(x[:, 6:9]), force_scale=0.95)
    a, b = _both(params, params, lim, x0, dist, control_period=2e-3, record_every=3)
    _assert_same(a, b, exact=True)


def test_all_crashed_stops_where_the_numpy_loop_stops(params):
    lim = params.limits("hover")
    x0 = np.tile(hover_state(params, position=(0, 0, -0.3)), (3, 1))
    x0[:, 12:16] = lim.w_min
    x0[1, 2] = -0.6
    a, b = [BatchSimulator(params, lim, backend=be).run(x0, lambda t, x: np.zeros((3, 4)), 3.0,
                                                         control_period=4e-3, record_every=10) for be in BACKENDS]
    assert a.crashed.all() and a.t[-1] < 1.0
    _assert_same(a, b, exact=False)


def test_without_a_compiler_auto_flies_numpy_and_compiled_says_why(params, tmp_path, monkeypatch):
    lim = params.limits("hover")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))       # no cached library to find
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    sim = BatchSimulator(params, lim, backend="auto")
    assert sim.backend == "numpy" and "no-such-cc" in sim.backend_note
    with pytest.raises(OSError, match="compiled batch simulator unavailable.*no-such-cc"):
        BatchSimulator(params, lim, backend="compiled")
    monkeypatch.delenv("CC")
    monkeypatch.setenv("FLIGHT_COMPILED", "0")
    assert BatchSimulator(params, lim, backend="auto").backend_note == "numpy (FLIGHT_COMPILED=0)"
    with pytest.raises(ValueError, match="unknown batch simulator backend 'gpu'"):
        BatchSimulator(params, lim, backend="gpu")
    assert BatchSimulator(params, lim, backend="auto", integrator="euler").backend == "numpy"


def test_compiled_threads_fly_the_same_bits(params):
    """Vehicles are independent: three threads taking 16 vehicles at a time give one thread's bits."""
    lim = params.limits("hover")
    x0, plant, dist = _mixed_batch(params, lim, 300)
    one, three = [BatchSimulator(plant, lim, backend="compiled", threads=th).run(
        x0, _pd_policy(params, lim), 0.2, control_period=2e-3, disturbance=dist) for th in (1, 3)]
    _assert_same(one, three, exact=True)
