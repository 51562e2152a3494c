"""Pure plant pieces: the plant core against the batch simulator, disturbances, sensors, mocap."""
import math

import numpy as np
import pytest

from quad_model import BatchSimulator, Disturbance, hover_command, hover_state
from quad_sim.disturbances import PlantConfigError, DisturbanceState
from quad_sim.mocap import MocapConfig, MocapCore
from quad_sim.plant import PlantCore
from quad_sim.sensors import SensorConfig
from quad_sim.config_check import checked_disturbances, checked_mocap


def test_plant_core_matches_batch_simulator(params):
    """With perfect sensors the plant core is the batch simulator, tick by tick."""
    lim = params.limits("hover")
    x0 = hover_state(params, (0.0, 0.0, -1.5))
    dist = checked_disturbances({"constant_moment": [0.004, -0.003, 0.0],
                                           "side_weight": {"moment": [-0.01, 0, 0], "mass": 0.02}})
    plant = PlantCore(params, lim, x0, 1e-3, 2, dist)
    u_seq = [np.full(4, hover_command(params, lim)) + 0.02 * np.sin([k, 2 * k, 3 * k, 4 * k]) for k in range(100)]
    for u in u_seq:
        plant.step(u)
    sim = BatchSimulator(params, lim, dt=1e-3)
    res = sim.run(x0[None], lambda t, x: u_seq[int(round(t / 2e-3))][None], 0.2, control_period=2e-3,
                  disturbance=Disturbance(moment=np.array([0.004 - 0.01, -0.003, 0.0]),
                                          force_scale=params.mass / (params.mass + 0.02)))
    np.testing.assert_allclose(plant.x, res.final_state[0], atol=1e-9)
    assert plant.t == pytest.approx(0.2)


def test_plant_readings_at_hover(params):
    lim = params.limits("hover")
    plant = PlantCore(params, lim, hover_state(params, (0, 0, -1)))
    r = plant.readings()
    np.testing.assert_allclose(r.accel, [0, 0, -9.81], atol=1e-9)
    np.testing.assert_allclose(r.gyro, 0.0)
    noisy = PlantCore(params, lim, hover_state(params, (0, 0, -1)),
                      sensors=SensorConfig(accel_noise=0.1, gyro_noise=0.01, accel_bias=np.array([0.2, 0, 0])),
                      seed=3)
    samples = np.array([noisy.readings().accel for _ in range(2000)])
    assert samples[:, 0].mean() == pytest.approx(0.2, abs=0.01)
    assert samples[:, 1].std() == pytest.approx(0.1, rel=0.1)


def test_plant_crash_ends_stepping(params):
    lim = params.limits("hover")
    x0 = hover_state(params, (0, 0, -0.05))
    plant = PlantCore(params, lim, x0)
    for _ in range(200):
        reason = plant.step(np.zeros(4))
    assert reason == "ground"
    assert plant.x[2] < 0.0  # frozen at the last state before contact


def test_forward_pitch_moment_is_negative_and_low_pass():
    cfg = checked_disturbances({"forward_pitch": {"gain": 0.004, "cutoff_hz": 1.0}})
    st = DisturbanceState(cfg)
    m_first = st.moment(2.0, 1e-3)[1]
    for _ in range(3000):
        m = st.moment(2.0, 1e-3)
    assert m_first > -0.016 * 0.05          # the filter lags
    assert m[1] == pytest.approx(-0.004 * 4.0, rel=1e-3)
    assert st.moment(-2.0, 1e-3)[1] < 0.0   # still negative a moment after reversing: low frequency


def test_model_scale_and_bad_disturbances(params):
    cfg = checked_disturbances({"model_scale": {"kw": 0.95, "tau": 1.5}})
    pp = cfg.plant_params(params)
    assert pp.kw == pytest.approx(0.95 * params.kw) and pp.tau == pytest.approx(0.09)
    with pytest.raises(PlantConfigError, match="'kww'"):
        checked_disturbances({"model_scale": {"kww": 1.0}}).plant_params(params)
    with pytest.raises(PlantConfigError, match="constant_moment"):
        checked_disturbances({"constant_moment": [1, 2]})
    with pytest.raises(PlantConfigError, match="disturbances.wind: unknown key"):
        checked_disturbances({"wind": 3})
    with pytest.raises(PlantConfigError, match="side_weight.mass"):
        checked_disturbances({"side_weight": {"mass": "heavy"}})


def test_mocap_rate_latency_dropouts():
    core = MocapCore(MocapConfig(rate=100.0, latency=0.01, dropouts=((0.5, 1.0),)), np.random.default_rng(0))
    released = []
    for k in range(1000):  # 2 s at 500 Hz
        t = k * 0.002
        for pose in core.tick(t, np.array([t, 0.0, -1.0]), np.zeros(3)):
            released.append((t, pose))
    stamps = np.array([p.stamp for _, p in released])
    assert 140 <= len(released) <= 152           # 100 Hz for 1.5 s of the 2 s
    assert not np.any((stamps >= 0.5) & (stamps < 1.0))
    lags = np.array([t - p.stamp for t, p in released])
    assert np.all(lags >= 0.01 - 1e-9) and np.all(lags < 0.012 + 1e-9)
    np.testing.assert_allclose([p.position[0] for _, p in released], stamps)  # the pose of its stamp


def test_mocap_config_errors():
    with pytest.raises(PlantConfigError, match=r"mocap.dropouts: window 0: the end must come after the start"):
        checked_mocap({"dropouts": [[1.0, 0.5]]})
    with pytest.raises(PlantConfigError, match="rate"):
        checked_mocap({"rate": 0})
    assert checked_mocap({"attitude_noise_deg": 0.2}).attitude_noise == pytest.approx(math.radians(0.2))
