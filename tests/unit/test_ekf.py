"""Mocap/IMU EKF: accuracy on a simulated flight, dropouts, latency handling, determinism, bad input."""
import numpy as np
import pytest

from quad_model.frames import rotation_matrix
from state_estimator import ConfigError, EkfConfig, InputRejected, MocapImuEkf
from state_estimator.synthetic_flight import (attitude_error, feed_ekf, figure_eight, fly_reference, synthesize_imu,
                                              synthesize_mocap)

SETTLE = 1.0            # s: the filter starts from v = 0 and zero biases
DROPOUT = (5.0, 5.5)    # s


@pytest.fixture(scope="module")
def flight(params):
    """8 s figure eight (~1.3 m/s, up to ~20 deg tilt) with IMU bias and noise, mocap at 120 Hz, 10 ms late."""
    fl = fly_reference(params, figure_eight(), 8.0)
    rng = np.random.default_rng(7)
    imu = synthesize_imu(fl, params, rng)
    mocap = synthesize_mocap(fl, rng, latency=0.01)
    holes = synthesize_mocap(fl, np.random.default_rng(8), latency=0.01, dropouts=(DROPOUT,))
    return fl, imu, mocap, holes


def run_ekf(config, imu, mocap, arrival=None, ahead=None):
    """Feed imu samples and poses interleaved by arrival time; -> (filter, list of estimates or None).

    ``ahead(k)``: how many ``prepare`` steps to offer after imu sample k (None: never; a count
    larger than the work left stops at the first False)."""
    ekf = MocapImuEkf(config)
    ekf.steps_ahead = 0

    def offer(k):
        for _ in range(ahead(k)):
            if not ekf.prepare():
                break
            ekf.steps_ahead += 1

    return ekf, feed_ekf(ekf, imu, mocap, arrival, offer if ahead else None)


def assert_same_outputs(a_out, b_out):
    assert [e is None for e in a_out] == [e is None for e in b_out]
    for a, b in zip(a_out, b_out):
        if a is not None:
            assert np.array_equal(a.position, b.position) and np.array_equal(a.quaternion, b.quaternion)
            assert np.array_equal(a.velocity_world, b.velocity_world) and np.array_equal(a.covariance, b.covariance)
            assert np.array_equal(a.accel_bias, b.accel_bias) and np.array_equal(a.gyro_bias, b.gyro_bias)


def errors(fl, imu, out):
    """-> t (K,), position, velocity [m, m/s] and attitude [deg] error norms at the estimated samples."""
    k = np.array([i for i, e in enumerate(out) if e is not None])
    truth = fl.x[imu.index[k]]
    pos = np.array([out[i].position for i in k])
    vel = np.array([out[i].velocity_world for i in k])
    eul = np.array([out[i].euler for i in k])
    return (imu.t[k], np.linalg.norm(pos - truth[:, 0:3], axis=1), np.linalg.norm(vel - truth[:, 3:6], axis=1),
            np.rad2deg(attitude_error(eul, truth[:, 6:9])))


def rmse(e):
    return float(np.sqrt(np.mean(e ** 2)))


@pytest.fixture(scope="module")
def nominal(params, flight):
    fl, imu, mocap, _ = flight
    return run_ekf(EkfConfig.load(params.gravity), imu, mocap)


