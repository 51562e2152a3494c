"""gcnet_training: a small training on real OCP solutions learns, resumes exactly, exports with parity."""
from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
import torch

from gcnet_controller.policy import REQUIRED_METADATA, GcnetPolicy
from gcnet_training.export import export_onnx, parity_error
from gcnet_training.network import GcNet
from gcnet_training.ocp import EnergyOptimalOCP
from gcnet_training.scenario_info import scenario_info
from gcnet_training.scenarios import load_ocp_scenario
from gcnet_training.train import BEST, CHECKPOINT, LOSS_CURVE, TrainConfig, TrainingData, load_best, train
from quad_model import load_params

N_TRAJ = 16
N_INTERVALS = 12   # coarse collocation: enough for a learning check, ~0.1 s per solve


@pytest.fixture(scope="module")
def small_data() -> TrainingData:
    """A tiny hover_nominal dataset solved with the real OCP (14 train / 2 test trajectories).

    Built in memory in the dataset's sample layout (node and midpoint samples of each
    trajectory, split by trajectory) rather than through shards on disk.
    """
    scen = load_ocp_scenario("hover_nominal")
    ocp = EnergyOptimalOCP(scen, N=N_INTERVALS)
    x0s = scen.sample_uniform(np.random.default_rng(3), N_TRAJ)
    sols = [ocp.solve(x0) for x0 in x0s]
    sols = [s for s in sols if s.success]
    assert len(sols) >= N_TRAJ - 2, "the OCP failed on too many small problems"
    test = sols[-2:]
    train_ = sols[:-2]

    def stack(ss):
        return np.concatenate([s.x for s in ss]), np.concatenate([s.u for s in ss])

    x_tr, u_tr = stack(train_)
    x_te, u_te = stack(test)
    return TrainingData(scenario_info("hover_nominal"), "f" * 64, x_tr, u_tr, x_te, u_te,
                        len(train_), len(test), len(sols), "<in-memory>")


def _quiet(_msg: str) -> None:
    pass


def test_small_training_reduces_loss(small_data, tmp_path):
    res = train(small_data, tmp_path, TrainConfig(epochs=60, seed=1, early_stop_patience=60),
                log=_quiet)
    h = res.history
    assert res.epochs_run == 60
    assert h[-1]["train_mse"] < 0.2 * h[0]["train_mse"]
    assert res.best_test_mse < h[0]["test_mse"]
    for name in (CHECKPOINT, BEST, LOSS_CURVE, "history.json", "result.json"):
        assert (tmp_path / name).is_file(), name
    # normalization statistics are those of the training split only
    net, rec = load_best(tmp_path)
    np.testing.assert_allclose(net.in_mean.numpy(), small_data.x_train.mean(0), rtol=1e-5, atol=1e-6)
    std = small_data.x_train.std(0)
    np.testing.assert_allclose(net.in_std.numpy()[std > 1e-8], std[std > 1e-8], rtol=1e-5)
    assert rec["test_mse"] == res.best_test_mse
    assert rec["test_mse_by_dataset"] == {"<in-memory>": pytest.approx(res.best_test_mse, rel=1e-5)}


def test_interrupted_training_resumes_identically(small_data, tmp_path):
    cfg = dict(seed=2, early_stop_patience=100)
    full = train(small_data, tmp_path / "full", TrainConfig(epochs=6, **cfg), log=_quiet)
    train(small_data, tmp_path / "cut", TrainConfig(epochs=3, **cfg), log=_quiet)
    msgs = []
    resumed = train(small_data, tmp_path / "cut", TrainConfig(epochs=6, **cfg), log=msgs.append)
    assert any("resumed" in m and "epoch 3" in m for m in msgs)
    assert [h["test_mse"] for h in resumed.history] == pytest.approx([h["test_mse"] for h in full.history], rel=1e-6)
    a = torch.load(tmp_path / "full" / CHECKPOINT, weights_only=False)["model"]
    b = torch.load(tmp_path / "cut" / CHECKPOINT, weights_only=False)["model"]
    for k in a:
        torch.testing.assert_close(a[k], b[k])


