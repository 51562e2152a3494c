"""INDI tracker (dfbc_indi.indi) and the DFBC in the batch simulator with perfect sensing."""
import numpy as np
import pytest

from quad_model import BatchSimulator
from quad_model.trim import hover_command, hover_state

from dfbc_indi.controller import ROTOR_LIMITS, BatchPolicy, DfbcController, DfbcSetup
from dfbc_indi.indi import S_PITCH, S_ROLL, S_YAW, IndiGains, IndiTracker, ReferencePoint, TrackerConfigError
from dfbc_indi.sweep import SweepSpec, fly_dfbc

SETUP = DfbcSetup.load()
SPEC = SweepSpec.from_mapping(SETUP.raw.get("sweep"))


@pytest.fixture(scope="module")
def plan():
    return SETUP.plan()


def test_gains_are_validated():
    with pytest.raises(TrackerConfigError, match="unknown tracker key"):
        IndiGains.from_mapping({"kp": 1.0})
    with pytest.raises(TrackerConfigError, match="kd_vel"):
        IndiGains(kd_vel=(1.0, -1.0, 1.0))
    with pytest.raises(TrackerConfigError, match="filter_cutoff_hz"):
        IndiGains(filter_cutoff_hz=400.0)


def test_mixer_priority(params):
    lim = params.limits(ROTOR_LIMITS)
    trk = IndiTracker(params, lim, SETUP.gains)
    hover_v = 4 * (7500.0 ** 2)
    # inside the limits every demand is met exactly (orthogonal sign patterns)
    v, sat = trk.mix(hover_v, 1e7, -2e7, 5e6)
    assert not sat
    np.testing.assert_allclose([v.sum(), S_ROLL @ v, S_PITCH @ v, S_YAW @ v], [hover_v, 1e7, -2e7, 5e6], rtol=1e-9)
    # a large yaw demand is scaled down first: thrust, roll and pitch stay exact
    v, sat = trk.mix(4 * 11000.0 ** 2, 2e7, 0.0, 4e8)
    assert sat and np.all(v <= trk.v_max * (1 + 1e-12)) and np.all(v >= trk.v_min * (1 - 1e-12))
    np.testing.assert_allclose([v.sum(), S_ROLL @ v, S_PITCH @ v], [4 * 11000.0 ** 2, 2e7, 0.0], rtol=1e-9)
    assert 0 < S_YAW @ v < 4e8
    # at full collective the roll differential is kept, the collective gives way
    v, sat = trk.mix(4 * 12000.0 ** 2, 4e7, 0.0, 0.0)
    assert sat
    assert S_ROLL @ v == pytest.approx(4e7, rel=1e-9) and v.sum() < 4 * 12000.0 ** 2
    # an impossible roll/pitch demand is scaled to the rotor range, nothing leaves the limits
    v, _ = trk.mix(hover_v, 1e9, 1e9, 1e9)
    assert np.all(v <= trk.v_max * (1 + 1e-12)) and np.all(v >= trk.v_min * (1 - 1e-12))


def test_hover_holds_at_the_trim(params):
    lim = params.limits(ROTOR_LIMITS)
    p0 = np.array([0.5, -0.5, -1.5])
    ref = ReferencePoint(p0, np.zeros(3), np.zeros(3), yaw=0.3)

    class Hold:
        def __init__(self):
            self.trk = IndiTracker(params, lim, SETUP.gains)

        def __call__(self, t, x):
            from dfbc_indi.controller import measurement_from_state
            return self.trk.step(t, measurement_from_state(x[0], params), ref).u[None]

    x0 = hover_state(params, p0, 0.3)
    pol = Hold()
    u0 = pol(0.0, x0[None])
    np.testing.assert_allclose(u0, hover_command(params, lim), atol=2e-3)
    pol = Hold()
    res = BatchSimulator(params, lim).run(x0[None], pol, 2.0, control_period=SETUP.gains.control_period)
    assert not res.crashed[0]
    assert np.max(np.abs(res.x[:, 0, 0:3] - p0)) < 1e-3
    assert np.max(np.abs(res.x[:, 0, 8] - 0.3)) < 1e-3


def _check_flight(r, rmse_max=0.05, err_max=0.15):
    assert r.finished, f"{r.outcome} {r.crash_reason} at {r.crash_time}"
    assert r.rmse <= rmse_max, f"position RMSE {r.rmse:.3f} m"
    assert r.max_error <= err_max, f"max position error {r.max_error:.3f} m"
    assert 0.0 <= r.u_min and r.u_max <= 1.0
    assert all(t is not None for t in r.lap_times)


def test_tracks_four_laps_at_alpha_one(params, plan):
    r = fly_dfbc(plan, params, SETUP.gains, 1.0, SPEC, weight=False, keep_series=True)
    _check_flight(r)
    assert r.saturated_fraction == 0.0
    # lap marks follow the plan, energy grows over the flight
    np.testing.assert_allclose(r.lap_times, r.planned_lap_times, atol=0.1)
    assert np.all(np.diff(r.series["E"]) >= 0) and r.series["E"][-1] == pytest.approx(r.energy, rel=1e-3)
    # the rotor speed commands that reach the plant stay within the waypoint limits
    lim = params.limits(ROTOR_LIMITS)
    w = lim.to_rpm(r.series["u"])
    assert np.all(w >= lim.w_min - 1e-6) and np.all(w <= lim.w_max + 1e-6)


def test_tracks_with_the_side_weight_at_alpha_08(params, plan):
    r = fly_dfbc(plan, params, SETUP.gains, 0.8, SPEC, weight=True)
    _check_flight(r)


def test_controller_starts_at_the_first_step(params, plan):
    lim = params.limits(ROTOR_LIMITS)
    ctrl = DfbcController(plan, params, lim, SETUP.gains, alpha=1.25)
    pol = BatchPolicy([ctrl], params)
    x0 = hover_state(params, plan.waypoints[0])
    pol(7.0, x0[None])
    assert ctrl.t0 == 7.0
    np.testing.assert_allclose(ctrl.reference(7.0 + 2.0).pos, plan.sample(2.5).pos[0])
    assert ctrl.duration == pytest.approx(40.0 / 1.25)