def test_accuracy_on_flight(flight, nominal, params):
    fl, imu, mocap, _ = flight
    ekf, out = nominal
    t, ep, ev, ea = errors(fl, imu, out)
    s = t >= SETTLE
    print(f"EKF figure eight: position RMSE {rmse(ep[s]) * 1e3:.2f} mm, velocity RMSE {rmse(ev[s]) * 1e2:.2f} cm/s, "
          f"attitude RMSE {rmse(ea[s]):.3f} deg")
    assert rmse(ep[s]) <= 0.01
    assert rmse(ev[s]) <= 0.05
    assert rmse(ea[s]) <= 1.0
    # the biases of synthesize_imu's defaults are found
    last = out[-1]
    np.testing.assert_allclose(last.accel_bias, [0.15, -0.1, 0.2], atol=0.03)
    np.testing.assert_allclose(last.gyro_bias, [0.01, -0.02, 0.015], atol=0.002)
    # body rates are the bias-corrected gyro, body velocity is R^T v
    truth = fl.x[imu.index[-1]]
    np.testing.assert_allclose(last.body_rates, truth[9:12], atol=0.05)
    R = rotation_matrix(last.euler)
    np.testing.assert_allclose(last.velocity_body, R.T @ last.velocity_world, atol=1e-12)
    cov = last.covariance
    assert cov.shape == (15, 15) and np.all(np.linalg.eigvalsh(cov) > 0)
    assert ekf.stats.poses_applied == ekf.stats.poses_queued - 1  # the last one is not yet due
    assert ekf.stats.imu_rejected == ekf.stats.poses_late == ekf.stats.poses_stale == 0


def test_first_output_at_first_pose_apply_tick(flight, nominal, params):
    _, imu, mocap, _ = flight
    _, out = nominal
    delay = EkfConfig.load(params.gravity).mocap_apply_delay
    first = next(i for i, e in enumerate(out) if e is not None)
    assert imu.t[first] >= mocap.stamp[0] + delay > imu.t[first - 1]
    assert all(e is not None for e in out[first:])
    assert out[first].stamp == imu.t[first]


def test_dropout_stays_bounded_and_recovers(flight, params):
    fl, imu, _, holes = flight
    ekf, out = run_ekf(EkfConfig.load(params.gravity), imu, holes)
    t, ep, ev, ea = errors(fl, imu, out)
    during = (t >= DROPOUT[0]) & (t < DROPOUT[1] + 0.02)
    after = t >= DROPOUT[1] + 0.2
    print(f"EKF 0.5 s dropout: max position error {ep[during].max() * 1e3:.2f} mm, velocity {ev[during].max() * 1e2:.2f} "
          f"cm/s, attitude {ea[during].max():.3f} deg; after: position RMSE {rmse(ep[after]) * 1e3:.2f} mm")
    assert ep[during].max() <= 0.05
    assert ea[during].max() <= 1.0
    assert rmse(ep[after]) <= 0.01 and ep[after].max() <= 0.02
    assert rmse(ev[after]) <= 0.05


def test_latency_compensation_beats_ignoring_it(flight, nominal, params):
    fl, imu, mocap, _ = flight
    t, ep, ev, _ = errors(fl, imu, nominal[1])
    # the naive filter takes each pose as a measurement of the imu tick at which it arrived
    naive_cfg = EkfConfig.load(params.gravity, compensate_latency=False, mocap_apply_delay=0.01)
    tn, epn, evn, _ = errors(fl, imu, run_ekf(naive_cfg, imu, mocap)[1])
    s, sn = t >= SETTLE, tn >= SETTLE
    print(f"EKF latency: compensated position RMSE {rmse(ep[s]) * 1e3:.2f} mm, ignored {rmse(epn[sn]) * 1e3:.2f} mm; "
          f"velocity {rmse(ev[s]) * 1e2:.2f} vs {rmse(evn[sn]) * 1e2:.2f} cm/s")
    assert rmse(ep[s]) < 0.5 * rmse(epn[sn])
    assert rmse(ev[s]) < rmse(evn[sn])


def test_output_independent_of_arrival_order(flight, nominal, params):
    fl, imu, mocap, _ = flight
    cfg = EkfConfig.load(params.gravity)
    n = 2000  # 4 s is enough to cover many pose/imu interleavings
    sub_imu = type(imu)(t=imu.t[:n], specific_force=imu.specific_force[:n], gyro=imu.gyro[:n],
                        rpm=imu.rpm[:n], index=imu.index[:n])
    rng = np.random.default_rng(3)
    # any arrival in [s, s + delay) is before the apply tick; several poses then queue in random order
    arrival = mocap.stamp + rng.uniform(0.0, 0.999 * cfg.mocap_apply_delay, mocap.stamp.size)
    _, shuffled = run_ekf(cfg, sub_imu, mocap, arrival)
    assert_same_outputs(shuffled, nominal[1][:n])