def test_resume_refuses_other_data(small_data, tmp_path):
    train(small_data, tmp_path, TrainConfig(epochs=1), log=_quiet)
    other = TrainingData(**{**small_data.__dict__, "manifest_sha256": "e" * 64})
    with pytest.raises(ValueError, match="another dataset snapshot"):
        train(other, tmp_path, TrainConfig(epochs=2), log=_quiet)
    train(other, tmp_path, TrainConfig(epochs=1), fresh=True, log=_quiet)


def test_training_can_start_from_a_trained_model(small_data, tmp_path):
    base = train(small_data, tmp_path / "base", TrainConfig(epochs=30, seed=1, early_stop_patience=30), log=_quiet)
    msgs = []
    refined = train(small_data, tmp_path / "refined", TrainConfig(epochs=1, seed=2, init_from=str(tmp_path / "base")),
                    log=msgs.append)
    scratch = train(small_data, tmp_path / "scratch", TrainConfig(epochs=1, seed=2), log=_quiet)
    assert any("initialized from" in m for m in msgs)
    assert refined.history[0]["test_mse"] < 0.5 * scratch.history[0]["test_mse"]
    assert refined.history[0]["test_mse"] < 2.0 * base.best_test_mse
    a, _ = load_best(tmp_path / "base")
    b, _ = load_best(tmp_path / "refined")
    torch.testing.assert_close(a.in_mean, b.in_mean)   # the normalization travels with the weights


def test_export_parity_and_metadata(small_data, tmp_path):
    train(small_data, tmp_path, TrainConfig(epochs=3), log=_quiet)
    path = tmp_path / "hover_nominal.onnx"
    meta = export_onnx(tmp_path, path)
    net, rec = load_best(tmp_path)
    # the raw state goes in (normalization inside the graph): 10,000 random inputs agree
    assert parity_error(net, path, n=10_000, seed=5) <= 1e-5
    props = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    for key in REQUIRED_METADATA + ("training_time_s", "framework_versions", "dataset_trajectories_train"):
        assert key in props, key
    assert props["dataset_manifest_sha256"] == "f" * 64
    assert json.loads(props["rotor_limits"]) == {"name": "hover", "w_min": 5000.0, "w_max": 10000.0}
    assert float(props["test_mse"]) == pytest.approx(rec["test_mse"])
    assert meta["variant"] == "nominal" and meta["task"] == "hover"
    # the vehicle it was made for, by name and content hash (a flight of another refuses it)
    bebop = load_params()
    assert (props["vehicle"], props["vehicle_hash"]) == ("bebop", bebop.content_hash)
    pol = GcnetPolicy.load(path, expect_variant="nominal", expect_task="hover", expect_vehicle=bebop)
    x = small_data.x_test[:50]
    with torch.no_grad():
        ref = net(torch.from_numpy(x.astype(np.float32))).numpy()
    np.testing.assert_allclose(pol(x), ref, atol=1e-5)


def test_network_shape_and_range():
    net = GcNet(19)
    assert [m.out_features for m in net.mlp if isinstance(m, torch.nn.Linear)] == [120, 120, 120, 4]
    u = net(torch.randn(5, 19) * 1e4)
    assert u.shape == (5, 4) and torch.all((u >= 0) & (u <= 1))
    with pytest.raises(ValueError, match="finite"):
        net.set_normalization(np.full(19, np.nan), np.ones(19))


