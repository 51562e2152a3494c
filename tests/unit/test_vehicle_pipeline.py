"""The vehicle through the offline pipeline (issue 30, item 1): a dataset solved for the Crazyflie
records its vehicle, training reads it from the datasets, the export writes it into the model, the
flight stack then flies that model only on the Crazyflie, and evaluation flies it on its own plant."""
import json

import numpy as np
import onnx
import pytest

from flight_bringup.scenario import ScenarioError, load_scenario
from gcnet_controller.policy import GcnetPolicy, ModelError
from gcnet_training.dataset import DatasetError, generate
from gcnet_training.evaluate import policy_vehicle
from gcnet_training.export import export_onnx
from gcnet_training.scenarios import load_ocp_scenario
from gcnet_training.train import TrainConfig, load_training_data, train
from quad_model import load_params

CRAZYFLIE, BEBOP = load_params(vehicle="crazyflie"), load_params(vehicle="bebop")


@pytest.fixture(scope="module")
def crazyflie_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("cf") / "data"
    generate(load_ocp_scenario("hover_nominal", vehicle="crazyflie"), 10, out, workers=1, N=12, shard_size=10,
             progress=False)
    return out


def test_a_dataset_records_its_vehicle_and_is_solved_for_it(crazyflie_dataset):
    m = json.loads((crazyflie_dataset / "manifest.json").read_text())
    assert (m["model"]["name"], m["model"]["content_hash"]) == ("crazyflie", CRAZYFLIE.content_hash)
    assert m["model"]["kw"] == CRAZYFLIE.kw and m["n_success"] >= 8
    lim = CRAZYFLIE.limits("hover")
    assert (m["rotor_limits"]["w_min"], m["rotor_limits"]["w_max"]) == (lim.w_min, lim.w_max)
    # continuing it for another vehicle is refused: the shards would mix two vehicles
    with pytest.raises(DatasetError, match="vehicle 'crazyflie'.*asks for 'bebop'"):
        generate(load_ocp_scenario("hover_nominal", vehicle="bebop"), 10, crazyflie_dataset, workers=1, N=12,
                 shard_size=10, progress=False)


def test_the_network_trained_on_it_is_the_crazyflie_s_and_flies_only_it(crazyflie_dataset, tmp_path):
    data = load_training_data(crazyflie_dataset)
    assert data.scenario.vehicle == "crazyflie" and data.vehicle_hash == CRAZYFLIE.content_hash
    train(data, tmp_path, TrainConfig(epochs=2), log=lambda _m: None)
    path = tmp_path / "cf_hover.onnx"
    export_onnx(tmp_path, path)
    props = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert (props["vehicle"], props["vehicle_hash"]) == ("crazyflie", CRAZYFLIE.content_hash)
    lim = CRAZYFLIE.limits("hover")
    assert json.loads(props["rotor_limits"]) == {"name": "hover", "w_min": lim.w_min, "w_max": lim.w_max}
    pol = GcnetPolicy.load(path, expect_vehicle=CRAZYFLIE)
    assert policy_vehicle(pol).name == "crazyflie"          # evaluation flies it on the Crazyflie's plant
    with pytest.raises(ModelError, match="crazyflie"):
        GcnetPolicy.load(path, expect_vehicle=BEBOP)
    assert load_scenario("hover_point", {"vehicle": "crazyflie", "controller": {"model": str(path)}}).section.model
    with pytest.raises(ScenarioError, match="controller.model"):
        load_scenario("hover_point", {"controller": {"model": str(path)}})   # the Bebop's flight


def test_training_refuses_datasets_of_two_vehicles(crazyflie_dataset, tmp_path):
    bebop = tmp_path / "bebop"
    generate(load_ocp_scenario("hover_nominal", region="near"), 10, bebop, workers=1, N=12, shard_size=10,
             progress=False)
    with pytest.raises(ValueError, match="trained for one vehicle"):
        load_training_data([crazyflie_dataset, bebop])
    assert np.isfinite(load_training_data(bebop).x_train).all()
