"""On-policy datasets: states visited by a network's flights become OCP initial states."""
import json

import numpy as np
import pytest

from gcnet_training.dataset import INITIAL_STATES_NAME, DatasetError, generate, iter_shards, read_manifest
from gcnet_training.onpolicy import failing_starts, visited_states
from gcnet_training.onpolicy_dataset import generate_onpolicy
from gcnet_training.scenarios import load_ocp_scenario
from quad_model import hover_command, hover_state

N_TEST = 20


@pytest.fixture(scope="module")
def hovering(params, tmp_path_factory, constant_model):
    """(a small hover_nominal dataset, a model that always commands hover): what the on-policy
    datasets are made from (the tests write only their own output folders)."""
    d = tmp_path_factory.mktemp("onpolicy_src")
    src = d / "src"
    generate("hover_nominal", 10, src, workers=1, seed=3, N=N_TEST, shard_size=10, progress=False)
    model = d / "m.onnx"
    constant_model(model, float(hover_command(params, params.limits("hover"))))
    return src, model


def test_visited_states_follow_the_flights(params, tmp_path, constant_model):
    """A hover-command policy keeps vehicles at rest: every visited state is its start, kept
    only when it lies min_dist away from the target; M_ext travels with the states."""
    pol = constant_model(tmp_path / "a.onnx", float(hover_command(params, params.limits("hover"))), "adaptive")
    x0 = np.stack([hover_state(params, position=(1.0, 0.0, 0.0)), hover_state(params, position=(0.1, 0.0, 0.0)),
                   hover_state(params, position=(0.0, -2.0, 0.0))])
    m = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.001]])
    states, stats = visited_states(pol, np.hstack([x0, m]), np.array([1.0, 1.0, 1.0]), per_flight=3, seed=0)
    assert stats == {"flights": 3, "crashed": 0, "flights_used": 2, "states": 6}
    assert states.shape == (6, 19)
    np.testing.assert_allclose(states[:3, 0:3], [[1.0, 0.0, 0.0]] * 3, atol=1e-3)
    np.testing.assert_allclose(states[3:, 16:], [[0.0, 0.0, 0.001]] * 3)
    again, _ = visited_states(pol, np.hstack([x0, m]), np.ones(3), per_flight=3, seed=0)
    np.testing.assert_array_equal(states, again)
    with pytest.raises(ValueError, match=r"x0 must be \(B, 19\)"):
        visited_states(pol, x0, np.ones(3), per_flight=1, seed=0)


def test_given_initial_states_make_a_dataset(tmp_path):
    sc = load_ocp_scenario("hover_nominal")
    x0 = sc.sample_uniform(np.random.default_rng(4), 3)
    out = tmp_path / "given"
    m = generate(sc, 3, out, workers=1, N=N_TEST, shard_size=2, progress=False, initial_states=x0,
                 source={"note": "test"})
    assert m["walk"]["kind"] == "given" and m["walk"]["source"] == {"note": "test"} and m["complete"]
    np.testing.assert_array_equal(np.load(out / INITIAL_STATES_NAME), x0)
    np.testing.assert_array_equal(np.concatenate([a["x0"] for _, a in iter_shards(out)]), x0)
    with pytest.raises(DatasetError, match="manifest key 'walk'"):
        generate(sc, 3, out, workers=1, N=N_TEST, shard_size=2, progress=False, initial_states=x0 + 0.01)
    with pytest.raises(DatasetError, match="count 4 differs"):
        generate(sc, 4, tmp_path / "x", N=N_TEST, progress=False, initial_states=x0)
    with pytest.raises(DatasetError, match=r"shape \(count, 16\)"):
        generate(sc, 3, tmp_path / "x", N=N_TEST, progress=False, initial_states=x0[:, :12])