def test_evaluation_criteria_on_known_flights(params, tmp_path, constant_model):
    """A hover-command policy holds a vehicle resting at the target (success, exact energy) and
    never brings one 1 m away there (failure); a waypoint flight through the origin along the
    heading passes, one beside it does not."""
    from gcnet_training.evaluate import fly_policy
    from quad_model import hover_command, hover_state

    lim = params.limits("hover")
    uh = float(hover_command(params, lim))
    pol = constant_model(tmp_path / "h.onnx", uh)
    x0 = np.stack([hover_state(params), hover_state(params, position=(1.0, 0.0, 0.0))])
    T = np.array([0.5, 0.5])
    m = fly_policy(pol, x0, T, E_opt=np.array([1.0, 1.0]), n_plot=2)
    assert m.success.tolist() == [True, False]
    assert not m.crashed.any()
    np.testing.assert_allclose(m.energy, 4 * uh ** 2 * 0.5, rtol=1e-2)
    assert m.arrival[0] == 0.0 and np.isnan(m.arrival[1])

    wlim = params.limits("waypoint")
    uw = float(hover_command(params, wlim))
    wp = constant_model(tmp_path / "w.onnx", uw, "adaptive", "waypoint", (wlim.w_min, wlim.w_max))
    x0 = np.stack([hover_state(params, position=(-0.2, -0.2, 0.0), yaw=np.pi / 4),
                   hover_state(params, position=(-0.2, 0.1, 0.0), yaw=np.pi / 4),
                   hover_state(params, position=(-0.2, -0.2, 0.1), yaw=np.pi / 4),
                   hover_state(params, position=(-0.2, -0.2, 0.0), yaw=np.pi / 4)])
    x0[:, 3:5] = 1.0   # 1.41 m/s along the heading pi/4
    x0[2, 5] = -0.5    # climbing at 19.5 deg: the course is still along the heading
    x0[3, 3:5] = [1.2, 0.8]   # 11 deg off the heading: course error
    x0 = np.hstack([x0, np.zeros((4, 3))])
    m = fly_policy(wp, x0, np.full(4, 0.3), np.ones(4), m_ext=np.zeros((4, 3)), n_plot=4)
    assert m.success.tolist() == [True, False, True, False]
    # 0.18 m to the sphere at 1.41 m/s; a constant command later tilts over, after the pass
    assert 0.1 < m.arrival[0] < 0.16 and np.isnan(m.arrival[1])
    assert m.final_pos_err[0] < 0.02 and m.final_pos_err[1] > 0.15
    assert np.degrees(m.climb[[0, 2]]) == pytest.approx([0.0, 19.5], abs=3.0)
    assert np.degrees(m.vel_err[3]) == pytest.approx(11.3, abs=1.5)


def test_evaluation_report_breaks_success_down_by_held_out_source(params, tmp_path, constant_model):
    """Correlated walk states and independent fresh draws are reported apart, each with its count."""
    from gcnet_training.evaluate import HeldOut, fly_policy, write_report
    from quad_model import hover_command, hover_state

    pol = constant_model(tmp_path / "h.onnx", float(hover_command(params, params.limits("hover"))))
    x0 = np.stack([hover_state(params), hover_state(params, position=(1.0, 0.0, 0.0)), hover_state(params)])
    held = HeldOut(x0, np.full(3, 0.5), np.ones(3), np.array(["fresh", "fresh", "test-split"], dtype=object))
    results = {"nominal model, no M_ext": fly_policy(pol, held.x0, held.T_opt, held.E_opt, n_plot=3)}
    metrics = write_report(tmp_path / "eval", tmp_path / "h.onnx", "hover_nominal", held, results)
    per = metrics["by_source"]["nominal model, no M_ext"]
    assert per["fresh"] == {"n": 2, "success_fraction": 0.5, "crashes": 0}
    assert per["test-split"]["success_fraction"] == 1.0
    assert "| nominal model, no M_ext | 50.0 % of 2, 0 crashes | 100.0 % of 1, 0 crashes |" in \
        (tmp_path / "eval" / "report.md").read_text()


def test_unsolved_box_draws_give_a_large_sample_success_rate(params, tmp_path, constant_model):
    """Flown, not solved: a policy that only hovers fails every uniform draw of the box, and the
    report and the model card's metrics say so."""
    from gcnet_training.evaluate import HeldOut, fly_policy, unsolved_draw_check, write_report
    from quad_model import hover_command, hover_state

    model = tmp_path / "h.onnx"
    pol = constant_model(model, float(hover_command(params, params.limits("hover"))))
    u = unsolved_draw_check(model, "hover_nominal", 6, window=1.0, seed=3)
    assert u["n"] == 6 and u["failures"] == 6 and u["success_fraction"] == 0.0 and u["window_s"] == 1.0
    held = HeldOut(hover_state(params)[None], np.full(1, 0.5), np.ones(1), np.array(["fresh"], dtype=object))
    results = {"nominal model, no M_ext": fly_policy(pol, held.x0, held.T_opt, held.E_opt, n_plot=1)}
    metrics = write_report(tmp_path / "eval", model, "hover_nominal", held, results, unsolved=u)
    assert metrics["unsolved_draws"] == u
    assert "On 6 further uniform draws of the box (seed 3)" in (tmp_path / "eval" / "report.md").read_text()
