"""The vehicle a flight flies: the scenario's ``vehicle`` key, the nodes' ``vehicle`` parameter, a
model's metadata naming its vehicle, and a model made for another vehicle refused in one line
(issue 30, item 1). No Crazyflie network exists; the DFBC flies it with dfbc.yaml's gains (here in
the batch simulator; in the graph: tests/graph/test_crazyflie_flight.py)."""
import numpy as np
import pytest
import yaml

from flight_bringup.scenario import ScenarioError, load_scenario
from flight_ros.params import VEHICLE_PARAMETERS, load_vehicle
from gcnet_controller.models import model_path
from gcnet_controller.policy import GcnetPolicy, ModelError
from quad_model import BatchSimulator, ParameterError, hover_command, load_params
from quad_model.params import default_params_path
from quad_model.trim import hover_state

BEBOP = load_params(vehicle="bebop")
CRAZYFLIE = load_params(vehicle="crazyflie")


def _one_line(exc) -> str:
    text = str(exc.value)
    assert "\n" not in text, text
    return text


# -- the scenario key


def test_the_vehicle_key_defaults_to_the_bebop_and_reaches_every_node_that_loads_parameters():
    s = load_scenario("hover_square_adaptive_roll")   # adaptive: the moment estimator runs too
    assert s.model.vehicle == "bebop"
    p = s.node_parameters()
    for node in ("plant", "ekf", "moment_estimator", "gcnet_controller"):
        assert p[node]["vehicle"] == "bebop", node
    assert "vehicle" not in p["recorder"]
    assert load_scenario("track_dfbc").node_parameters()["dfbc_indi"]["vehicle"] == "bebop"


@pytest.mark.parametrize("typo, near", [("bebp", "bebop"), ("crazyfly", "crazyflie"), ("Bebop", "bebop")])
def test_a_misspelt_vehicle_is_refused_with_the_closest_name(typo, near):
    with pytest.raises(ScenarioError) as e:
        load_scenario("hover_point", {"vehicle": typo})
    msg = _one_line(e)
    assert "vehicle: not a shipped vehicle" in msg and f"did you mean {near!r}" in msg and repr(typo) in msg


def test_a_scenario_may_not_set_the_vehicle_as_a_node_parameter():
    with pytest.raises(ScenarioError) as e:
        load_scenario("hover_point", {"controller": {"params": {"vehicle": "crazyflie"}}})
    assert "controller.params.vehicle: not a parameter of gcnet_controller" in _one_line(e)


def test_the_dfbc_flies_the_crazyflie_with_the_same_gains():
    """Two laps of the half-size track in the batch simulator (perfect sensing), alpha 1: the
    Crazyflie's model, dfbc.yaml's gains, within 2 cm of the plan, no rotor saturated."""
    import dataclasses

    from dfbc_indi.controller import DfbcSetup
    from dfbc_indi.min_snap import TrackSpec, plan_track
    from dfbc_indi.sweep import SweepSpec, fly_dfbc

    s = load_scenario("track_dfbc_crazyflie")
    assert s.node_parameters()["dfbc_indi"]["vehicle"] == "crazyflie"
    setup = DfbcSetup.load()
    tr = setup.track
    corners = np.array(s.node_parameters()["dfbc_indi"]["corners"]).reshape(-1, 3)
    np.testing.assert_allclose(corners[:, :2], tr.corners[:, :2] / 2)   # its scale: half the Bebop's
    traj = plan_track(TrackSpec(corners, tr.laps, tr.total_time, tr.start_yaw, tr.first_yaw, tr.yaw_step),
                      setup.planner)
    spec = dataclasses.replace(SweepSpec.from_mapping(setup.raw.get("sweep")), laps_flown=2)
    r = fly_dfbc(traj, CRAZYFLIE, setup.gains, 1.0, spec, weight=False)
    assert r.outcome == "finished" and r.max_error < 0.02 and r.saturated_fraction == 0.0


# -- the model's vehicle


def test_a_model_made_for_the_crazyflie_is_refused_for_a_bebop_flight(tmp_path, constant_model):
    path = tmp_path / "cf_hover.onnx"
    pol = constant_model(path, 0.5, vehicle="crazyflie", vehicle_hash=CRAZYFLIE.content_hash)
    assert pol.vehicle == ("crazyflie", CRAZYFLIE.content_hash)
    with pytest.raises(ModelError) as e:
        GcnetPolicy.load(path, expect_vehicle=BEBOP)
    assert _one_line(e) == (f"model cf_hover.onnx was made for vehicle crazyflie (hash {CRAZYFLIE.content_hash}), "
                            f"this flight flies bebop (hash {BEBOP.content_hash})")
    assert GcnetPolicy.load(path, expect_vehicle=CRAZYFLIE).vehicle[0] == "crazyflie"