@pytest.mark.parametrize("pattern", ["all", "one", "random"])
def test_work_done_ahead_changes_no_output(flight, nominal, params, pattern):
    """Poses applied ahead by prepare() between samples (all the work, one step a sample, or a
    random number of steps) give the filter's outputs bit for bit, for in-order and shuffled
    arrivals and through a mocap dropout; the apply ticks are then left with little to do."""
    fl, imu, mocap, holes = flight
    cfg = EkfConfig.load(params.gravity)
    n = 1500
    sub = type(imu)(t=imu.t[:n], specific_force=imu.specific_force[:n], gyro=imu.gyro[:n], rpm=imu.rpm[:n],
                    index=imu.index[:n])
    rng = np.random.default_rng({"all": 1, "one": 2, "random": 3}[pattern])
    ahead = {"all": lambda k: 100, "one": lambda k: 1, "random": lambda k: int(rng.integers(0, 4))}[pattern]
    ekf, out = run_ekf(cfg, sub, mocap, ahead=ahead)
    plain, plain_out = run_ekf(cfg, sub, mocap)
    assert_same_outputs(out, plain_out)
    assert ekf.stats == plain.stats and ekf.stats.poses_applied > 100
    # work went ahead: with every step taken, the ~10 re-propagated samples and the update of each pose
    assert ekf.steps_ahead > (8 if pattern == "all" else 3.5) * ekf.stats.poses_applied
    arrival = mocap.stamp + np.random.default_rng(4).uniform(0.0, 0.999 * cfg.mocap_apply_delay, mocap.stamp.size)
    assert_same_outputs(run_ekf(cfg, sub, mocap, arrival, ahead=ahead)[1], run_ekf(cfg, sub, mocap, arrival)[1])
    t_drop = int(np.searchsorted(imu.t, DROPOUT[1] + 0.3))
    long = type(imu)(t=imu.t[:t_drop], specific_force=imu.specific_force[:t_drop], gyro=imu.gyro[:t_drop],
                     rpm=imu.rpm[:t_drop], index=imu.index[:t_drop])
    a_ekf, a_out = run_ekf(cfg, long, holes, ahead=ahead)
    b_ekf, b_out = run_ekf(cfg, long, holes)
    assert_same_outputs(a_out, b_out)
    assert a_ekf.stats == b_ekf.stats


def test_late_pose_is_dropped_and_counted(flight, params):
    _, imu, mocap, _ = flight
    ekf = MocapImuEkf(EkfConfig.load(params.gravity))
    ekf.add_pose(mocap.stamp[0], mocap.position[0], mocap.quaternion[0])
    for k in range(40):
        ekf.add_imu(imu.t[k], imu.specific_force[k], imu.gyro[k])
    # captured at 0 s, due at 0.02 s, arriving after the 0.078 s tick: too late to keep determinism
    assert ekf.add_pose(0.0 + 1e-6, mocap.position[0], mocap.quaternion[0]) is False
    assert ekf.stats.poses_late == 1
    i = int(np.flatnonzero(mocap.stamp + 0.02 > imu.t[39])[0])  # the first pose still due later
    assert ekf.add_pose(mocap.stamp[i], mocap.position[i], mocap.quaternion[i]) is True
    assert ekf.add_pose(mocap.stamp[i], mocap.position[i], mocap.quaternion[i]) is False
    assert ekf.stats.poses_duplicate == 1


