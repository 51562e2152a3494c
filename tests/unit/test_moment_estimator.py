"""Moment-mismatch estimator (SPEC section 4): convergence, zero mismatch, causality, offline version."""
import numpy as np
import pytest

from quad_model.frames import body_velocity
from state_estimator import ConfigError, InputRejected
from state_estimator.moment_estimator import MomentEstimator, MomentEstimatorConfig, offline_moment_estimate
from state_estimator.synthetic_flight import figure_eight, fly_reference, hover_at, synthesize_imu

M_EXT = np.array([0.03, -0.02, 0.005])   # N m, inside the adaptive training box
T_STEP = 1.0                             # s, the disturbance switches on in hover


def _sensors(params, flight, seed):
    imu = synthesize_imu(flight, params, np.random.default_rng(seed))
    vb = body_velocity(flight.x[imu.index, 6:9], flight.x[imu.index, 3:6])
    return imu, vb


def _online(params, imu, vb, config=None):
    est = MomentEstimator(params, config or MomentEstimatorConfig.load())
    return est, np.array([est.update(t, g, r, v).m_ext for t, g, r, v in zip(imu.t, imu.gyro, imu.rpm, vb)])


@pytest.fixture(scope="module")
def step_flight(params):
    """Hover at 1.5 m; a constant external moment acts from T_STEP on (the pilot holds hover against it)."""
    fl = fly_reference(params, hover_at(), 3.0, m_ext=lambda t: M_EXT if t >= T_STEP else np.zeros(3))
    return fl, *_sensors(params, fl, seed=0)


def test_converges_to_injected_moment_within_1s(params, step_flight):
    fl, imu, vb = step_flight
    _, m = _online(params, imu, vb)
    after = imu.t >= T_STEP + 1.0
    err = np.abs(m[after] - M_EXT)
    tol = np.maximum(0.1 * np.abs(M_EXT), 2e-3)
    settle = imu.t[np.flatnonzero(np.any(np.abs(m - M_EXT) > tol, axis=1))[-1] + 1] - T_STEP
    print(f"moment estimator: settles within {settle * 1e3:.0f} ms of the step; max error after 1 s "
          f"{err.max(axis=0) * 1e3} mN m")
    assert np.all(err <= tol)
    assert settle <= 1.0
    # before the step the mismatch is zero and so is the estimate
    before = (imu.t > 0.1) & (imu.t < T_STEP)
    assert np.abs(m[before]).max() <= 2e-3


def test_zero_mismatch_in_dynamic_flight_stays_near_zero(params):
    fl = fly_reference(params, figure_eight(), 4.0)
    imu, vb = _sensors(params, fl, seed=1)
    _, m = _online(params, imu, vb)
    s = imu.t >= 0.5
    print(f"moment estimator, figure eight without mismatch: RMS {np.sqrt(np.mean(m[s] ** 2, axis=0)) * 1e3} mN m")
    # the filter lags products of signals (w^2, Omega x I Omega) a little: low, not zero
    assert np.all(np.sqrt(np.mean(m[s] ** 2, axis=0)) <= 2e-3)
    assert np.abs(m[s]).max() <= 6e-3


def test_estimator_is_causal(params, step_flight):
    """A kick in the gyro at sample k changes no estimate before k."""
    fl, imu, vb = step_flight
    k = 600
    gyro = imu.gyro.copy()
    gyro[k] += [0.5, 0.0, 0.0]
    _, base = _online(params, imu, vb)
    kicked_imu = type(imu)(t=imu.t, specific_force=imu.specific_force, gyro=gyro, rpm=imu.rpm, index=imu.index)
    _, kicked = _online(params, kicked_imu, vb)
    assert np.array_equal(base[:k], kicked[:k])
    assert np.abs(kicked[k] - base[k]).max() > 0


def test_offline_zero_phase_estimate(params, step_flight):
    fl, imu, vb = step_flight
    off = offline_moment_estimate(imu.t, imu.gyro, imu.rpm, vb, params)
    s = (imu.t >= T_STEP + 0.3) & (imu.t <= imu.t[-1] - 0.3)
    assert np.all(np.abs(off.m_ext[s] - M_EXT) <= np.maximum(0.1 * np.abs(M_EXT), 2e-3))
    # zero phase: the step's midpoint sits at the step, where the causal one lags behind it
    _, online = _online(params, imu, vb)
    half = 0.5 * M_EXT[0]
    t_off = imu.t[np.argmax(off.m_ext[:, 0] > half)]
    t_on = imu.t[np.argmax(online[:, 0] > half)]
    assert abs(t_off - T_STEP) <= 0.006 < t_on - T_STEP
    with pytest.raises(ValueError, match="uniform"):
        t = imu.t.copy()
        t[10:] += 0.001
        offline_moment_estimate(t, imu.gyro, imu.rpm, vb, params)


def test_bad_input_rejected_and_gaps_handled(params, step_flight):
    _, imu, vb = step_flight
    est = MomentEstimator(params, MomentEstimatorConfig.load())
    ref = MomentEstimator(params, MomentEstimatorConfig.load())
    for k in range(50):
        a = est.update(imu.t[k], imu.gyro[k], imu.rpm[k], vb[k])
        b = ref.update(imu.t[k], imu.gyro[k], imu.rpm[k], vb[k])
    with pytest.raises(InputRejected, match="non-finite"):
        est.update(imu.t[50], [np.nan, 0, 0], imu.rpm[50], vb[50])
    with pytest.raises(InputRejected, match="not after"):
        est.update(imu.t[49], imu.gyro[49], imu.rpm[49], vb[49])
    assert est.rejected == 2
    a = est.update(imu.t[50], imu.gyro[50], imu.rpm[50], vb[50])
    b = ref.update(imu.t[50], imu.gyro[50], imu.rpm[50], vb[50])
    assert np.array_equal(a.m_ext, b.m_ext)
    # a skipped sample is counted as irregular, a long gap restarts the filter
    est.update(imu.t[52], imu.gyro[52], imu.rpm[52], vb[52])
    assert est.irregular_steps == 1 and est.resets == 0
    est.update(imu.t[52] + 0.5, imu.gyro[53], imu.rpm[53], vb[53])
    assert est.resets == 1
    with pytest.raises(ConfigError, match="Nyquist"):
        MomentEstimatorConfig.load(cutoff_hz=300.0)


@pytest.mark.parametrize("order", [2, 3])
def test_the_compiled_sample_is_the_python_sample_bit_for_bit(params, tmp_path, monkeypatch, order):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))    # built here, from scratch
    config = MomentEstimatorConfig.load(filter_order=order)
    compiled, python = MomentEstimator(params, config), MomentEstimator(params, config, compiled=False)
    assert compiled.step_impl == "compiled C" and python.step_impl.startswith("Python")
    rng = np.random.default_rng(7)
    t = 0.0
    for k in range(1500):
        # regular steps, an irregular one and a gap that restarts the filter
        t += {500: 0.0031, 1000: 1.0}.get(k, 0.002)
        g, r, v = rng.normal(size=3), 5000.0 + 400.0 * rng.normal(size=4), rng.normal(size=3)
        a, b = compiled.update(t, g, r, v), python.update(t, g, r, v)
        assert all(np.array_equal(x, y) for x, y in zip(a, b)), k
    assert compiled.resets == python.resets == 1 and compiled.irregular_steps == python.irregular_steps == 1
    assert list(tmp_path.glob("gcnet_flight/kernels/moment_step_*.so"))
    monkeypatch.setenv("FLIGHT_COMPILED", "0")
    assert MomentEstimator(params, config).step_impl == "Python (not compiled)"