def test_a_model_without_a_vehicle_is_the_bebops_with_an_unknown_hash(tmp_path, constant_model):
    for name in ("hover_nominal", "hover_adaptive", "waypoint_adaptive"):   # the shipped ones predate the key
        pol = GcnetPolicy.load(model_path(name), expect_vehicle=BEBOP)
        assert pol.vehicle == ("bebop", "")
    with pytest.raises(ModelError) as e:
        GcnetPolicy.load(model_path("hover_nominal"), expect_vehicle=CRAZYFLIE)
    assert _one_line(e) == (f"model hover_nominal.onnx was made for vehicle bebop (hash unknown), this flight "
                            f"flies crazyflie (hash {CRAZYFLIE.content_hash})")


def test_a_model_of_another_bebop_file_is_refused(tmp_path, constant_model):
    path = tmp_path / "old.onnx"
    constant_model(path, 0.5, vehicle="bebop", vehicle_hash="0123456789ab")
    with pytest.raises(ModelError) as e:
        GcnetPolicy.load(path, expect_vehicle=BEBOP)
    assert "was made for vehicle bebop (hash 0123456789ab), this flight flies bebop (hash " in _one_line(e)
    constant_model(path, 0.5, vehicle="bebop", vehicle_hash=BEBOP.content_hash)
    GcnetPolicy.load(path, expect_vehicle=BEBOP)
    with pytest.raises(ModelError) as e:
        constant_model(path, 0.5, vehicle="Parrot Bebop")   # (which loads it)
    assert "metadata vehicle 'Parrot Bebop' is not a vehicle name" in _one_line(e)


def test_the_scenario_check_refuses_a_model_of_another_vehicle_before_anything_flies(tmp_path, constant_model):
    model = tmp_path / "cf_hover.onnx"
    constant_model(model, 0.5, vehicle="crazyflie", vehicle_hash=CRAZYFLIE.content_hash)
    scenario = tmp_path / "cf.yaml"
    scenario.write_text(yaml.safe_dump({"controller": {"type": "gcnet", "model": str(model), "targets": [[0, 0, -1.5]]}}))
    with pytest.raises(ScenarioError) as e:
        load_scenario(scenario)
    assert _one_line(e).endswith(f"controller.model: model cf_hover.onnx was made for vehicle crazyflie (hash "
                                 f"{CRAZYFLIE.content_hash}), this flight flies bebop (hash {BEBOP.content_hash})")
    # and the shipped (Bebop) models are refused for a Crazyflie flight
    with pytest.raises(ScenarioError) as e:
        load_scenario("hover_point", {"vehicle": "crazyflie"})
    assert "controller.model: model hover_nominal.onnx was made for vehicle bebop (hash unknown)" in _one_line(e)


def test_flight_run_refuses_the_mismatch_with_exit_2(tmp_path, capsys):
    from flight_bringup.cli import main

    rc = main(["hover_point", "--set", "vehicle=crazyflie", "--out", str(tmp_path)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "was made for vehicle bebop (hash unknown), this flight flies crazyflie" in err
    assert not any(tmp_path.iterdir())   # nothing flew, nothing was written


# -- the nodes' parameter


def test_the_nodes_take_one_vehicle_parameter():
    from dfbc_indi.node import DfbcNode
    from gcnet_controller.node import GcnetNode
    from quad_sim.plant_node import PlantNode
    from state_estimator.ekf_node import EkfNode
    from state_estimator.moment_estimator_node import MomentEstimatorNode

    for cls in (PlantNode, EkfNode, MomentEstimatorNode, GcnetNode, DfbcNode):
        table = {**cls.parameter_table(), **cls.BASE_PARAMETERS}
        assert table["vehicle"] is VEHICLE_PARAMETERS["vehicle"], cls.__name__


def test_load_vehicle_takes_a_name_or_a_path_not_both():
    assert load_vehicle({"vehicle": "crazyflie"}) is CRAZYFLIE
    assert load_vehicle({"vehicle": "bebop"}, str(default_params_path())) == BEBOP   # a path wins over the default
    with pytest.raises(ParameterError) as e:
        load_vehicle({"vehicle": "crazyflie"}, str(default_params_path()))
    assert "give a parameter file or a vehicle name, not both" in _one_line(e)
    with pytest.raises(ParameterError) as e:
        load_vehicle({"vehicle": "crazyfly"})
    assert "did you mean 'crazyflie'?" in _one_line(e)


# -- the Crazyflie's plant, on its own


@pytest.mark.parametrize("limits", ["hover", "waypoint"])
def test_the_crazyflie_holds_hover_trim_for_a_second(limits):
    lim = CRAZYFLIE.limits(limits)
    u = hover_command(CRAZYFLIE, lim)
    assert 0.0 < u < 1.0
    res = BatchSimulator(CRAZYFLIE, lim).run(hover_state(CRAZYFLIE, position=(0.5, -0.5, -1.0))[None],
                                             lambda t, x: np.full((1, 4), u), 1.0)
    assert not res.crashed[0]
    np.testing.assert_allclose(res.final_state[0, :3], [0.5, -0.5, -1.0], atol=1e-6)
    np.testing.assert_allclose(res.final_state[0, 3:12], 0.0, atol=1e-6)
