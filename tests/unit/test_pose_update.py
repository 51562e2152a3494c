"""The EKF's pose update: compiled C and Python floats give the same bits, and the update is the
Kalman update it claims to be (against numpy's solve and products, to rounding)."""
import math

import numpy as np
import pytest

from quad_model.frames import quat_exp, quat_mul
from state_estimator.ekf import EkfConfig, MocapImuEkf
from state_estimator.pose_update import MEASURED, pose_updater

R_DIAG = [1e-6] * 3 + [1e-4] * 3


def quat_log(q: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion -> (3,) rotation vector of the shorter rotation (numpy, as before the kernel)."""
    q = -q if q[3] < 0.0 else q
    vn = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2)
    return 2.0 * q[:3] if vn < 1e-12 else (2.0 * math.atan2(vn, q[3]) / vn) * q[:3]


def _numpy_update(x, P, pos, quat):
    """The textbook update with numpy: K = P H^T (H P H^T + R)^-1."""
    idx = list(MEASURED)
    conj = np.array([-x[6], -x[7], -x[8], x[9]])
    r = np.concatenate([pos - x[0:3], quat_log(quat_mul(conj, quat))])
    pht = P[:, idx]
    K = np.linalg.solve(pht[idx, :] + np.diag(R_DIAG), pht.T).T
    dx = K @ r
    Pn = P - K @ pht.T
    xn = x.copy()
    xn[0:6] += dx[0:6]
    qn = quat_mul(x[6:10], quat_exp(dx[6:9]))
    xn[6:10] = qn / math.sqrt(float(qn @ qn))
    xn[10:16] += dx[9:15]
    return xn, 0.5 * (Pn + Pn.T)


def _inputs(rng, case: int):
    x = rng.normal(size=16)
    x[6:10] /= np.linalg.norm(x[6:10])
    L = rng.normal(size=(15, 15)) * 10.0 ** rng.integers(-4, -1)
    P = L @ L.T + 1e-8 * np.eye(15)
    pos, quat = x[0:3] + 1e-3 * rng.normal(size=3), x[6:10] + 1e-3 * rng.normal(size=4)
    if case == 1:   # the measured quaternion the other sign of the same rotation: the short way round
        quat = -quat
    if case == 2:   # a pose that agrees exactly: zero residual, the log's small-angle branch
        pos, quat = x[0:3].copy(), x[6:10].copy()
    return x, P, pos, quat / np.linalg.norm(quat)


def test_the_compiled_update_is_the_float_update_bit_for_bit(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))    # built here, from scratch
    compiled, what = pose_updater(R_DIAG)
    floats, what_f = pose_updater(R_DIAG, compiled=False)
    assert what == "compiled C" and what_f.startswith("floats")
    rng = np.random.default_rng(11)
    for i in range(90):
        x, P, pos, quat = _inputs(rng, i % 3)
        (xa, Pa), (xb, Pb) = compiled(x, P, pos, quat), floats(x, P, pos, quat)
        assert np.array_equal(xa, xb) and np.array_equal(Pa, Pb), i
        xr, Pr = _numpy_update(x, P, pos, quat)
        np.testing.assert_allclose(xa, xr, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(Pa, Pr, rtol=1e-7, atol=1e-12 * np.abs(P).max())
        assert np.array_equal(Pa, Pa.T) and np.linalg.norm(xa[6:10]) == pytest.approx(1.0, abs=1e-15)
    assert list(tmp_path.glob("gcnet_flight/kernels/ekf_pose_update_*.so"))


def test_the_ekf_names_its_update_and_falls_back_to_floats(monkeypatch):
    assert MocapImuEkf(EkfConfig.load(9.81)).update_impl == "compiled C"
    monkeypatch.setenv("FLIGHT_COMPILED", "0")
    assert MocapImuEkf(EkfConfig.load(9.81)).update_impl == "floats (not compiled)"
