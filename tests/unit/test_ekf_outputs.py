"""The EKF's outputs kernel: compiled C and Python floats give the same bits, the states a
controller reads are numpy's values from before the kernel, and the covariances are the
rotated blocks they claim to be."""
import math

import numpy as np

from state_estimator import outputs as o
from state_estimator.ekf import EkfConfig, MocapImuEkf

_MEAS = [0, 1, 2, 6, 7, 8]


def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """The EKF's rotation matrix before the kernel, on numpy scalars: body to world of (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def rot_to_euler(R: np.ndarray) -> np.ndarray:
    """The EKF's ZYX Euler angles before the kernel."""
    return np.array([math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))),
                     math.atan2(R[1, 0], R[0, 0])])


def _inputs(rng, gimbal: bool = False):
    x = rng.normal(size=16)
    if gimbal:   # pitch at +-90 deg and beyond the clamp's edge: R[2, 0] = -+1
        x[6:10] = [0.0, np.sin(np.pi / 4) * rng.choice([-1, 1]), 0.0, np.cos(np.pi / 4)]
    x[6:10] /= np.linalg.norm(x[6:10])
    L = rng.normal(size=(15, 15)) * 10.0 ** rng.integers(-6, 0)
    return x, L @ L.T, rng.normal(size=3)


def test_compiled_outputs_are_the_float_outputs_bit_for_bit_and_keep_numpys_states(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))    # built here, from scratch
    compiled, what = o.outputs_kernel()
    floats, what_f = o.outputs_kernel(compiled=False)
    assert what == "compiled C" and what_f.startswith("floats")
    rng = np.random.default_rng(3)
    for i in range(600):
        x, P, w = _inputs(rng, gimbal=i % 10 == 0)
        a, b = compiled(x, P, w), floats(x, P, w)
        assert a.shape == (o.N_OUT,) and np.array_equal(a, b)
        R = quat_to_rot(x[6:10])
        assert np.array_equal(a[o.ROTATION].reshape(3, 3), R)
        v = x[3:6]
        # the kernel sums R^T v in the written order; numpy's matmul does too on some CPUs, not on
        # all (its SIMD paths vary by machine), so numpy is held to the last bits only
        written = np.array([R[0, i] * v[0] + R[1, i] * v[1] + R[2, i] * v[2] for i in range(3)])
        assert np.array_equal(a[o.VELOCITY_BODY], written)
        np.testing.assert_allclose(a[o.VELOCITY_BODY], R.T @ v, rtol=0, atol=4e-16 * np.abs(v).sum())
        assert np.array_equal(a[o.EULER], rot_to_euler(R))
        assert np.array_equal(a[o.BODY_RATES], w - x[13:16])
        T = np.eye(6)
        T[3:, 3:] = R
        np.testing.assert_allclose(a[o.POSE_COVARIANCE].reshape(6, 6), T @ P[np.ix_(_MEAS, _MEAS)] @ T.T,
                                   rtol=1e-12, atol=1e-12 * np.abs(P).max())
        twist = np.zeros((6, 6))
        twist[:3, :3], twist[3:, 3:] = R.T @ P[3:6, 3:6] @ R, P[12:, 12:]
        np.testing.assert_allclose(a[o.TWIST_COVARIANCE].reshape(6, 6), twist, rtol=1e-12,
                                   atol=1e-12 * np.abs(P).max())
    assert list(tmp_path.glob("gcnet_flight/kernels/ekf_outputs_*.so"))


def test_the_estimate_carries_the_outputs_and_the_twist_covariance_adds_the_gyro_noise(monkeypatch):
    monkeypatch.setenv("FLIGHT_COMPILED", "0")
    ekf = MocapImuEkf(EkfConfig.load(9.81))
    assert ekf.outputs_impl == "floats (not compiled)"
    ekf.add_pose(0.0, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0, 1.0))
    est = None
    for k in range(20):
        est = ekf.add_imu(0.002 * k, (0.1, 0.0, -9.81), (0.01, -0.02, 0.03)) or est
    assert est is not None
    P = est.covariance
    cov = est.twist_covariance(1e-4)
    np.testing.assert_array_equal(np.diag(cov)[3:], np.diag(P)[12:] + 1e-4)
    assert cov[0, 3] == 0.0 and cov[3, 4] == P[12, 13]
    assert np.array_equal(est.pose_covariance_world()[:3, :3], P[:3, :3])