def test_non_finite_input_rejected_without_trace(flight, nominal, params):
    _, imu, mocap, _ = flight
    ekf, _ = run_ekf(EkfConfig.load(params.gravity), type(imu)(
        t=imu.t[:500], specific_force=imu.specific_force[:500], gyro=imu.gyro[:500],
        rpm=imu.rpm[:500], index=imu.index[:500]), mocap)
    before = ekf.estimate()
    with pytest.raises(InputRejected, match="non-finite"):
        ekf.add_imu(imu.t[500], [0.0, np.nan, -9.8], imu.gyro[500])
    with pytest.raises(InputRejected, match="non-finite"):
        ekf.add_imu(imu.t[500], imu.specific_force[500], [np.inf, 0.0, 0.0])
    with pytest.raises(InputRejected, match="non-finite"):
        ekf.add_pose(imu.t[499], [np.nan, 0, 0], [0, 0, 0, 1])
    with pytest.raises(InputRejected, match="not after"):
        ekf.add_imu(imu.t[499], imu.specific_force[499], imu.gyro[499])
    with pytest.raises(InputRejected, match="unit norm"):
        ekf.add_pose(imu.t[499], [0, 0, 0], [0, 0, 0, 0])
    assert ekf.stats.imu_rejected == 3 and ekf.stats.poses_rejected == 2
    assert np.array_equal(ekf.estimate().position, before.position)
    # and the filter goes on exactly as if the bad samples had never come
    e = ekf.add_imu(imu.t[500], imu.specific_force[500], imu.gyro[500])
    assert np.all(np.isfinite(e.position)) and np.all(np.isfinite(e.covariance))


def test_time_jump_resets_and_reinitializes(flight, params):
    _, imu, mocap, _ = flight
    ekf = MocapImuEkf(EkfConfig.load(params.gravity))
    ekf.add_pose(mocap.stamp[0], mocap.position[0], mocap.quaternion[0])
    for k in range(20):
        ekf.add_imu(imu.t[k], imu.specific_force[k], imu.gyro[k])
    assert ekf.initialized
    assert ekf.add_imu(imu.t[19] + 1.0, imu.specific_force[20], imu.gyro[20]) is None
    assert not ekf.initialized and ekf.stats.resets == 1


def test_config_is_validated(params):
    with pytest.raises(ConfigError, match="unknown EKF parameter"):
        EkfConfig.load(params.gravity, accel_noise=0.1)
    with pytest.raises(ConfigError, match="history_duration"):
        EkfConfig.load(params.gravity, history_duration=0.01)
    with pytest.raises(ConfigError, match="must be positive"):
        EkfConfig.load(params.gravity, gyro_noise_density=0.0)
    with pytest.raises(ConfigError, match="true or false"):
        EkfConfig.load(params.gravity, compensate_latency=1.0)


def test_pose_takes_effect_exactly_at_its_apply_tick(flight, nominal, params):
    """Contract: a pose captured at s changes nothing before the first imu with stamp >= s + delay."""
    _, imu, mocap, _ = flight
    cfg = EkfConfig.load(params.gravity)
    n, i = 600, 100
    sub_imu = type(imu)(t=imu.t[:n], specific_force=imu.specific_force[:n], gyro=imu.gyro[:n],
                        rpm=imu.rpm[:n], index=imu.index[:n])
    moved = type(mocap)(stamp=mocap.stamp, arrival=mocap.arrival, position=mocap.position.copy(),
                        quaternion=mocap.quaternion)
    moved.position[i] += [0.01, 0.0, 0.0]
    _, out = run_ekf(cfg, sub_imu, moved)
    ref = nominal[1][:n]
    apply = int(np.flatnonzero(sub_imu.t >= mocap.stamp[i] + cfg.mocap_apply_delay)[0])
    for k in range(n):
        if ref[k] is None:
            continue
        same = np.array_equal(out[k].position, ref[k].position)
        assert same == (k < apply), f"imu sample {k} (apply tick {apply})"
