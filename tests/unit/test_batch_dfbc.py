"""BatchDfbc (dfbc_indi.batch) == one DfbcController per vehicle, tick by tick, to the bit."""
import dataclasses

import numpy as np
import pytest

from quad_model import BatchSimulator, Disturbance
from quad_model.trim import hover_state

from dfbc_indi.batch import BatchDfbc, SensingParams, specific_force
from dfbc_indi.controller import ROTOR_LIMITS, BatchPolicy, DfbcController, DfbcSetup, LoopPolicy

SETUP = DfbcSetup.load()
B = 8
ALPHAS = [1.0, 1.0, 1.3, 1.3, 1.6, 1.6, 2.2, 2.2]
MASS_ADD = np.array([0.0, 0.04, 0.0, 0.08, 0.0, 0.04, 0.0, 0.12])      # kg: force_scale m / (m + m_a)
KW_SCALE = np.array([1.0, 1.0, 0.9, 1.0, 0.8, 1.05, 0.85, 1.0])         # thrust-coefficient gaps
T0 = [0.0, None, 0.0, 0.0007, None, 0.0, 0.0, 0.0]                      # 0.0007: off the grid, sampled


@pytest.fixture(scope="module")
def plan():
    return SETUP.plan()


def _plants(p):
    stacked = dataclasses.replace(p, kw=p.kw * KW_SCALE)
    each = [dataclasses.replace(p, kw=float(p.kw * k)) for k in KW_SCALE]
    return stacked, each, p.mass / (p.mass + MASS_ADD)


def _starts(p, plan, seed=5):
    rng = np.random.default_rng(seed)
    x = np.tile(hover_state(p, np.asarray(plan.waypoints[0], float), float(plan.yaws[0])), (B, 1))
    half = np.concatenate([[0.3] * 3, [0.5] * 3, [0.15] * 3, [0.5] * 3, [800.0] * 4])
    x = x + rng.uniform(-1, 1, (B, 16)) * half
    x[7, 0:3] += [1.5, -1.0, 0.5]        # far off the plan: saturated from the start
    return x


def test_specific_force_matches_per_vehicle(params):
    stacked, each, scale = _plants(params)
    rng = np.random.default_rng(1)
    x = np.tile(hover_state(params, np.zeros(3)), (200, 1)) + rng.normal(size=(200, 16)) * np.r_[[1] * 12, [3000] * 4]
    from quad_model.dynamics import specific_force as one
    i = np.arange(200) % B
    got = specific_force(x, SensingParams.of([each[k] for k in i], 200), scale[i])
    want = np.array([one(xi, each[k], float(scale[k])) for xi, k in zip(x, i)])
    assert np.array_equal(got, want)


def test_batch_equals_the_per_vehicle_loop(params, plan):
    """Every tick, the batch and the loop see the same states (the loop's flight) and must give
    the same u (to the bit; the test's bound is 1e-12): mixed alphas, plant gaps, t0 off the grid,
    saturated vehicles, and a failsafe reset of two vehicles mid-flight."""
    lim = params.limits(ROTOR_LIMITS)
    stacked, each, scale = _plants(params)
    loop = LoopPolicy([DfbcController(plan, params, lim, SETUP.gains, a, t0=t0) for a, t0 in zip(ALPHAS, T0)],
                      each, scale)
    ctrls = [DfbcController(plan, params, lim, SETUP.gains, a, t0=t0) for a, t0 in zip(ALPHAS, T0)]
    batch = BatchPolicy(ctrls, each, scale)
    ticks, diffs, sat_b, sat_l = [], [], [], []
    reset_at, reset_who = 150, [2, 5]

    def control(t, x):
        k = len(ticks)
        if k == reset_at:
            for i in reset_who:
                loop.controllers[i].tracker.reset()
            batch.batch.reset(reset_who)
        s0, s1 = loop.saturated_steps, batch.saturated_steps
        u_l = loop(t, x)
        u_b = batch(t, x)
        ticks.append(t)
        diffs.append(np.max(np.abs(u_b - u_l)))
        sat_l.append(loop.saturated_steps - s0), sat_b.append(batch.saturated_steps - s1)
        assert np.array_equal(batch.log_ref[-1], loop.log_ref[-1])
        return u_l

    sim = BatchSimulator(stacked, lim, dt=1e-3)
    res = sim.run(_starts(params, plan), control, 0.8, control_period=SETUP.gains.control_period,
                  disturbance=Disturbance(moment=np.array([-0.06, 0.0, 0.0]), force_scale=scale))
    assert len(ticks) >= 400
    assert max(diffs) <= 1e-12, f"max |u_batch - u_loop| = {max(diffs):.3g}"
    assert max(diffs) == 0.0          # same operations: the same bits
    assert sat_b == sat_l and sum(sat_l) > 20, "the flight must saturate, and both must say when"
    assert [c.t0 for c in ctrls] == [c.t0 for c in loop.controllers]
    assert not np.all(res.crashed)


def test_batch_flight_equals_loop_flight(params, plan):
    """Whole flights (the simulator closing the loop on each policy's own commands) agree."""
    lim = params.limits(ROTOR_LIMITS)
    stacked, each, scale = _plants(params)
    x0 = _starts(params, plan, seed=9)
    out = []
    for cls in (LoopPolicy, BatchPolicy):
        pol = cls([DfbcController(plan, params, lim, SETUP.gains, a, t0=0.0) for a in ALPHAS], each, scale)
        res = BatchSimulator(stacked, lim, dt=1e-3).run(x0, pol, 0.6, control_period=SETUP.gains.control_period,
                                                        disturbance=Disturbance(force_scale=scale))
        out.append((res, pol))
    (r0, p0), (r1, p1) = out
    assert np.max(np.abs(r0.u - r1.u)) <= 1e-12 and np.max(np.abs(r0.x - r1.x)) <= 1e-12
    assert np.array_equal(r0.x, r1.x) and p0.saturated_steps == p1.saturated_steps
    assert np.array_equal(np.array(p0.log_ref), np.array(p1.log_ref))


def test_batch_built_directly_equals_from_controllers(params, plan):
    """BatchDfbc(trajectory, params, limits, gains, alphas) is what the controllers give (the
    robustness flights build it so, without one table per vehicle)."""
    lim = params.limits(ROTOR_LIMITS)
    stacked, each, scale = _plants(params)
    x = _starts(params, plan, seed=3)
    a = BatchDfbc(plan, params, lim, SETUP.gains, ALPHAS, t0=0.0)
    b = BatchDfbc.from_controllers([DfbcController(plan, params, lim, SETUP.gains, al, t0=0.0) for al in ALPHAS])
    for k in range(20):
        ua = a.step_state(k * 0.002, x, stacked, scale).u
        ub = b.step_state(k * 0.002, x, SensingParams.of(each, B), scale).u
        assert np.array_equal(ua, ub)


def test_batch_rejects_mismatches(params, plan):
    lim = params.limits(ROTOR_LIMITS)
    with pytest.raises(ValueError, match="disagree"):
        BatchDfbc(plan, [params] * 3, lim, SETUP.gains, alpha=[1.0, 1.2])
    with pytest.raises(ValueError, match="positive"):
        BatchDfbc(plan, params, lim, SETUP.gains, alpha=[1.0, 0.0])
    pol = BatchPolicy(BatchDfbc(plan, params, lim, SETUP.gains, [1.0, 1.1], t0=0.0), params)
    with pytest.raises(ValueError, match="2 controllers"):
        pol(0.0, np.zeros((3, 16)))
