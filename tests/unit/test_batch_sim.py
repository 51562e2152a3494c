"""The batch simulator: batch equals single runs, crashes end a vehicle's run, bad policies fail."""
import numpy as np
import pytest

from quad_model import BatchSimulator, CrashRules, Disturbance, hover_command, hover_state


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


def test_hover_trim_holds(params):
    lim = params.limits("waypoint")
    sim = BatchSimulator(params, lim)
    u = hover_command(params, lim)
    res = sim.run(hover_state(params, position=(1, 1, -1.5))[None], lambda t, x: np.full((1, 4), u), 2.0)
    assert not res.crashed[0]
    np.testing.assert_allclose(res.final_state[0, :3], [1, 1, -1.5], atol=1e-6)
    assert res.energy[0] == pytest.approx(2.0 * 4 * u * u, rel=1e-9)


def test_free_fall_hits_ground(params):
    lim = params.limits("hover")
    sim = BatchSimulator(params, lim)
    x0 = hover_state(params, position=(0, 0, -1.0))
    x0[12:16] = lim.w_min
    res = sim.run(x0[None], lambda t, x: np.zeros((1, 4)), 3.0)
    assert res.crashed[0] and res.crash_reason[0] == "ground"
    # at w_min the net downward acceleration is g - 4 kw w_min^2 ~ 5.45 m/s^2: 0.61 s to fall 1 m
    # without drag; vertical drag (kz) can only slow the fall, and only a little at these speeds
    t_no_drag = np.sqrt(2 / (9.81 - 4 * params.kw * lim.w_min ** 2))
    assert t_no_drag < res.crash_time[0] < 1.1 * t_no_drag
    assert res.t[-1] < 1.0  # the run stopped once every vehicle had crashed


def test_crash_reasons_and_survivors(params):
    lim = params.limits("hover")
    u = hover_command(params, lim)
    x0 = np.tile(hover_state(params, position=(0, 0, -2)), (3, 1))
    x0[1, 0:2] = [4.9, 0]
    x0[1, 3] = 1.0          # drifts out of the arena
    x0[2, 9] = 8.0          # rolls over
    sim = BatchSimulator(params, lim, crash_rules=CrashRules(tilt_hold=0.05))
    res = sim.run(x0, lambda t, x: np.full((3, 4), u), 1.0)
    assert list(res.crash_reason) == ["", "arena", "tilt"]
    assert not res.crashed[0]
    # a crashed vehicle stops costing energy
    assert res.energy[2] < res.energy[0]


def test_policy_errors_are_clear(params):
    lim = params.limits("hover")
    sim = BatchSimulator(params, lim)
    x0 = hover_state(params, position=(0, 0, -2))[None]
    with pytest.raises(ValueError, match="non-finite"):
        sim.run(x0, lambda t, x: np.full((1, 4), np.nan), 0.1)
    with pytest.raises(ValueError, match="shape"):
        sim.run(x0, lambda t, x: np.zeros(4), 0.1)
    with pytest.raises(ValueError, match=r"\(B, 16\)"):
        sim.run(np.zeros((2, 12)), lambda t, x: np.zeros((2, 4)), 0.1)


def test_moment_function_disturbance(params):
    lim = params.limits("hover")
    u = hover_command(params, lim)
    sim = BatchSimulator(params, lim)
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
