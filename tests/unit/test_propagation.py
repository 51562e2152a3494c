"""The EKF's prediction step: compiled C and numpy give the same values (the same bits but for
the sign of an exact zero), one step or a chain of them; the fallback works; and the step is the
error-state propagation it claims to be (F against finite differences of the state)."""
import numpy as np
import pytest

from quad_model import load_params
from state_estimator import EkfConfig, MocapImuEkf
from state_estimator.propagation import covariance_step, propagate_components, propagator


def _inputs(rng, angle_scale):
    x = rng.normal(size=16)
    x[6:10] /= np.linalg.norm(x[6:10])
    x[10:16] *= 0.05
    L = rng.normal(size=(15, 15)) * 10.0 ** rng.integers(-6, -1)
    f = rng.normal(scale=5.0, size=3) + np.array([0.0, 0.0, -9.81])
    w = rng.normal(scale=angle_scale, size=3)
    return x, L @ L.T, f, w, float(0.002 * rng.uniform(0.05, 1.0))


def test_the_compiled_step_is_the_numpy_step_bit_for_bit(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))    # built here, from scratch
    q = np.diag(np.random.default_rng(0).uniform(1e-8, 1e-2, 15))
    compiled, what = propagator(9.81, q)
    numpy_step, what_np = propagator(9.81, q, compiled=False)
    assert what == "compiled C" and what_np.startswith("numpy")
    rng = np.random.default_rng(1)
    # rotations per step far below, near and above the series' threshold (1e-4 rad)
    for scale in (1e-6, 3e-2, 5.0):
        for _ in range(300):
            x, P, f, w, dt = _inputs(rng, scale)
            (xa, Pa), (xb, Pb) = compiled(x, P, f, w, dt), numpy_step(x, P, f, w, dt)
            assert np.array_equal(xa, xb) and np.array_equal(Pa, Pb)
    # a chain of steps (a pose's re-propagation): each from the one before, as K single steps
    f, w, dt = rng.normal(size=(40, 3)), rng.normal(scale=0.5, size=(40, 3)), rng.uniform(1e-4, 2e-3, 40)
    for k in (1, 12, 40):   # 40: more than the compiled chain's first buffers hold
        got, ref = compiled.chain(x, P, f[:k], w[:k], dt[:k]), numpy_step.chain(x, P, f[:k], w[:k], dt[:k])
        xs, Ps = x, P
        for (xa, Pa), (xb, Pb), i in zip(got, ref, range(k)):
            xs, Ps = compiled(xs, Ps, f[i], w[i], float(dt[i]))
            assert np.array_equal(xa, xb) and np.array_equal(Pa, Pb)
            assert np.array_equal(xa, xs) and np.array_equal(Pa, Ps)
    assert list(tmp_path.glob("gcnet_flight/kernels/ekf_propagate_*.so"))


def test_without_a_compiler_the_ekf_predicts_in_numpy(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    ekf = MocapImuEkf(EkfConfig.load(load_params().gravity))
    assert ekf.propagation_impl.startswith("numpy (") and "no-such-cc" in ekf.propagation_impl
    monkeypatch.delenv("CC")
    monkeypatch.setenv("FLIGHT_COMPILED", "0")
    assert MocapImuEkf(EkfConfig.load(9.81)).propagation_impl == "numpy (not compiled)"


def test_the_covariance_step_is_f_p_ft_plus_q_dt_and_f_linearizes_the_state_step():
    rng = np.random.default_rng(2)
    x, P, f, w, dt = _inputs(rng, 0.5)
    step, _ = propagator(9.81, np.eye(15), compiled=False)
    xn, Pn = step(x, P, f, w, dt)
    F = step.F
    np.testing.assert_allclose(Pn, F @ P @ F.T + np.eye(15) * dt, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(covariance_step(F, P, np.zeros((15, 15)), dt), F @ P @ F.T, rtol=1e-12, atol=1e-18)
    # the velocity rows of F against a finite difference of the state step in the accel bias
    eps = 1e-6
    xp = x.copy()
    xp[10] += eps
    dv = (np.array(propagate_components(xp.tolist(), f.tolist(), w.tolist(), dt, 9.81)[0][3:6]) - xn[3:6]) / eps
    assert dv == pytest.approx(F[3:6, 9], rel=1e-4, abs=1e-9)