def test_onpolicy_dataset_is_made_once_and_resumed(tmp_path, hovering):
    src, model = hovering
    out = tmp_path / "onpolicy"
    logs = []
    m = generate_onpolicy(model, src, flights=4, per_flight=2, out=out, workers=1, N=N_TEST, shard_size=4,
                          progress=False, log=logs.append)
    assert m["region"] == "on-policy" and m["walk"]["kind"] == "given" and m["complete"]
    assert m["walk"]["source"]["flights"] == 4 and 1 <= m["count"] <= 8
    assert any("on-policy initial states" in s for s in logs)
    again = generate_onpolicy(model, src, flights=4, per_flight=2, out=out, workers=1, N=N_TEST, shard_size=4,
                              progress=False, log=logs.append)
    assert again["shards"] == m["shards"] and "continuing" in logs[-1]
    with pytest.raises(DatasetError, match="another request"):
        generate_onpolicy(model, src, flights=4, per_flight=3, out=out, workers=1, N=N_TEST, progress=False)
    assert json.loads((out / "manifest.json").read_text())["count"] == m["count"]
    assert read_manifest(out)["n_success"] >= 1


def test_box_starts_solve_the_fresh_draws_and_their_flights(tmp_path, hovering):
    """start='box': flights from independent uniform draws of the box, each draw solved too."""
    src, model = hovering
    out = tmp_path / "box"
    m = generate_onpolicy(model, src, flights=3, per_flight=1, out=out, workers=1, seed=5, N=N_TEST,
                          shard_size=6, progress=False, start="box", log=lambda s: None)
    states = np.load(out / INITIAL_STATES_NAME)
    sc = load_ocp_scenario("hover_nominal")
    draws = sc.sample_uniform(np.random.default_rng(5), 3)
    starts = [i for i in range(len(states)) if any(np.array_equal(states[i], d) for d in draws)]
    assert len(starts) == 3 and starts[0] == 0 and 3 <= m["count"] <= 6
    assert m["walk"]["source"]["start"] == "box"
    with pytest.raises(DatasetError, match="another request"):
        generate_onpolicy(model, src, flights=3, per_flight=1, out=out, workers=1, seed=5, N=N_TEST,
                          progress=False, log=lambda s: None)
    with pytest.raises(DatasetError, match="start must be one of"):
        generate_onpolicy(model, src, flights=3, per_flight=1, out=tmp_path / "x", start="walk")


def test_failing_starts_are_the_flights_that_miss_the_target(params, tmp_path, constant_model):
    """A hover-command policy holds a vehicle that starts in hover at the target and never
    reaches a target 1 m away: only the second flight fails."""
    pol = constant_model(tmp_path / "h.onnx", float(hover_command(params, params.limits("hover"))))
    x0 = np.stack([hover_state(params), hover_state(params, position=(1.0, 0.0, 0.0))])
    np.testing.assert_array_equal(failing_starts(pol, x0, 1.0), [False, True])
    with pytest.raises(ValueError, match=r"x0 must be \(B, 16\)"):
        failing_starts(pol, x0[:, :12], 1.0)


def test_failure_starts_keep_only_draws_whose_flights_fail(tmp_path, hovering):
    """start='failures': candidates are flown and only failing ones (every box draw, for a
    policy that only hovers) are solved, at most ``flights`` of them, in draw order."""
    src, model = hovering
    out = tmp_path / "fail"
    logs = []
    m = generate_onpolicy(model, src, flights=2, per_flight=1, out=out, workers=1, seed=6, N=N_TEST,
                          shard_size=4, progress=False, start="failures", candidates=5, log=logs.append)
    states = np.load(out / INITIAL_STATES_NAME)
    draws = load_ocp_scenario("hover_nominal").sample_uniform(np.random.default_rng(6), 5)
    starts = [d for d in draws if any(np.array_equal(s, d) for s in states)]
    assert len(starts) == 2 and np.array_equal(starts[0], draws[0]) and np.array_equal(starts[1], draws[1])
    assert m["walk"]["source"]["candidates"] == 5 and 2 <= m["count"] <= 4
    assert any("5 box draws: 5 failed" in s for s in logs)
    with pytest.raises(DatasetError, match="candidates .* must be >= flights"):
        generate_onpolicy(model, src, flights=3, per_flight=1, out=tmp_path / "y", start="failures", candidates=2)
    with pytest.raises(DatasetError, match="candidates applies to start='failures' only"):
        generate_onpolicy(model, src, flights=3, per_flight=1, out=tmp_path / "y", start="box", candidates=9)
